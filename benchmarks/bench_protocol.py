"""The accuracy protocol's cost: option-policy gradient steps/s, and the wall time of one sweep.

Usage:
    python benchmarks/bench_protocol.py [--steps 1000] [--repeats 3] [--sweep-stride 1]
        [--skip-sweep]

(a) Gradient steps per second of the protocol's option policies on the same replay (symbolic
    FourRooms transitions, batch 32, 64x64 network, single torch thread): SB3 DQN's ``train``
    against our RainbowDQN's (every component on, Table 3 settings). Models are timed in
    interleaved order ``--repeats`` times and the best time of each is kept (filters out other
    processes on a shared machine). The figure to quote is RainbowDQN / DQN (target >= 0.7).
(b) Wall time of one sweep of the default protocol (RainbowDQN, every (s0, option) pair of
    InitSet-FourRooms-Symbolic-v0 with ``--sweep-stride 1``; rollouts, online updates, IVF
    updates, classifier refit) for the ``weighted`` method (target <= 30 s on 2 cores).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import gym_options  # noqa: F401
from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy
from sb3_initsets.experiments.policy import GoalPolicy


def filled_policy(agent: str, n: int = 20_000) -> GoalPolicy:
    view = gym.make("InitSet-FourRooms-Symbolic-v0")
    p = GoalPolicy(
        view.observation_space, view.action_space, view.unwrapped.goal_reached, agent=agent, seed=0
    )
    rng = np.random.default_rng(0)
    for _ in range(0, n, 50):
        obs = {
            "observation": rng.random((50, 3), dtype=np.float32),
            "desired_goal": rng.random((50, 2), dtype=np.float32),
        }
        nxt = {
            "observation": rng.random((50, 3), dtype=np.float32),
            "desired_goal": obs["desired_goal"],
        }
        done = np.zeros(50, bool)
        done[-1] = True
        rewards = (rng.random(50) < 0.1).astype(np.float32)
        p._extend(obs, nxt, rng.integers(0, 3, 50), rewards, done, np.zeros(50, bool))
    p.model.train(gradient_steps=50, batch_size=32)  # warm-up
    return p


def bench_updates(steps: int, repeats: int) -> dict[str, float]:
    policies = {a: filled_policy(a) for a in ("dqn", "rainbow")}
    best = {a: float("inf") for a in policies}
    for _ in range(repeats):
        for a, p in policies.items():
            t = time.perf_counter()
            p.model.train(gradient_steps=steps, batch_size=32)
            best[a] = min(best[a], time.perf_counter() - t)
    return {a: steps / best[a] for a in policies}


def bench_sweep(stride: int) -> tuple[float, float]:
    """(wall s, CPU s of this process) of one sweep; on a shared machine the CPU time is the
    figure a quiet machine's wall time approaches (the sweep runs in this one process)."""
    cfg = AccuracyConfig(
        method="weighted", episodes=1, start_state_stride=stride, checkpoint_every=0
    )
    t, c = time.perf_counter(), time.process_time()
    run_accuracy(cfg, None, progress=False)
    return time.perf_counter() - t, time.process_time() - c


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sweep-stride", type=int, default=1)
    p.add_argument("--skip-sweep", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)
    rates = bench_updates(args.steps, args.repeats)
    print(
        f"gradient steps/s (batch 32, 64x64): SB3 DQN {rates['dqn']:.0f}, RainbowDQN {rates['rainbow']:.0f}"
    )
    print(f"ratio RainbowDQN / DQN: {rates['rainbow'] / rates['dqn']:.2f}")
    if not args.skip_sweep:
        dt, cpu = bench_sweep(args.sweep_stride)
        print(
            f"one sweep (weighted, RainbowDQN, start-state stride {args.sweep_stride}): "
            f"{dt:.1f} s wall, {cpu:.1f} s CPU"
        )


if __name__ == "__main__":
    main()
