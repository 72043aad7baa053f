"""Cost of safe run directories: this tree against a baseline commit, measured in one run.

Measures, interleaving the two trees (each in its own subprocess, ``PYTHONPATH`` = that tree):

- the per-episode time of a symbolic FourRooms accuracy run (checkpoint every episode), as the
  median time between consecutive episodes' metric writes;
- the write time and size of one experiment checkpoint, per domain (FourRooms symbolic and
  image; Montezuma with ``--montezuma``), and the time to resume from it;
- save and load time, and file size, of a full IVF with a 1e5-transition replay (in this
  process: the baseline's way is ``torch.save(state_dict)`` + ``torch.load(weights_only=False)``,
  which is what the previous release did).

    python benchmarks/bench_runs.py                 # baseline f26137e: main before runs merged
    python benchmarks/bench_runs.py --reps 5 --parts episodes checkpoints --montezuma
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the worker: runs inside either tree, prints one JSON line
WORKER = r"""
import json, sys, time, tempfile
import numpy as np
from sb3_initsets.experiments import accuracy as A
env, episodes, kw = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
stamps, cpu_stamps, ck, ck_cpu = [], [], [], []
def _name(*candidates):  # the function's name in this tree (renamed when the module split)
    return next(c for c in candidates if hasattr(A, c))
metrics_fn, checkpoint_fn = _name("write_metrics", "_write_metrics"), _name("write_checkpoint", "_checkpoint")
write_metrics, checkpoint = getattr(A, metrics_fn), getattr(A, checkpoint_fn)
def timed_metrics(*a, **k):
    stamps.append(time.perf_counter()); cpu_stamps.append(time.process_time())
    return write_metrics(*a, **k)
def timed_checkpoint(*a, **k):
    t, c = time.perf_counter(), time.process_time(); r = checkpoint(*a, **k)
    ck.append(time.perf_counter() - t); ck_cpu.append(time.process_time() - c); return r
setattr(A, metrics_fn, timed_metrics)
setattr(A, checkpoint_fn, timed_checkpoint)
resume_fn = _name("resume_run", "_resume", "_maybe_resume")
resume_t = []
real_resume = getattr(A, resume_fn)
def timed_resume(*a, **k):
    t = time.perf_counter(); r = real_resume(*a, **k); resume_t.append(time.perf_counter() - t); return r
setattr(A, resume_fn, timed_resume)
out = tempfile.mkdtemp(prefix="bench_runs_")
def make_cfg(n):
    k = dict(kw)
    preset = k.pop("preset", None)
    if preset:
        return A.AccuracyConfig.from_preset(preset, env_id=env, episodes=n, **k)
    return A.AccuracyConfig(env_id=env, episodes=n, **k)
cfg = make_cfg(episodes)
t0 = time.perf_counter()
A.run_accuracy(cfg, out, progress=False)
total = time.perf_counter() - t0
import os
size = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(os.path.join(out, "checkpoint")) for f in fs)
resume = None
if "--resume" in sys.argv:
    n_fresh = len(resume_t)  # the baseline also calls its resume function on a fresh run
    A.run_accuracy(make_cfg(episodes + 1), out, progress=False)
    resume = resume_t[n_fresh] if len(resume_t) > n_fresh else None
per_episode = float(np.median(np.diff(stamps[:episodes]))) if episodes > 1 else None
per_episode_cpu = float(np.median(np.diff(cpu_stamps[:episodes]))) if episodes > 1 else None
import hashlib
sha = hashlib.sha256(open(os.path.join(out, "metrics.csv"), "rb").read()).hexdigest()[:12]
import shutil
shutil.rmtree(out, ignore_errors=True)  # image checkpoints are large
print(json.dumps({"metrics_sha": sha, "total_s": total, "per_episode_s": per_episode, "per_episode_cpu_s": per_episode_cpu,
                  "checkpoint_s": float(np.median(ck)), "checkpoint_cpu_s": float(np.median(ck_cpu)),
                  "checkpoint_bytes": size, "resume_s": resume}))
"""


def export(ref: str) -> Path:
    """The baseline commit's files in a temporary folder (git archive: nothing is checked out)."""
    d = Path(tempfile.mkdtemp(prefix="bench_runs_base_"))
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", str(d)], input=tar.stdout, check=True)
    return d


