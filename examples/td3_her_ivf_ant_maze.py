"""TD3 + HER + IVF on the paper's Ant Medium Maze, evaluated from the 26 open-cell start states.

``InitSet-AntMediumMaze-v0``'s option-execution view starts the ant at a random point of a
random open cell and its ``reach_goal`` option succeeds within 0.5 of a goal near (20, 20) in
the paper's frame. Built with ``reward_type="negative"`` (the paper's -1/0 reward, which HER
relabels with the same convention), SB3's TD3 with HER learns the goal-conditioned policy while
``IVFCallback()`` learns V(s, g). The example rolls the deterministic policy out once from each
of the 26 cell centres and prints the success rate, the IVF's mean value and their mean
absolute error.

TD3's updates run at about 24 steps/s on a quiet core here, so the default budget shows the
pipeline and what the IVF reports for the policy it gets; the paper trains for millions of steps.

    python examples/td3_her_ivf_ant_maze.py               # 3,000 steps, H = 200
    python examples/td3_her_ivf_ant_maze.py --steps 1000000 --horizon 1000

Expected output: not measured yet: the run at this budget did not finish on the shared 2-core
machine before this version was committed (other jobs held the CPU). It prints, for reach_goal,
the Monte Carlo success rate over the 26 cell centres, the IVF's mean value and their mean
absolute error, then the IVF update count and the wall time.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import TD3, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*; needs pip install "initsets[robotics]")
from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values, value_error


@dataclass
class Config:
    steps: int = 3_000
    """Environment steps of TD3 training."""
    horizon: int = 200
    """Option horizon H."""
    n_eval_states: int = 26
    """Start states (open-cell centres) evaluated."""
    learning_starts: int = 400
    """Steps before TD3 updates (past the end of the first rollouts, as HER needs)."""
    seed: int = 0
    """Seed of the model and the env."""
    threads: int = 1
    """torch threads."""


def main(cfg: Config) -> dict[str, float]:
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    env = gym.make("InitSet-AntMediumMaze-v0", horizon=cfg.horizon, reward_type="negative")
    model = TD3(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_starts=cfg.learning_starts,
        batch_size=128,
        seed=cfg.seed,
    )
    ivf = IVFCallback()
    model.learn(cfg.steps, callback=ivf)

    n_s0 = len(env.unwrapped.start_states)
    states = np.linspace(0, n_s0 - 1, min(cfg.n_eval_states, n_s0)).round().astype(int)
    success = start_state_success(model, env, start_states=states)
    values = start_state_values(ivf.ivf, env, start_states=states)
    print(f"{'option':12s}{'MC success':>12s}{'mean V':>9s}{'MAE':>8s}")
    for o, name in enumerate(env.unwrapped.option_names):
        err = value_error(values[o], success[o])
        print(f"{name:12s}{success[o].mean():>12.3f}{values[o].mean():>9.3f}{err:>8.3f}")
    print(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates, {time.perf_counter() - t0:.0f} s")
    return {"mae": value_error(values, success), "success": float(success.mean())}


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=Config.steps)
    p.add_argument("--horizon", type=int, default=Config.horizon)
    p.add_argument("--seed", type=int, default=Config.seed)
    p.add_argument("--threads", type=int, default=Config.threads)
    a = p.parse_args()
    main(Config(steps=a.steps, horizon=a.horizon, seed=a.seed, threads=a.threads))
