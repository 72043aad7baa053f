"""DQN + HER + IVF on Montezuma's Revenge, trained and evaluated from the paper's start states.

The option-execution view of ``InitSet-MontezumaRevenge-v0`` starts every rollout from one of
its 71 start states in the first room (round robin over start states and the five options:
doors, lower floor corners, key). SB3's DQN with a ``MultiInputPolicy`` (NatureCNN on the
4x84x84 frames, goals concatenated) and HER learns the goal-conditioned option policy while
``IVFCallback()`` learns V(s, g). The example then rolls the greedy policy out once from a
spread of start states per option and prints the success rate, the IVF's mean value and their
mean absolute error per option.

Images make this the slowest domain on a CPU (about 145 DQN steps/s with updates on a quiet
core); the default budget shows the pipeline, not a solved game.

    python examples/dqn_montezuma.py                      # 3,000 steps, H = 100
    python examples/dqn_montezuma.py --steps 200000 --horizon 200

Expected output: not measured yet: the run at this budget did not finish on the shared 2-core
machine before this version was committed (other jobs held the CPU). It prints, per option, the
Monte Carlo success rate over the evaluated start states, the IVF's mean value and their mean
absolute error, then the MAE, the IVF update count and the wall time.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*)
from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values, value_error


@dataclass
class Config:
    steps: int = 3_000
    """Environment steps of DQN training (frame skip 4: 4 emulator frames per step)."""
    horizon: int = 100
    """Option horizon H in agent steps."""
    n_eval_states: int = 12
    """Start states evaluated per option (spread over S0)."""
    buffer_size: int = 20_000
    """Replay capacity (each transition holds two 28 kB frame stacks)."""
    learning_starts: int = 1_000
    """Steps before DQN starts updating (past the first rollouts, as HER needs)."""
    seed: int = 0
    """Seed of the model and the env."""
    threads: int = 1
    """torch threads."""


def main(cfg: Config) -> dict[str, float]:
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    env = gym.make("InitSet-MontezumaRevenge-v0", horizon=cfg.horizon)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        buffer_size=cfg.buffer_size,
        learning_rate=1e-4,
        learning_starts=cfg.learning_starts,
        target_update_interval=1_000,
        exploration_fraction=0.5,
        seed=cfg.seed,
    )
    ivf = IVFCallback(ivf_kwargs={"buffer_size": cfg.buffer_size})
    model.learn(cfg.steps, callback=ivf)

    n_s0 = len(env.unwrapped.start_states)
    states = np.linspace(0, n_s0 - 1, cfg.n_eval_states).round().astype(int)
    success = start_state_success(model, env, start_states=states)
    values = start_state_values(ivf.ivf, env, start_states=states)
    print(f"{'option':14s}{'MC success':>12s}{'mean V':>9s}{'MAE':>8s}")
    for o, name in enumerate(env.unwrapped.option_names):
        err = value_error(values[o], success[o])
        print(f"{name:14s}{success[o].mean():>12.3f}{values[o].mean():>9.3f}{err:>8.3f}")
    mae = value_error(values, success)
    print(f"MAE over {success.size} (option, start state) pairs: {mae:.3f}")
    print(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates, {time.perf_counter() - t0:.0f} s")
    return {"mae": mae, "success": float(success.mean()), "value": float(np.mean(values))}


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=Config.steps)
    p.add_argument("--horizon", type=int, default=Config.horizon)
    p.add_argument("--seed", type=int, default=Config.seed)
    p.add_argument("--threads", type=int, default=Config.threads)
    a = p.parse_args()
    main(Config(steps=a.steps, horizon=a.horizon, seed=a.seed, threads=a.threads))