def worker(tree: Path, env: str, episodes: int, kw: dict, resume: bool) -> dict:
    cmd = [sys.executable, "-c", WORKER, env, str(episodes), json.dumps(kw)]
    cmd += ["--resume"] if resume else []
    envv = {**os.environ, "PYTHONPATH": str(tree)}
    r = subprocess.run(cmd, env=envv, capture_output=True, text=True, cwd=tempfile.gettempdir())
    if r.returncode:
        raise RuntimeError(f"worker failed in {tree}:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def ivf_save_load(n: int = 100_000) -> dict[str, float]:
    import gymnasium as gym
    import numpy as np
    import torch

    import gym_options  # noqa: F401
    from sb3_initsets.learners import IVF

    view = gym.make("InitSet-FourRooms-Symbolic-v0")
    ivf = IVF(
        view.observation_space["observation"],
        view.unwrapped.goal_space,
        view.action_space,
        buffer_size=n,
        seed=0,
    )
    rng = np.random.default_rng(0)
    o = rng.random((n, 3)).astype(np.float32)
    g = rng.random((n, 2)).astype(np.float32)
    ivf.add(o, g, rng.integers(0, 3, n), o, rng.random(n).astype(np.float32), np.zeros(n, bool))
    ivf.update(10)
    d = Path(tempfile.mkdtemp(prefix="bench_ivf_"))
    res: dict[str, float] = {}
    for _rep in range(3):
        t = time.perf_counter()
        torch.save(ivf.state_dict(), d / "old.pt")
        res.setdefault("old_save", []).append(time.perf_counter() - t)
        t = time.perf_counter()
        IVF.from_state_dict(torch.load(d / "old.pt", weights_only=False))
        res.setdefault("old_load", []).append(time.perf_counter() - t)
        t = time.perf_counter()
        ivf.save(d / "new.pt")
        res.setdefault("new_save", []).append(time.perf_counter() - t)
        t = time.perf_counter()
        back = IVF.load(d / "new.pt")
        res.setdefault("new_load", []).append(time.perf_counter() - t)
    assert back.size == n
    out = {k: statistics.median(v) for k, v in res.items()}
    out["old_bytes"] = (d / "old.pt").stat().st_size
    out["new_bytes"] = (d / "new.pt").stat().st_size
    return out


#: the per-episode run: the ``cpu`` preset (symbolic FourRooms, every 4th start state, DQN
#: 256x256 trained online), checkpoint every episode; exists in both trees
SYMBOLIC_KW = {"preset": "cpu", "method": "weighted", "checkpoint_every": 1}
#: ``--stride``: every k-th start state (the preset's 4 by default); a larger stride makes an
#: episode cheaper and the checkpoint's share of it larger (a conservative overhead test)
#: one-episode runs sized like the CLI's image presets (replays as ``initsets accuracy`` builds
#: them), horizon 10 so that a rollout is cheap; the checkpoint is what is measured
DOMAINS = {
    "InitSet-FourRooms-Symbolic-v0": {"preset": "cpu", "method": "weighted"},
    # no gradient steps (learning_starts out of reach): only the checkpoint is of interest
    "InitSet-FourRooms-v0": {
        "method": "weighted",
        "env_kwargs": {"horizon": 10},
        "start_state_stride": 4,
        "ivf_learning_starts": 10**9,
        "policy_kwargs": {"buffer_size": 100_000, "learning_starts": 10**9},
    },
    # no gradient steps either (on this CPU one Montezuma episode's updates take many minutes);
    # the replays hold the same transitions, so the checkpoint is the one-episode checkpoint
    "InitSet-MontezumaRevenge-v0": {
        "method": "weighted",
        "env_kwargs": {"horizon": 10},
        "n_envs": 64,
        "ivf_learning_starts": 10**9,
        "policy_kwargs": {"buffer_size": 30_000, "learning_starts": 10**9},
        "learner_kwargs": {
            "ivf_kwargs": {"buffer_size": 30_000},
            "classifier_kwargs": {"max_examples": 5_000},
        },
    },
}


def ivf_report() -> None:
    r = ivf_save_load()
    print(
        f"IVF, 1e5-transition replay: save {r['old_save']:.3f} s -> {r['new_save']:.3f} s "
        f"({r['new_save'] / r['old_save']:.2f}x), load {r['old_load']:.3f} s -> "
        f"{r['new_load']:.3f} s ({r['new_load'] / r['old_load']:.2f}x), file "
        f"{r['old_bytes'] / 1e6:.1f} MB -> {r['new_bytes'] / 1e6:.1f} MB",
        flush=True,
    )


def _spread(ratios: list[float]) -> str:
    return f"median {statistics.median(ratios):.3f}x, range {min(ratios):.3f}-{max(ratios):.3f}"


def episodes(trees: dict[str, Path], reps: int, n_episodes: int, stride: int | None) -> None:
    """Per-episode time, the two trees alternating; one ratio per (before, after) pair."""
    kw = {**SYMBOLIC_KW, **({"start_state_stride": stride} if stride else {})}
    per: dict[str, list[float]] = {"before": [], "after": []}
    cpu: dict[str, list[float]] = {"before": [], "after": []}
    ck: dict[str, list[float]] = {"before": [], "after": []}
    size: dict[str, int] = {}
    digests: set[str] = set()
    for _ in range(reps):
        for name, tree in trees.items():
            res = worker(tree, "InitSet-FourRooms-Symbolic-v0", n_episodes, kw, False)
            per[name].append(res["per_episode_s"])
            cpu[name].append(res["per_episode_cpu_s"])
            ck[name].append(res["checkpoint_s"])
            size[name] = res["checkpoint_bytes"]
            digests.add(res["metrics_sha"])
            print(
                f"  {name}: per-episode {res['per_episode_s']:.3f} s wall, "
                f"{res['per_episode_cpu_s']:.3f} s CPU; checkpoint write "
                f"{res['checkpoint_s']:.3f} s, {res['checkpoint_bytes'] / 1e6:.1f} MB",
                flush=True,
            )
    ratios = [a / b for a, b in zip(per["after"], per["before"])]
    cpu_ratios = [a / b for a, b in zip(cpu["after"], cpu["before"])]
    ck_ratios = [a / b for a, b in zip(ck["after"], ck["before"])]
    print(
        f"  symbolic checkpoint (median of the runs' per-episode writes) "
        f"{statistics.median(ck['before']):.3f} s -> {statistics.median(ck['after']):.3f} s, "
        f"after/before {_spread(ck_ratios)}; size {size['before'] / 1e6:.1f} MB -> "
        f"{size['after'] / 1e6:.1f} MB",
        flush=True,
    )
    same = "identical" if len(digests) == 1 else "DIFFERENT"
    print(
        f"FourRooms symbolic accuracy run ({kw}, {n_episodes} episodes, {reps} pairs): "
        f"per-episode {statistics.median(per['before']):.3f} s -> "
        f"{statistics.median(per['after']):.3f} s wall, after/before {_spread(ratios)}; CPU "
        f"{statistics.median(cpu['before']):.3f} s -> {statistics.median(cpu['after']):.3f} s, "
        f"after/before {_spread(cpu_ratios)}; "
        f"metrics.csv {same} in both trees",
        flush=True,
    )


def checkpoints(
    trees: dict[str, Path], reps: int, montezuma: bool, stride: int | None, only_after: bool
) -> None:
    """Checkpoint write / resume time and size per domain; the trees alternate ``reps`` times."""
    envs = [d for d in DOMAINS if montezuma or "Montezuma" not in d]
    for env in sorted(envs, key=lambda d: "Montezuma" not in d):  # the slowest first
        n = 1 if "Montezuma" in env else reps
        kw = dict(DOMAINS[env])
        if stride and env == "InitSet-FourRooms-Symbolic-v0":
            kw["start_state_stride"] = stride
        names = ["after"] if only_after and "Montezuma" in env else list(trees)
        rows: dict[str, list[dict]] = {"before": [], "after": []}
        for _ in range(n):
            for name in names:
                rows[name].append(worker(trees[name], env, 1, kw, resume="Montezuma" not in env))
        if not rows["before"]:
            a = rows["after"][0]
            print(
                f"{env} (this tree only): checkpoint write {a['checkpoint_s']:.3f} s wall, "
                f"{a['checkpoint_cpu_s']:.3f} s CPU, size {a['checkpoint_bytes'] / 1e6:.1f} MB",
                flush=True,
            )
            continue
        b, a = rows["before"], rows["after"]
        med = lambda rs, k: statistics.median(r[k] for r in rs)  # noqa: E731
        w = [x["checkpoint_s"] / y["checkpoint_s"] for x, y in zip(a, b)]
        r = [x["resume_s"] / y["resume_s"] for x, y in zip(a, b)]
        print(
            f"{env} ({n} pairs): checkpoint write {med(b, 'checkpoint_s'):.3f} s -> "
            f"{med(a, 'checkpoint_s'):.3f} s ({_spread(w)}), size "
            f"{b[0]['checkpoint_bytes'] / 1e6:.1f} MB -> {a[0]['checkpoint_bytes'] / 1e6:.1f} MB, "
            f"resume (read + load) {med(b, 'resume_s'):.3f} s -> {med(a, 'resume_s'):.3f} s "
            f"({_spread(r)})",
            flush=True,
        )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--baseline",
        default="f26137e",
        help="git ref of the 'before' tree (main before runs merged)",
    )
    p.add_argument("--reps", type=int, default=2, help="interleaved runs per tree")
    p.add_argument(
        "--checkpoint-reps", type=int, default=1, help="the same for --parts checkpoints"
    )
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--montezuma", action="store_true", help="also Montezuma (slow envs)")
    p.add_argument(
        "--montezuma-after-only",
        action="store_true",
        help="Montezuma in this tree only (the previous release wrote GBs of pickle)",
    )
    p.add_argument("--stride", type=int, default=None, help="start-state stride, symbolic runs")
    p.add_argument(
        "--parts",
        nargs="+",
        choices=["ivf", "episodes", "checkpoints"],
        default=["ivf", "episodes", "checkpoints"],
    )
    args = p.parse_args()
    base = export(args.baseline)
    trees = {"before": base, "after": ROOT}
    print(f"baseline {args.baseline} exported to {base}; this tree: {ROOT}", flush=True)
    if "ivf" in args.parts:
        ivf_report()
    if "episodes" in args.parts:
        episodes(trees, args.reps, args.episodes, args.stride)
    if "checkpoints" in args.parts:
        checkpoints(
            trees, args.checkpoint_reps, args.montezuma, args.stride, args.montezuma_after_only
        )


if __name__ == "__main__":
    main()
