"""Sample efficiency of the option policy in the Algorithm-1 setting: RainbowDQN against DQN.

Every option executes from every start state of InitSet-FourRooms-Symbolic-v0 each episode
(1,040 rollouts, H = 50); with ``method="always"`` all of them train the shared goal-conditioned
policy (HER "future" relabelling, the experiment's default updates). The success rate over all
(s0, o) pairs after each episode is the true initiation-set size of Algorithm 1. Several seeds,
mean and spread, same settings for both learners except the algorithm.

    python benchmarks/bench_option_policy.py --episodes 8 --seeds 0 1 2
    python benchmarks/bench_option_policy.py --ablation    # one Rainbow component at a time
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy
from sb3_initsets.rainbow import PLAIN_DQN

_OFF = dict(PLAIN_DQN)
ABLATION = {
    "all components off (= DQN)": _OFF,
    "dueling + double-Q": {**_OFF, "dueling": True, "double_q": True},
    "prioritized replay": {**_OFF, "prioritized_replay": True},
    "3-step returns": {**_OFF, "n_steps": 3},
    "C51, support [-10, 10]": {**_OFF, "distributional": True},
    "C51, support [0, 1]": {**_OFF, "distributional": True, "v_min": 0.0, "v_max": 1.0},
    "noisy nets": {**_OFF, "noisy": True},
    "all but noisy, support [0, 1]": {"v_min": 0.0, "v_max": 1.0, "noisy": False},
    "all, support [0, 1]": {"v_min": 0.0, "v_max": 1.0},
}


def ablation(episodes: int, seed: int) -> None:
    base = AccuracyConfig().policy_kwargs
    print(
        f"RainbowDQN, one component at a time: success over all pairs after {episodes} episodes, seed {seed}"
    )
    for name, flags in ABLATION.items():
        cfg = AccuracyConfig(
            method="always",
            agent="rainbow",
            episodes=episodes,
            seed=seed,
            policy_kwargs={**base, **flags},
        )
        y = run_accuracy(cfg, None, progress=False).Y.mean(axis=(1, 2))
        print(f"{name:32s} {y[-1]:.3f}   (per episode {np.round(y, 3).tolist()})", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--agents", nargs="+", default=["dqn", "rainbow"])
    p.add_argument(
        "--ablation",
        action="store_true",
        help="Rainbow components one at a time (6 episodes, first seed)",
    )
    args = p.parse_args()
    if args.ablation:
        ablation(6, args.seeds[0])
        return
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
