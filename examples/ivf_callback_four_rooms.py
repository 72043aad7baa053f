"""The IVF learned next to SB3 DQN on FourRooms, checked against Monte Carlo success.

Trains a goal-conditioned DQN (with HER) on the FourRooms option-execution view while
``IVFCallback()`` (its defaults, no arguments) learns V(s, g): the probability that the option
policy reaches the option's room centre g from s within the horizon. Then rolls the greedy
policy out from every start state for every option (260 x 4 rollouts) and prints, per option,
the measured success rate, the IVF's mean value and the mean absolute error between the two.

    python examples/ivf_callback_four_rooms.py            # 20,000 steps
    python examples/ivf_callback_four_rooms.py --steps 600 --threads 2

Expected output (seed 0; 76 s on 2 shared CPU cores, other jobs running):

    option          MC success   mean V     MAE
    top_left             0.265    0.120   0.172
    top_right            0.296    0.166   0.265
    bottom_left          0.281    0.226   0.185
    bottom_right         0.281    0.297   0.167
    MAE over 1040 (option, start state) pairs: 0.198
      on the 292 successful pairs: 0.491
      on the 748 failed pairs: 0.083
    AUC of V as a predictor of success: 0.906
    20000 steps, 9940 IVF updates, 76 s

With the current ``IVFCallback()`` defaults the IVF ranks the start states well (AUC 0.91: a
pair the policy succeeds from gets a higher V than a failed one 91% of the time) and is close
to 0 where the policy fails (MAE 0.083 on those pairs), but it underestimates where the policy
succeeds (MAE 0.491 there), the pairs the greedy policy has only recently learned: the issue's
aim of an MAE below 0.1 is not met at this budget (0.198 over all pairs; predicting 0
everywhere scores 0.281). The Monte Carlo success rates are those of the greedy policy DQN
reaches in 20,000 steps with ``train_freq=1``. The IVF is seeded from the model's seed, so
the whole block repeats from run to run (before that fix, two unseeded runs gave MAE 0.172 and
0.202).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*)
from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values

from _common import ivf_scores, print_ivf_table, print_timed, run_from_command_line, start


@dataclass
class Config:
    steps: int = 20_000
    """Environment steps of DQN training (one episode = one option rollout)."""
    horizon: int = 25
    """Option horizon H: a rollout that has not reached the room centre after H steps fails."""
    seed: int = 0
    """Seed of the model and the env."""
    learning_starts: int = 500
    """Steps before DQN starts updating."""
    train_freq: int = 1
    """DQN gradient steps: one per env step (SB3's default of one per 4 leaves the policy at
    ~4% success after 20,000 steps; this one reaches ~25-28%, something for the IVF to track).
    IVFCallback follows with one update per two of DQN's."""
    threads: int = 1
    """torch threads (small networks run fastest on one)."""


def main(cfg: Config) -> dict[str, float]:
    t0 = start(cfg.threads)
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=cfg.horizon)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_rate=1e-3,
        learning_starts=cfg.learning_starts,
        train_freq=cfg.train_freq,
        target_update_interval=500,
        exploration_fraction=0.3,
        exploration_final_eps=0.05,
        seed=cfg.seed,
    )
    ivf = IVFCallback()
    model.learn(cfg.steps, callback=ivf)

    success = start_state_success(model, env)  # [option, start state], 0/1 here (deterministic)
    values = start_state_values(ivf.ivf, env)  # V(s0, g_o) under the same greedy policy
    names = env.unwrapped.option_names
    mae = print_ivf_table(names, success, values, width=14, by_outcome=True)
    print_timed(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates", t0)
    return ivf_scores(success, values, mae)


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "steps", "seed", "threads")
