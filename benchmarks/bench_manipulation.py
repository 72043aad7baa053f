"""Manipulation domains: step and reset cost of our env against raw robosuite, in one run.

- steps/s: raw robosuite ``env.step`` (same task class, same variable_kp OSC controller,
  random actions in its action spec, robosuite's own observables) against our domain's
  ``step`` (random actions in [-1, 1]^13; our 48-dim observation, reward and failure checks);
- reset: robosuite's plain ``env.reset()``, both the default ``hard_reset=True`` (rebuilds
  the MuJoCo model) and ``hard_reset=False`` (what our domain uses inside), against our
  ``reset(options={"start_state": i})`` (a RobosuiteBackend restore).

Blocks of both are interleaved and the best block of each is kept, so background load on a
shared machine hits both sides alike.

    .venv/bin/python benchmarks/bench_manipulation.py [--task door|lever|slide|all]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gym_options.domains.manipulation import TASKS, DoorEnv, LeverEnv, SlideEnv
from gym_options.domains.manipulation.base import make_task

ENVS = {"door": DoorEnv, "lever": LeverEnv, "slide": SlideEnv}


def _rate(fn, n: int) -> float:  # noqa: ANN001
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def bench(name: str, steps: int, resets: int, blocks: int) -> dict[str, float]:
    ours = ENVS[name]()
    raw = make_task(name)
    raw.reset()
    hard = make_task(name, hard_reset=True)  # robosuite's default: rebuild the model each reset
    hard.reset()
    low, high = raw.action_spec
    rng = np.random.default_rng(0)
    best = {"raw_step": 0.0, "our_step": 0.0, "raw_reset": 0.0, "hard_reset": 0.0, "our_reset": 0.0}
    ours.reset(seed=0)
    for _ in range(blocks):
        best["raw_step"] = max(
            best["raw_step"], _rate(lambda: raw.step(rng.uniform(low, high)), steps)
        )
        best["our_step"] = max(
            best["our_step"], _rate(lambda: ours.step(rng.uniform(-1, 1, 13)), steps)
        )
        best["raw_reset"] = max(best["raw_reset"], _rate(raw.reset, resets))
        best["hard_reset"] = max(best["hard_reset"], _rate(hard.reset, max(1, resets // 5)))
        starts = iter(rng.integers(0, 250, resets))
        best["our_reset"] = max(
            best["our_reset"],
            _rate(lambda it=starts: ours.reset(options={"start_state": int(next(it))}), resets),
        )
    ours.close()
    raw.close()
    hard.close()
    return best


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", choices=[*TASKS, "all"], default="door")
    p.add_argument("--steps", type=int, default=100, help="steps per block")
    p.add_argument("--resets", type=int, default=10, help="resets per block")
    p.add_argument("--blocks", type=int, default=3)
    args = p.parse_args()
    print(
        f"{'task':<6} {'raw steps/s':>11} {'our steps/s':>11} {'ours/raw':>8} "
        f"{'hard reset ms':>13} {'raw reset ms':>12} {'S0 reset ms':>11} {'raw/S0':>7} {'hard/S0':>7}"
    )
    for name in TASKS if args.task == "all" else [args.task]:
        b = bench(name, args.steps, args.resets, args.blocks)
        print(
            f"{name:<6} {b['raw_step']:>11.0f} {b['our_step']:>11.0f} "
            f"{b['our_step'] / b['raw_step']:>8.2f} {1e3 / b['hard_reset']:>13.1f} "
            f"{1e3 / b['raw_reset']:>12.2f} "
            f"{1e3 / b['our_reset']:>11.2f} {b['our_reset'] / b['raw_reset']:>7.1f} "
            f"{b['our_reset'] / b['hard_reset']:>7.0f}"
        )


if __name__ == "__main__":
    main()
