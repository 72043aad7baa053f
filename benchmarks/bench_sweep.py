"""Batched against sequential Algorithm-1 sweeps (issue 4 benchmark).

One sweep = every option from every start state of InitSet-FourRooms-Symbolic-v0 (260 x 4 = 1040
rollouts, H = 50) under the same epsilon-greedy DQN option policy (same network, same weights).
Batched: all rollouts in lockstep, one network forward per step for all of them. Sequential: one
rollout after another, one forward per step per rollout (what a plain Gymnasium loop does).

    python benchmarks/bench_sweep.py --pairs 1040
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th

from gym_options.domain import find_domain
from sb3_initsets.experiments.policy import GoalPolicy
from sb3_initsets.experiments.rollouts import BatchRollouts


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="InitSet-FourRooms-Symbolic-v0")
    p.add_argument(
        "--pairs", type=int, default=1040, help="number of (s0, o) pairs swept (<= |S0| x |O|)"
    )
    p.add_argument("--n-envs", type=int, nargs="+", default=[1040, 256, 1])
    p.add_argument("--epsilon", type=float, default=0.1)
    args = p.parse_args()
    th.set_num_threads(1)
    make = lambda: find_domain(gym.make(args.env))  # noqa: E731
    probe = BatchRollouts(make, 1)
    d = probe.domain
    pairs = [(s, o) for s in range(len(d.start_states)) for o in range(len(d.options))][
        : args.pairs
    ]
    policy = GoalPolicy(
        probe.observation_space, probe.views[0].action_space, d.goal_reached, seed=0
    )
    times = {}
    for n in args.n_envs:
        runner = BatchRollouts(make, min(n, len(pairs)))
        policy.rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        trajs = runner.run(pairs, lambda b: policy.act(b, args.epsilon))
        times[n] = time.perf_counter() - t0
        steps = sum(len(t) for t in trajs)
        print(f"n_envs={n:5d}: {times[n]:7.2f} s per sweep, {steps / times[n]:9.0f} env steps/s")
    base = times[min(times)]
    for n, t in times.items():
        print(f"speed-up of n_envs={n} over sequential: {base / t:.1f}x")


if __name__ == "__main__":
    main()
