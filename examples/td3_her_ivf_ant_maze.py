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

Expected output (seed 0; 109 s on 2 shared CPU cores, other jobs running):

    option        MC success   mean V     MAE
    reach_goal         0.038    0.192   0.207
    3000 steps, 1440 IVF updates, 109 s

(Gymnasium-Robotics first writes one warning about the Adroit hand envs' reward versions to
stderr, left out here.) At this budget the policy reaches the goal from one of the 26 cell
centres; the IVF has moved from its initial 0.5 to 0.192 on average, towards the policy's
near-zero success, but there is almost no success for it to track: the example shows the
pipeline, not a learned initiation set.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from stable_baselines3 import TD3, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*; needs pip install "initsets[robotics]")
from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values

from _common import print_ivf_table, print_timed, run_from_command_line, start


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
    t0 = start(cfg.threads)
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
    mae = print_ivf_table(env.unwrapped.option_names, success, values, width=12, all_pairs=False)
    print_timed(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates", t0)
    return {"mae": mae, "success": float(success.mean())}


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "steps", "horizon", "seed", "threads")
