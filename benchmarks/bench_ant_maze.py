"""InitSet-AntMediumMaze against gymnasium-robotics' raw AntMaze_Medium-v5 (issue 7 benchmark).

Measures, in one run, over the same random action sequence:
  * steps/s of ``AntMaze_Medium-v5`` (gymnasium-robotics, unwrapped and through ``gym.make``),
    of our domain (unwrapped) and of the full ``gym.make("InitSet-AntMediumMaze-v0")`` stack
    (domain + OptionExecution; OrderEnforcing and the checker until the view settings went
    through gym.make); only ``step`` calls are timed;
  * a reset to a snapshot (``reset(options={"start_state": snapshot})``, the MuJoCo backend's
    ``mj_setState`` + ``mj_forward``) against a plain reset of the raw env and of ours.

Each figure is the best of ``--repeats`` interleaved rounds (every env once per round, so load
changes hit all of them alike); the ratios are what to compare (absolute speeds move with the
machine's load).

    python benchmarks/bench_ant_maze.py --steps 2000 --resets 1000 --repeats 6
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np

import gym_options  # noqa: F401

gym.register_envs(gymnasium_robotics)


def time_steps(env: gym.Env, actions: np.ndarray) -> float:
    """steps/s inside env.step over ``actions`` (resets on episode end excluded)."""
    env.reset(seed=0)
    step, clock, total = env.step, time.perf_counter, 0.0
    for a in actions:
        t0 = clock()
        out = step(a)
        total += clock() - t0
        if out[2] or out[3]:
            env.reset()
    return len(actions) / total


def time_calls(fn, n: int) -> float:
    """Mean seconds per ``fn(i)`` call."""
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2_000, help="steps per env per round")
    p.add_argument("--resets", type=int, default=1_000, help="resets per kind per round")
    p.add_argument("--repeats", type=int, default=6, help="interleaved rounds; best is kept")
    args = p.parse_args()
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 8)).astype(np.float32)

    raw_made = gym.make("AntMaze_Medium-v5", continuing_task=True)
    raw = gym.make("AntMaze_Medium-v5", continuing_task=True).unwrapped
    view = gym.make("InitSet-AntMediumMaze-v0")
    dom = gym.make("InitSet-AntMediumMaze-v0").unwrapped
    step_envs = {
        "AntMaze_Medium-v5 (unwrapped)": raw,
        "AntMaze_Medium-v5 (gym.make)": raw_made,
        "InitSet domain (unwrapped)": dom,
        "InitSet gym.make (OptionExecution view)": view,
    }
    dom.reset(seed=0)
    rng = np.random.default_rng(1)
    snaps = []
    for _ in range(16):  # snapshots of varied mid-episode states (moving ant, contacts)
        for a in rng.uniform(-1, 1, (25, 8)):
            dom.step(a)
        snaps.append(dom.get_state())
    n_snap = len(snaps)
    reset_fns = {
        "AntMaze_Medium-v5 plain reset": lambda i: raw.reset(),
        "InitSet plain reset (random open-cell start)": lambda i: dom.reset(),
        "InitSet reset to S0 index": lambda i: dom.reset(options={"start_state": i % 26}),
        "InitSet reset to a snapshot": lambda i: dom.reset(
            options={"start_state": snaps[i % n_snap]}
        ),
        "InitSet set_state(snapshot) only": lambda i: dom.set_state(snaps[i % n_snap]),
    }
    raw.reset(seed=0)
    speeds = {k: 0.0 for k in step_envs}
    resets = {k: float("inf") for k in reset_fns}
    for _ in range(args.repeats):
        for k, env in step_envs.items():
            speeds[k] = max(speeds[k], time_steps(env, actions))
        for k, fn in reset_fns.items():
            resets[k] = min(resets[k], time_calls(fn, args.resets))

    base = speeds["AntMaze_Medium-v5 (unwrapped)"]
    print(f"steps: {args.steps} random actions, best of {args.repeats}")
    print(f"{'env':<42} {'steps/s':>9} {'vs raw':>7}")
    for k, v in speeds.items():
        print(f"{k:<42} {v:>9,.0f} {v / base:>7.2f}")
    rbase = resets["AntMaze_Medium-v5 plain reset"]
    print(f"\nresets: {args.resets} each, best of {args.repeats}")
    print(f"{'reset':<46} {'us':>8} {'vs raw reset':>13}")
    for k, v in resets.items():
        print(f"{k:<46} {v * 1e6:>8.1f} {v / rbase:>13.3f}")


if __name__ == "__main__":
    main()
