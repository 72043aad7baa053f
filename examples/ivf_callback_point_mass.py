"""The IVF for a continuous-action option policy: TD3 + HER on the point mass, against Monte Carlo.

The continuous counterpart of ``ivf_callback_four_rooms.py``: TD3 with HER learns to move a
point in [-1, 1]^2 to each of the four corners (the options) while ``IVFCallback()`` learns
V(s, g) with twin bounded critics evaluated at the actor's action. A horizon of 12 steps of
at most 0.1 per axis makes the far start states unreachable, so the option succeeds from some
of the 25 start states and not from others; the example rolls the deterministic actor out from
every start state and prints the success rate, the IVF's mean value and their mean absolute
error per option.

    python examples/ivf_callback_point_mass.py            # 5,000 steps
    python examples/ivf_callback_point_mass.py --steps 300

Expected output (seed 0; 28 s on 2 shared CPU cores, other jobs running; 2 runs, same block):

    option      MC success   mean V     MAE
    corner_0         0.400    0.349   0.114
    corner_1         0.520    0.391   0.252
    corner_2         0.160    0.385   0.452
    corner_3         0.040    0.453   0.419
    MAE over 100 (option, start state) pairs: 0.309
      on the 28 successful pairs: 0.348
      on the 72 failed pairs: 0.294
    AUC of V as a predictor of success: 0.787
    5000 steps, 2440 IVF updates, 28 s

With the current ``IVFCallback()`` defaults the IVF ranks the start states somewhat (AUC
0.79: a successful pair gets a higher V than a failed one 79% of the time), but its values are
not calibrated: their per-option means sit between 0.35 and 0.45 while success is 0 or 1 per
pair, so the MAE (0.31) is above even the constant 0's (0.28) and far from the issue's aim of
0.1 at this budget: TD3's greedy policy is still changing fast at 5,000 steps (docs/learners.md,
"The policy moves under the IVF"). The IVF is seeded from the model's seed, so the block
repeats (before that fix, two unseeded runs gave MAE 0.272 and 0.293, AUC 0.826 and 0.801).
"""

from __future__ import annotations

from dataclasses import dataclass

from stable_baselines3 import TD3, HerReplayBuffer

from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values
from sb3_initsets.learners.toy_envs import make_point_mass

from _common import ivf_scores, print_ivf_table, print_timed, run_from_command_line, start


@dataclass
class Config:
    steps: int = 5_000
    """Environment steps of TD3 training."""
    horizon: int = 12
    """Option horizon H (steps of at most 0.1 per axis)."""
    seed: int = 0
    """Seed of the model and the env."""
    learning_starts: int = 200
    """Steps before TD3 updates (past the end of the first episodes, as HER needs)."""
    threads: int = 1
    """torch threads (small networks run fastest on one)."""


def main(cfg: Config) -> dict[str, float]:
    t0 = start(cfg.threads)
    env = make_point_mass(horizon=cfg.horizon)  # gym.make("InitSet-ToyPointMass-v0", ...)
    model = TD3(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_starts=cfg.learning_starts,
        batch_size=128,
        policy_kwargs={"net_arch": [64, 64]},
        seed=cfg.seed,
    )
    ivf = IVFCallback()
    model.learn(cfg.steps, callback=ivf)

    success = start_state_success(model, env)
    values = start_state_values(ivf.ivf, env)  # min(Q1, Q2)(s0, g, actor(s0, g))
    names = env.unwrapped.option_names
    mae = print_ivf_table(names, success, values, width=10, by_outcome=True)
    print_timed(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates", t0)
    return ivf_scores(success, values, mae)


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "steps", "seed", "threads")
