"""Core wrapper overhead on InitSet-FourRooms (issue 2 benchmark).

Measures, in one run and over the same action sequence:
  * steps/s of MiniGrid's own FourRooms env (``MiniGrid-FourRooms-v0``, unwrapped);
  * steps/s of our FourRooms domain (unwrapped) and of the full ``gym.make`` stack
    (domain + OptionExecution; OrderEnforcing and the checker until the view settings went
    through gym.make), symbolic and image observations;
  * reset to a start state against a plain reset.

Only the ``step`` calls are timed (episode resets of the option view are excluded), so the ratio
view/domain is the per-step overhead of the wrappers.

    python benchmarks/bench_core.py --steps 100000
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import minigrid  # noqa: F401
import numpy as np

import gym_options  # noqa: F401


def time_steps(env: gym.Env, actions: np.ndarray, reset_options=None) -> float:
    """Seconds spent inside env.step over ``actions`` (resets excluded); returns steps/s."""
    env.reset(seed=0, options=reset_options)
    step = env.step
    total = 0.0
    clock = time.perf_counter
    for a in actions:
        t0 = clock()
        out = step(a)
        total += clock() - t0
        if out[2] or out[3]:
            env.reset(options=reset_options)
    return len(actions) / total


def time_resets(fn, n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--resets", type=int, default=5_000)
    p.add_argument("--repeats", type=int, default=3, help="best of N for each measurement")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 3, size=args.steps)

    raw = gym.make("MiniGrid-FourRooms-v0", max_steps=10**9).unwrapped
    rows = {}
    for name, make in [
        ("MiniGrid-FourRooms-v0 (raw, its own egocentric obs)", lambda: raw),
        (
            "FourRooms domain, symbolic (unwrapped)",
            lambda: gym.make("InitSet-FourRooms-Symbolic-v0").unwrapped,
        ),
        (
            "InitSet-FourRooms-Symbolic-v0 (gym.make stack)",
            lambda: gym.make("InitSet-FourRooms-Symbolic-v0"),
        ),
        (
            "FourRooms domain, 84x84 grayscale (unwrapped)",
            lambda: gym.make("InitSet-FourRooms-v0").unwrapped,
        ),
        ("InitSet-FourRooms-v0 (gym.make stack)", lambda: gym.make("InitSet-FourRooms-v0")),
    ]:
        env = make()
        rows[name] = max(time_steps(env, actions) for _ in range(args.repeats))

    d = gym.make("InitSet-FourRooms-Symbolic-v0").unwrapped
    n0 = len(d.start_states)
    t_restore = min(
        time_resets(lambda i: d.reset(options={"start_state": i % n0}), args.resets)
        for _ in range(args.repeats)
    )
    t_plain_raw = min(
        time_resets(lambda i: raw.reset(), args.resets // 10) for _ in range(args.repeats)
    )
    view = gym.make("InitSet-FourRooms-Symbolic-v0")
    t_view = min(
        time_resets(
            lambda i: view.reset(options={"option": i % 4, "start_state": i % n0}), args.resets
        )
        for _ in range(args.repeats)
    )

    names = list(rows)
    print(f"{'env':58s} {'steps/s':>10s}")
    for k in names:
        print(f"{k:58s} {rows[k]:10.0f}")
    sym_overhead = rows[names[1]] / rows[names[2]] - 1
    img_overhead = rows[names[3]] / rows[names[4]] - 1
    print(
        f"\nwrapper overhead, symbolic: {100 * sym_overhead:+.1f}% time per step (view vs domain)"
    )
    print(f"wrapper overhead, image:    {100 * img_overhead:+.1f}% time per step")
    print(f"symbolic view vs raw MiniGrid: {rows[names[2]] / rows[names[0]]:.2f}x steps/s")
    print(f"\nreset to start state (domain):      {1e6 * t_restore:8.1f} us")
    print(f"reset to start state (option view): {1e6 * t_view:8.1f} us")
    print(f"plain reset of MiniGrid FourRooms:  {1e6 * t_plain_raw:8.1f} us")
    print(f"restore / plain reset: {t_restore / t_plain_raw:.3f}x")


if __name__ == "__main__":
    main()
