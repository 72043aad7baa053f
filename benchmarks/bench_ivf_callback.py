"""Wall time of DQN ``learn`` with IVFCallback against without (same steps, same seed, one run).

Usage:
    python benchmarks/bench_ivf_callback.py [--steps 5000] [--threads 1] [--train-freq 32] [--gradient-steps 4]

Prints a table; the figure to quote is the overhead ratio. The plain and the callback runs
alternate (``--repeats`` pairs) and the ratio is of their medians, so a load change on a shared
machine hits both sides; the CPU-time ratio (``time.process_time``, this process only) is printed
too, since on a loaded machine the wall time also counts the waits for a core. ``--threads 1`` is
the default because on a loaded 2-core machine torch's 2-thread OpenMP pool makes tiny reductions
(``Tensor.max(dim)``, which SB3's DQN.train calls) about 1000x slower; that would inflate the
baseline and flatter the overhead.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN

import gym_options  # noqa: F401 - registers InitSet-*
from sb3_initsets.callbacks import IVFCallback


def run(steps: int, callback: IVFCallback | None, seed: int) -> tuple[float, float]:
    """(wall s, CPU s of this process) of ``learn``."""
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    model = DQN("MultiInputPolicy", env, learning_starts=100, seed=seed, verbose=0)
    t, c = time.perf_counter(), time.process_time()
    model.learn(steps, callback=callback)
    return time.perf_counter() - t, time.process_time() - c


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    p.add_argument("--train-freq", type=int, default=32, help="IVFCallback(train_freq=...)")
    p.add_argument("--gradient-steps", type=int, default=4, help="IVFCallback(gradient_steps=...)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=3, help="alternating pairs of runs")
    p.add_argument(
        "--also",
        default=None,
        help="JSON ivf_kwargs of a second callback run in each repeat (e.g. former defaults)",
    )
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    run(300, None, a.seed)  # warm-up (imports, first-call allocations)
    bases, withs, cpu_bases, cpu_withs, also_cpu = [], [], [], [], []
    for _ in range(a.repeats):
        wall, cpu = run(a.steps, None, a.seed)
        bases.append(wall)
        cpu_bases.append(cpu)
        cb = IVFCallback(train_freq=a.train_freq, gradient_steps=a.gradient_steps)
        wall, cpu = run(a.steps, cb, a.seed)
        withs.append(wall)
        cpu_withs.append(cpu)
        if a.also:
            kw = json.loads(a.also)
            cb2 = IVFCallback(
                train_freq=a.train_freq, gradient_steps=a.gradient_steps, ivf_kwargs=kw
            )
            also_cpu.append(run(a.steps, cb2, a.seed))
    base, with_cb = float(np.median(bases)), float(np.median(withs))
    print(
        f"DQN on InitSet-FourRooms-Symbolic-v0, {a.steps} steps, torch threads {a.threads}, "
        f"median of {a.repeats} alternating runs each"
    )
    print(f"{'run':<34}{'wall s':>9}{'steps/s':>10}")
    print(f"{'DQN.learn':<34}{base:>9.2f}{a.steps / base:>10.0f}")
    label = f"+ IVFCallback({a.gradient_steps}/{a.train_freq} steps)"
    print(f"{label:<34}{with_cb:>9.2f}{a.steps / with_cb:>10.0f}")
    print(f"IVF updates: {cb.ivf.n_updates}, replay: {cb.ivf.size}")
    pairs = ", ".join(f"{w / b - 1:+.0%}" for b, w in zip(bases, withs))
    print(f"overhead: {with_cb / base - 1:+.1%}  (target < +25%; per pair: {pairs})")
    cpu_base, cpu_with = float(np.median(cpu_bases)), float(np.median(cpu_withs))
    pairs = ", ".join(f"{w / b - 1:+.0%}" for b, w in zip(cpu_bases, cpu_withs))
    print(
        f"CPU time: {cpu_base:.2f} s vs {cpu_with:.2f} s, overhead {cpu_with / cpu_base - 1:+.1%}  "
        f"(per pair: {pairs})"
    )
    if also_cpu:
        w2, c2 = (float(np.median([r[i] for r in also_cpu])) for i in (0, 1))
        print(
            f"with ivf_kwargs={a.also}: wall {w2 / base - 1:+.1%}, CPU {c2 / cpu_base - 1:+.1%} "
            "over DQN.learn"
        )


if __name__ == "__main__":
    main()
