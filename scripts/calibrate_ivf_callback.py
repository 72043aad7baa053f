"""Calibrate ``test_ivf_callback_learns_the_success_probabilities_of_the_greedy_policy``.

Runs the test's setting (DQN that never trains on the 7-cell slippery chain, IVFCallback with
bootstrap="policy": ``sb3_initsets.learners.toy_envs.chain_ivf_errors``) for several seeds and
prints, per seed, the learned IVF's error against the exact success probabilities of the
model's greedy policy, next to two learners that do not learn: a constant that knows the true
mean, and the untrained IVF.

Usage:
    python scripts/calibrate_ivf_callback.py [--steps 2000] [--seeds 0 1 2] [--lr 3e-3] ...
"""

from __future__ import annotations

import argparse
import time

import torch as th

from sb3_initsets.learners.toy_envs import chain_ivf_errors


def run(seed: int, a: argparse.Namespace) -> None:
    t0, c0 = time.time(), time.process_time()
    ivf_kwargs = {"learning_rate": a.lr, "tau": a.tau}
    e = chain_ivf_errors(
        seed, a.steps, ivf_kwargs, train_freq=a.train_freq, gradient_steps=a.gradient_steps
    )
    err, u = e.learned, e.untrained
    print(
        f"seed {seed}: learned mean {err.mean():.3f} max {err.max():.3f} | constant mean "
        f"{e.constant.mean():.3f} | untrained mean {u.mean():.3f} max {u.max():.3f} | "
        f"{time.time() - t0:.0f} s wall, {time.process_time() - c0:.1f} s CPU",
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--train-freq", type=int, default=1)
    p.add_argument("--gradient-steps", type=int, default=2)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--tau", type=float, default=0.05)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    a = p.parse_args()
    th.set_num_threads(1)
    for s in a.seeds:
        run(s, a)


if __name__ == "__main__":
    main()
