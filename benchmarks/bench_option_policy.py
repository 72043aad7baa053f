"""Sample efficiency of the option policy in the Algorithm-1 setting: RainbowDQN against DQN.

Every option executes from every start state of InitSet-FourRooms-Symbolic-v0 each episode
(1,040 rollouts, H = 50); with ``method="always"`` all of them train the shared goal-conditioned
policy (HER "future" relabelling, the experiment's default updates). The success rate over all
(s0, o) pairs after each episode is the true initiation-set size of Algorithm 1. Several seeds,
mean and spread, same settings for both learners except the algorithm.

    python benchmarks/bench_option_policy.py --episodes 8 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--agents", nargs="+", default=["dqn", "rainbow"])
    args = p.parse_args()
    curves, times = {}, {}
    for agent in args.agents:
        runs = []
        t0 = time.perf_counter()
        for seed in args.seeds:
            cfg = AccuracyConfig(method="always", agent=agent, episodes=args.episodes, seed=seed)
            runs.append(run_accuracy(cfg, None, progress=False).Y.mean(axis=(1, 2)))
        times[agent] = (time.perf_counter() - t0) / len(args.seeds)
        curves[agent] = np.stack(runs)
    print(
        f"success rate over all 1,040 (s0, o) pairs after each episode (~40-52k env steps each), {len(args.seeds)} seeds"
    )
    print(f"{'episode':>8s} " + " ".join(f"{a:>18s}" for a in args.agents))
    for ep in range(args.episodes):
        row = " ".join(
            f"{curves[a][:, ep].mean():8.3f} ± {curves[a][:, ep].std(ddof=1) if len(args.seeds) > 1 else 0:.3f}"
            for a in args.agents
        )
        print(f"{ep:8d} {row}")
    for a in args.agents:
        print(
            f"{a}: final {curves[a][:, -1].mean():.3f} (seeds {np.round(curves[a][:, -1], 3).tolist()}), {times[a]:.0f} s per run"
        )


if __name__ == "__main__":
    main()
