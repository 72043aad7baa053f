"""Rendering costs: ms per frame per domain and GL backend, and steps/s with and without it.

Three measurements, in one run:

1. ``plain``: steps/s of each domain made *without* ``render_mode``, on this tree and on a
   baseline commit from before rendering existed (``--baseline``, extracted with ``git archive``),
   interleaved ``--repeats`` times; the ratio is new / old (1.00 = no slowdown).
2. ``render``: ms per ``render()`` frame per domain, once per backend (``MUJOCO_GL`` is fixed at
   import, so each backend runs in its own process).
3. ``steps/s`` of an env made with ``render_mode="rgb_array"`` that steps without rendering, and
   stepping + rendering every step.

    python benchmarks/bench_rendering.py [--baseline a8809fb] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: domain -> (gym id, steps for a step-rate sample, frames for a render sample, make kwargs)
DOMAINS = {
    "four_rooms": ("InitSet-FourRooms-Symbolic-v0", 200_000, 200, {}),
    "montezuma": ("InitSet-MontezumaRevenge-v0", 3_000, 100, {}),
    "ant_maze": ("InitSet-AntMediumMaze-v0", 3_000, 10, {}),
    "point_maze": ("InitSet-PointMediumMaze-v0", 10_000, 10, {}),
    "door": ("InitSet-Door-v0", 300, 10, {}),
}
BLOCKS = 5
#: domains the baseline commit does not have: no old-vs-new step rate
NEW_DOMAINS = ("point_maze",)
RENDER_KW = {
    "ant_maze": {"width": 480, "height": 480},
    "point_maze": {"width": 480, "height": 480},
    "door": {"width": 256, "height": 256},
}


def _child(mode: str, domain: str) -> dict:
    """Runs in a subprocess: one measurement of one domain."""
    import gymnasium as gym
    import numpy as np

    import gym_options  # noqa: F401

    env_id, steps, frames, kw = DOMAINS[domain]
    if mode != "plain":
        kw = {**kw, "render_mode": "rgb_array", **RENDER_KW.get(domain, {})}
    d = gym.make(env_id, **kw).unwrapped  # the domain itself: no option view in the loop
    d.reset(seed=0)
    rng = np.random.default_rng(0)
    d.action_space.seed(0)
    actions = [d.action_space.sample() for _ in range(min(steps, 1000))]
    out: dict = {"backend": os.environ.get("MUJOCO_GL")}
    n = steps if mode != "step+render" else frames
    # BLOCKS timed blocks; the best one is kept (a process's background load only slows it)
    block, best, best_cpu, i = max(1, n // BLOCKS), 0.0, 0.0, 0
    for _ in range(BLOCKS if mode == "plain" else 1):
        t, c = time.perf_counter(), time.process_time()
        for _ in range(block if mode == "plain" else n):
            d.step(actions[i % len(actions)])
            if mode == "step+render":
                d.render()
            if i % 200 == 199:
                d.reset(options={"start_state": int(rng.integers(len(d.start_states)))})
            i += 1
        k = block if mode == "plain" else n
        best = max(best, k / (time.perf_counter() - t))
        best_cpu = max(best_cpu, k / max(time.process_time() - c, 1e-9))
    out["steps_per_s"], out["steps_per_cpu_s"] = best, best_cpu
    if mode == "render":
        d.render()  # the first frame creates the context's buffers
        t, c = time.perf_counter(), time.process_time()
        for _ in range(frames):
            d.render()
        out["ms_per_frame"] = 1000 * (time.perf_counter() - t) / frames
        out["cpu_ms_per_frame"] = 1000 * (time.process_time() - c) / frames
    d.close()
    return out


def _run(pythonpath: str, mode: str, domain: str, gl: str | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["PYTHONPATH"] = pythonpath
    if gl:
        env["MUJOCO_GL"] = gl
    bench = str(ROOT / "benchmarks")
    code = (
        f"import json, sys; sys.path.insert(0, {bench!r}); from bench_rendering import _child; "
        f"print('RESULT', json.dumps(_child({mode!r}, {domain!r})))"
    )
    # cwd outside any tree: `python -c` puts the cwd first on sys.path
    p = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=tempfile.gettempdir(),
    )
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    if p.returncode or not line:
        raise RuntimeError(f"{mode} {domain} {gl}: {p.stderr[-1500:]}")
    return json.loads(line[0][7:])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default="a8809fb", help="a commit from before rendering")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--domains", nargs="+", default=list(DOMAINS), choices=list(DOMAINS))
    p.add_argument("--skip-plain", action="store_true", help="only the rendering costs")
    p.add_argument("--backends", nargs="+", default=["egl", "osmesa"], choices=["egl", "osmesa"])
    a = p.parse_args()
    old = tempfile.mkdtemp(prefix="bench-baseline-")
    archive = subprocess.run(
        ["git", "archive", a.baseline, "gym_options"], cwd=ROOT, capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", old], input=archive, check=True)
    new = str(ROOT)
    print(
        f"plain step rate (best of {BLOCKS} blocks per process), new tree vs {a.baseline} "
        f"(median ratio of {a.repeats} interleaved process pairs)",
        flush=True,
    )
    print(f"{'domain':12s} {'old steps/s':>12s} {'new steps/s':>12s} {'new/old':>8s}")
    med = lambda v: sorted(v)[len(v) // 2]  # noqa: E731
    for dom in [d for d in a.domains if d not in NEW_DOMAINS and not a.skip_plain]:
        rows: dict[str, list[tuple[float, float]]] = {"old": [], "new": []}
        for _ in range(a.repeats):
            for name, tree in (("old", old), ("new", new)):
                r = _run(tree, "plain", dom)
                rows[name].append((r["steps_per_s"], r["steps_per_cpu_s"]))
        for k, unit in ((0, "wall"), (1, "CPU")):
            o, n = [x[k] for x in rows["old"]], [x[k] for x in rows["new"]]
            ratios = [b / a for a, b in zip(o, n)]
            print(
                f"{dom:12s} {med(o):12.0f} {med(n):12.0f} {med(ratios):8.3f} "
                f"(per {unit} s; ratios {min(ratios):.3f}-{max(ratios):.3f})",
                flush=True,
            )
    print("\nrendering (render_mode='rgb_array'; Ant 480x480 top view, Door 256x256 frontview)")
    print(
        f"{'domain':12s} {'backend':8s} {'ms/frame':>9s} {'CPU ms':>7s} "
        f"{'steps/s no render':>18s} {'step+render/s':>14s}"
    )
    for dom in a.domains:
        backends = a.backends if dom in ("ant_maze", "point_maze", "door") else [None]
        for gl in backends:
            r = _run(new, "render", dom, gl)
            s = _run(new, "step+render", dom, gl)
            name = gl or "-"
            print(
                f"{dom:12s} {name:8s} {r['ms_per_frame']:9.1f} {r['cpu_ms_per_frame']:7.1f} "
                f"{r['steps_per_s']:18.0f} "
                f"{s['steps_per_s']:14.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
