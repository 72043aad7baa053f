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

The block below was measured with the *previous* default IVFCallback (no time input) and
before the two per-outcome lines were added; the current defaults have not been measured at
this budget yet.

Expected output (seed 0, 2 shared CPU cores, heavily loaded, 4,981 s wall):

    option      MC success   mean V     MAE
    corner_0         0.400    0.302   0.388
    corner_1         0.520    0.273   0.431
    corner_2         0.160    0.294   0.353
    corner_3         0.040    0.322   0.320
    MAE over 100 (option, start state) pairs: 0.373
    5000 steps, 624 IVF updates, 4981 s

At this budget the IVF (624 updates) has left its initial 0.5 but does not yet tell the
reachable start states from the others: the issue's target (MAE < 0.1) is not met here. At
3,000 steps with the current defaults `scripts/ivf_diagnose.py` measured 0.368 (0.396 without
the time input), 0.212 with ``IVFCallback(train_freq=8, ivf_kwargs={"loss": "bce"})``
(docs/learners.md).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import torch
from stable_baselines3 import TD3, HerReplayBuffer

from sb3_initsets import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values, value_error
from sb3_initsets.learners.toy_envs import make_point_mass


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
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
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
    print(f"{'option':10s}{'MC success':>12s}{'mean V':>9s}{'MAE':>8s}")
    for o, name in enumerate(env.unwrapped.option_names):
        err = value_error(values[o], success[o])
        print(f"{name:10s}{success[o].mean():>12.3f}{values[o].mean():>9.3f}{err:>8.3f}")
    mae = value_error(values, success)
    print(f"MAE over {success.size} (option, start state) pairs: {mae:.3f}")
    # a constant 0 scores well when success is rare: the error on each outcome tells more
    err = np.abs(values - success)
    for label, mask in (("successful", success > 0.5), ("failed", success <= 0.5)):
        if mask.any():
            print(f"  on the {mask.sum()} {label} pairs: {err[mask].mean():.3f}")
    print(f"{cfg.steps} steps, {ivf.ivf.n_updates} IVF updates, {time.perf_counter() - t0:.0f} s")
    return {"mae": mae, "success": float(success.mean()), "value": float(np.mean(values))}


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=Config.steps)
    p.add_argument("--seed", type=int, default=Config.seed)
    p.add_argument("--threads", type=int, default=Config.threads)
    a = p.parse_args()
    main(Config(steps=a.steps, seed=a.seed, threads=a.threads))
