"""A 4-trial `initsets sweep` on Ray Tune (2 CPUs) against the same 4 runs one after another.

Both sides run the same accuracy-experiment trials (binary and weighted x seeds 0 and 1 on
InitSet-FourRooms-Symbolic-v0) into fresh directories; the sweep's time includes starting and
stopping the local Ray. The trials' files are checked equal between the two.

Trials use the ``quick`` preset (the README's main job) with fewer sweeps and start states.

    python benchmarks/bench_ray_sweep.py --episodes 2 --stride 8
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from sb3_initsets.experiments import sweep as sw
from sb3_initsets.experiments.accuracy import PRESETS, AccuracyConfig, run_accuracy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=2, help="sweeps per trial")
    p.add_argument("--stride", type=int, default=8, help="every k-th start state")
    p.add_argument("--cpus", type=int, default=2)
    args = p.parse_args()
    base = {
        **PRESETS["quick"],
        "episodes": args.episodes,
        "start_state_stride": args.stride,
        "checkpoint_every": 0,
    }
    root = Path(tempfile.mkdtemp(prefix="bench_ray_sweep_"))
    trials = sw.plan_trials(
        "accuracy", base, root / "sweep", methods=["binary", "weighted"], seeds=[0, 1]
    )

    t0 = time.perf_counter()
    for t in trials:
        run_accuracy(AccuracyConfig.from_dict(t.config), root / "seq" / t.name, progress=False)
    seq = time.perf_counter() - t0

    t0 = time.perf_counter()
    rep = sw.run_sweep("accuracy", trials, root / "sweep", cpus=args.cpus, log=lambda *a: None)
    ray_s = time.perf_counter() - t0
    assert not rep.failed, rep.failed
    same = all(
        (root / "seq" / t.name / f).read_bytes() == (Path(t.out_dir) / f).read_bytes()
        for t in trials
        for f in ("metrics.csv", "config.json")
    )
    print(
        f"{len(trials)} trials, {args.episodes} sweeps, stride {args.stride}; files equal: {same}"
    )
    print(f"sequential (one process, one after another): {seq:7.1f} s")
    print(f"sweep on Ray Tune, {args.cpus} CPUs (incl. Ray start/stop): {ray_s:7.1f} s")
    print(f"ratio sweep / sequential: {ray_s / seq:.2f}x")


if __name__ == "__main__":
    main()
