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

Expected output (seed 0; 318 s on 2 shared CPU cores, other jobs running):

    A.L.E: Arcade Learning Environment (version 0.12.1+8a8fafb)
    [Powered by Stella]
    option          MC success   mean V     MAE
    left_door            0.083    0.472   0.476
    right_door           0.000    0.467   0.467
    bottom_right         0.083    0.466   0.472
    bottom_left          0.000    0.472   0.472
    get_key              0.000    0.441   0.441
    MAE over 60 (option, start state) pairs: 0.466
    3000 steps, 360 IVF updates, 318 s

At this budget neither part has learned anything useful: the policy succeeds from 2 of the 60
(option, start state) pairs (one of 12 for left_door and for bottom_right), and the IVF, after
360 updates, still reads 0.44-0.47 everywhere, close to its initial 0.5, so its MAE (0.466) is
that of a constant. It shows that the pipeline runs on images, not initiation sets learned.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*)
from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values

from _common import print_ivf_table, print_timed, run_from_command_line, start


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
    t0 = start(cfg.threads)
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
    mae = print_ivf_table(env.unwrapped.option_names, success, values, width=14)
    print_timed(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates", t0)
    return {"mae": mae, "success": float(success.mean()), "value": float(np.mean(values))}


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "steps", "horizon", "seed", "threads")
