"""CPU-seconds of Ray's own processes during a 4-trial `initsets sweep` on a local Ray.

Counts the CPU time (user + system, from /proc) of every process the local Ray starts (GCS,
raylet, agents, idle and trial workers) and of the driver (Tune's controller; less the sampler thread's own CPU), which measures
Ray's own cost even on a machine that other work shares (unlike wall-clock times; see
bench_ray_sweep.py for those). Arms, interleaved A B A B ...:

- ``before``: ``ray.init`` as the library called it before the lean settings (no dashboard,
  nothing else turned off);
- ``lean``: the library's local-Ray settings (:data:`sb3_initsets.experiments.sweep.LOCAL_RAY`).

Trials: accuracy on the ``cpu`` preset (``initsets accuracy``'s), binary and weighted x seeds 0
and 1, ``--episodes 2 --horizon 10`` (a few seconds each), on 2 CPUs.

    python benchmarks/bench_ray_cpu.py --rounds 2
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ray_cpu import RayCPU, driver_cpu, kind_of, table  # noqa: E402

from sb3_initsets.experiments import sweep as sw  # noqa: E402
from sb3_initsets.experiments.accuracy import PRESETS  # noqa: E402


def one(arm: str, root: Path, episodes: int, horizon: int, cpus: int) -> dict:
    trials = sw.plan_trials(
        "accuracy",
        {**PRESETS["cpu"], "episodes": episodes, "horizon": horizon, "checkpoint_every": 0},
        root / arm,
        methods=["binary", "weighted"],
        seeds=[0, 1],
    )
    saved, env = dict(sw.LOCAL_RAY), dict(os.environ)
    if arm == "before":
        sw.LOCAL_RAY.clear()
    sampler: dict[str, RayCPU] = {}
    start_ray = sw._start_ray

    class _Ray:
        def __init__(self, ray):
            self.ray = ray

        def shutdown(self):
            sampler["s"].kinds = sampler["s"].stop()
            self.ray.shutdown()

    def start(*a, **k):
        sampler["s"] = RayCPU().start()
        return _Ray(start_ray(*a, **k))

    sw._start_ray = start
    c0, t0 = driver_cpu(), time.perf_counter()
    try:
        rep = sw.run_sweep("accuracy", trials, root / arm, cpus=cpus, log=lambda *a: None)
    finally:
        sw._start_ray = start_ray
        sw.LOCAL_RAY.clear()
        sw.LOCAL_RAY.update(saved)
        ours = {"RAY_worker_niceness", *saved.get("env", {})} - set(env)
        # run_sweep undoes what it set (Ray itself sets RAY_USAGE_STATS_ENABLED=0 and more)
        assert not ours & {k for k in os.environ if k != "RAY_USAGE_STATS_ENABLED"}, ours
        os.environ.clear()
        os.environ.update(env)
    assert not rep.failed, rep.failed
    return {
        "kinds": sampler["s"].kinds,
        "threads": sampler["s"].thread_names("trial worker"),
        "procs": [
            (kind_of(sampler["s"].cmd.get(pid, "")), c, sampler["s"].cmd.get(pid, "")[:100])
            for pid, c in sampler["s"].cpu.items()
        ],
        "driver": driver_cpu() - c0 - sampler["s"].own_cpu,  # less the sampler thread's
        "sampler": sampler["s"].own_cpu,
        "wall": time.perf_counter() - t0,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--horizon", type=int, default=10)
    p.add_argument("--cpus", type=int, default=2)
    p.add_argument("--show", action="store_true", help="list every process")
    args = p.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench_ray_cpu_"))
    res: dict[str, list] = {"before": [], "lean": []}
    for r in range(args.rounds):
        for arm in ("before", "lean"):
            x = one(arm, root / f"r{r}", args.episodes, args.horizon, args.cpus)
            res[arm].append(x)
            print(
                f"round {r} {arm}: wall {x['wall']:.1f} s, driver CPU {x['driver']:.2f} s "
                f"(sampler thread's {x['sampler']:.2f} s not counted)"
            )
            print(table(x["kinds"]))
            top = list(x["threads"].items())[:8]
            print("  trial workers' threads: " + ", ".join(f"{n} {c:.2f}" for n, c in top))
            if args.show:
                for k, c, cmd in sorted(x["procs"]):
                    print(f"    {k:28s} {c:7.2f}  {cmd}")
    print("\nmean over rounds, CPU-seconds:")
    for arm, xs in res.items():
        own = [
            sum(c for k, (n, c) in x["kinds"].items() if k != "trial worker: Python threads")
            for x in xs
        ]
        trial = [x["kinds"].get("trial worker: Python threads", (0, 0.0))[1] for x in xs]
        drv = [x["driver"] for x in xs]
        print(
            f"  {arm:7s} Ray processes (not the trials) {sum(own) / len(own):6.2f}, "
            f"driver {sum(drv) / len(drv):6.2f}, trials' main threads {sum(trial) / len(trial):6.2f}"
        )


if __name__ == "__main__":
    main()
