"""TD3 + HER on robosuite's Door from its 250 grasp start states, with the IVF alongside.

``InitSet-Door-v0``'s option-execution view starts every rollout with the Panda's gripper
closed on the door handle, in one of 250 arm configurations (round robin), and the ``open``
option succeeds when the door's hinge reaches 0.3 rad without the fingers letting go. SB3's
TD3 with HER (the goal is the hinge angle) learns the option policy while ``IVFCallback()``
learns V(s, g). The example rolls the deterministic policy out once from a spread of start
states and prints the success rate, the IVF's mean value and their mean absolute error.

robosuite steps at about 180 control steps/s and TD3's updates bring that to ~25/s on a quiet
core, so the default budget is small: it shows the pipeline and what the IVF reports for the
policy it gets, not a solved door.

    python examples/td3_door.py                           # 2,000 steps, H = 100
    python examples/td3_door.py --steps 100000 --horizon 250

Expected output (seed 0; 133 s on 2 shared CPU cores, other jobs running):

    option    MC success   mean V     MAE
    open           0.000    0.108   0.108
    2000 steps, 940 IVF updates, 133 s

(robosuite first writes 126 warning and info log lines about its controller configs and
macros, left out here.) At this budget the policy opens the door from none of the 10 evaluated
start states; the IVF has moved from its initial 0.5 to 0.108 on average, in the right
direction, but with no success to track the example demonstrates the pipeline, not a learned
initiation set.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from stable_baselines3 import TD3, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*; needs pip install "initsets[robosuite]")
from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values

from _common import print_ivf_table, print_timed, run_from_command_line, start


@dataclass
class Config:
    steps: int = 2_000
    """Control steps of TD3 training."""
    horizon: int = 100
    """Option horizon H in control steps (20 Hz)."""
    n_eval_states: int = 10
    """Start states evaluated (spread over the 250)."""
    learning_starts: int = 300
    """Steps before TD3 updates (past the end of the first rollouts, as HER needs)."""
    seed: int = 0
    """Seed of the model and the env."""
    threads: int = 1
    """torch threads."""


def main(cfg: Config) -> dict[str, float]:
    t0 = start(cfg.threads)
    env = gym.make("InitSet-Door-v0", horizon=cfg.horizon)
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
    states = np.linspace(0, n_s0 - 1, cfg.n_eval_states).round().astype(int)
    success = start_state_success(model, env, start_states=states)
    values = start_state_values(ivf.ivf, env, start_states=states)
    mae = print_ivf_table(env.unwrapped.option_names, success, values, width=8, all_pairs=False)
    print_timed(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates", t0)
    return {"mae": mae, "success": float(success.mean())}


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "steps", "horizon", "seed", "threads")
