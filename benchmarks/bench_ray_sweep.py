"""A 4-trial `initsets sweep` on Ray Tune (2 CPUs) against the same 4 runs one after another.

Both sides run the same accuracy-experiment trials (binary and weighted x seeds 0 and 1 on
InitSet-FourRooms-Symbolic-v0) into fresh directories; the sweep's time includes starting and
stopping the local Ray. The trials' files are checked equal between the two.

Trials use the ``quick`` preset (the README's main job) with fewer sweeps and start states.

    python benchmarks/bench_ray_sweep.py --episodes 2 --stride 8
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ray_cpu import RayCPU, table  # noqa: E402

from sb3_initsets.experiments import sweep as sw  # noqa: E402
from sb3_initsets.experiments.accuracy import PRESETS, AccuracyConfig, run_accuracy  # noqa: E402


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
    seq_trials = []
    for t in trials:
        t1 = time.perf_counter()
        run_accuracy(AccuracyConfig.from_dict(t.config), root / "seq" / t.name, progress=False)
        seq_trials.append(time.perf_counter() - t1)
    seq = time.perf_counter() - t0

    # where the sweep's time goes: Ray start-up, the trials (first and last file each wrote,
    # as wall-clock stamps), Tune's wrap-up, Ray shut-down
    stamps: dict[str, float] = {}
    start_ray, fit = sw._start_ray, sw._fit

    cpu: dict[str, RayCPU] = {}

    class _Ray:  # samples Ray's processes' CPU time once more just before they end
        def __init__(self, ray):
            self.ray = ray

        def shutdown(self):
            cpu["kinds"] = cpu["s"].stop()
            self.ray.shutdown()

    def timed_start(*a, **k):
        stamps["init0"] = time.time()
        cpu["s"] = RayCPU(interval=1.0).start()  # about 6 ms of CPU a second
        r = start_ray(*a, **k)
        stamps["init1"] = time.time()
        return _Ray(r)

    def timed_fit(*a, **k):
        stamps["fit0"] = time.time()
        r = fit(*a, **k)
        stamps["fit1"] = time.time()
        return r

    sw._start_ray, sw._fit = timed_start, timed_fit
    t0 = time.perf_counter()
    w0 = time.time()
    rep = sw.run_sweep("accuracy", trials, root / "sweep", cpus=args.cpus, log=lambda *a: None)
    ray_s = time.perf_counter() - t0
    w1 = time.time()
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
    print("sequential trials: " + ", ".join(f"{x:.1f} s" for x in seq_trials))
    print(f"  Ray start-up (ray.init): {stamps['init1'] - stamps['init0']:6.1f} s")
    for t in trials:
        files = [f for f in Path(t.out_dir).rglob("*") if f.is_file() and "_tune" not in f.parts]
        first = min(f.stat().st_mtime for f in files)
        last = max(f.stat().st_mtime for f in files)
        print(
            f"  trial {t.name}: first file at +{first - stamps['fit0']:5.1f} s of fit, "
            f"last at +{last - stamps['fit0']:5.1f} s (span {last - first:5.1f} s)"
        )
    print(f"  Tuner.fit in all: {stamps['fit1'] - stamps['fit0']:6.1f} s")
    print(
        f"  Ray shut-down and the rest: {w1 - stamps['fit1']:6.1f} s; before ray.init: "
        f"{stamps['init0'] - w0:5.1f} s"
    )
    print("CPU-seconds of the processes the local Ray started (sampled every 1 s, /proc):")
    print(table(cpu["kinds"]))


if __name__ == "__main__":
    main()
