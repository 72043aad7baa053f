"""Benchmark InitSet-MontezumaRevenge against the raw ALE env, in one run.

- steps/s on the same seeded action sequence: raw ``ALE/MontezumaRevenge-v5`` (RGB, frame skip
  4, sticky actions off, full action set), our domain (84x84 grayscale, max-pool, 4-stack) and
  the option-execution view ``gym.make("InitSet-MontezumaRevenge-v0")``; only ``step`` is timed;
  episodes that end are reset outside the timer; best of --rounds interleaved runs;
- resets/s: raw ``env.reset()`` (a new game) against a reset of the view to a start state
  (``reset(options={"option": o, "start_state": i})``) and a bare ``set_state``.

    python benchmarks/bench_montezuma.py [--steps 2000] [--resets 300] [--rounds 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import ale_py
import gymnasium as gym
import numpy as np

import gym_options  # noqa: F401

gym.register_envs(ale_py)


def time_steps(env: gym.Env, actions: np.ndarray, reset) -> float:
    reset()
    total = 0.0
    for a in actions:
        t = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(int(a))
        total += time.perf_counter() - t
        if terminated or truncated:
            reset()
    return len(actions) / total


def time_calls(fn, n: int) -> float:
    t = time.perf_counter()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--resets", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, default=3, help="interleaved repeats (best is kept)")
    args = p.parse_args()
    actions = np.random.default_rng(args.seed).integers(0, 18, args.steps)

    raw = gym.make(
        "ALE/MontezumaRevenge-v5", repeat_action_probability=0.0, full_action_space=True
    ).unwrapped  # no TimeLimit/order checks: the bare AtariEnv
    view = gym.make("InitSet-MontezumaRevenge-v0")
    dom = view.unwrapped
    n0 = len(dom.start_states)
    raw.reset(seed=args.seed)
    view.reset(seed=args.seed)

    steppers = {
        "raw ALE env (RGB 210x160)": (raw, lambda: raw.reset()),
        "domain (84x84x4 stack)": (dom, lambda: dom.reset()),
        "option-execution view": (view, lambda: view.reset()),
    }
    resetters = {
        "raw env.reset() (new game)": lambda i: raw.reset(),
        "view reset to start state": lambda i: view.reset(
            options={"option": i % 5, "start_state": i % n0}
        ),
        "domain set_state(S0[i])": lambda i: dom.set_state(dom.start_states[i % n0]),
    }
    # interleaved rounds, best of each: the machine is shared, so take the least disturbed run
    best_steps = dict.fromkeys(steppers, 0.0)
    best_resets = dict.fromkeys(resetters, 0.0)
    for _ in range(args.rounds):
        for name, (env, reset) in steppers.items():
            best_steps[name] = max(best_steps[name], time_steps(env, actions, reset))
        for name, fn in resetters.items():
            best_resets[name] = max(best_resets[name], time_calls(fn, args.resets))
    rows, resets = list(best_steps.items()), list(best_resets.items())
    base = rows[0][1]
    print(f"{'steps (same actions)':<32}{'steps/s':>10}{'vs raw':>9}")
    for name, v in rows:
        print(f"{name:<32}{v:>10.0f}{v / base:>9.2f}")
    base = resets[0][1]
    print(f"\n{'resets':<32}{'resets/s':>10}{'vs raw':>9}")
    for name, v in resets:
        print(f"{name:<32}{v:>10.0f}{v / base:>9.2f}")
    print(f"\nview / domain step ratio: {rows[2][1] / rows[1][1]:.2f}")


if __name__ == "__main__":
    main()
