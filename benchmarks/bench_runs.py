"""Cost of safe run directories: this tree against a baseline commit, measured in one run.

Measures, interleaving the two trees (each in its own subprocess, ``PYTHONPATH`` = that tree):

- the per-episode time of a symbolic FourRooms accuracy run (checkpoint every episode), as the
  median time between consecutive episodes' metric writes;
- the write time and size of one experiment checkpoint, per domain (FourRooms symbolic and
  image; Montezuma with ``--montezuma``), and the time to resume from it;
- save and load time, and file size, of a full IVF with a 1e5-transition replay (in this
  process: the baseline's way is ``torch.save(state_dict)`` + ``torch.load(weights_only=False)``,
  which is what the previous release did).

    python benchmarks/bench_runs.py                      # baseline: the commit before rundir
    python benchmarks/bench_runs.py --baseline a8809fb --reps 2 --montezuma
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
stamps, ck = [], []
write_metrics, checkpoint = A._write_metrics, A._checkpoint
def timed_metrics(*a, **k):
    stamps.append(time.perf_counter()); return write_metrics(*a, **k)
def timed_checkpoint(*a, **k):
    t = time.perf_counter(); r = checkpoint(*a, **k); ck.append(time.perf_counter() - t); return r
A._write_metrics, A._checkpoint = timed_metrics, timed_checkpoint
resume_fn = "_resume" if hasattr(A, "_resume") else "_maybe_resume"
resume_t = []
real_resume = getattr(A, resume_fn)
def timed_resume(*a, **k):
    t = time.perf_counter(); r = real_resume(*a, **k); resume_t.append(time.perf_counter() - t); return r
setattr(A, resume_fn, timed_resume)
out = tempfile.mkdtemp(prefix="bench_runs_")
cfg = A.AccuracyConfig(env_id=env, episodes=episodes, **kw)
t0 = time.perf_counter()
A.run_accuracy(cfg, out, progress=False)
total = time.perf_counter() - t0
import os
size = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(os.path.join(out, "checkpoint")) for f in fs)
resume = None
if "--resume" in sys.argv:
    A.run_accuracy(A.AccuracyConfig(env_id=env, episodes=episodes + 1, **kw), out, progress=False)
    resume = resume_t[0] if resume_t else None
per_episode = float(np.median(np.diff(stamps[: episodes]))) if episodes > 1 else None
print(json.dumps({"total_s": total, "per_episode_s": per_episode, "checkpoint_s": ck[0],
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


SYMBOLIC_KW = {"policy_updates": 200, "ivf_updates": 100, "method": "weighted"}
DOMAINS = {
    "InitSet-FourRooms-Symbolic-v0": {"method": "weighted"},
    "InitSet-FourRooms-v0": {
        "method": "weighted",
        "env_kwargs": {"horizon": 10},
        "policy_updates": 20,
        "ivf_updates": 20,
        "policy_kwargs": {"buffer_size": 100_000, "learning_starts": 10**9},
    },
    "InitSet-MontezumaRevenge-v0": {
        "method": "weighted",
        "env_kwargs": {"horizon": 10},
        "n_envs": 64,
        "policy_updates": 20,
        "ivf_updates": 20,
        "policy_kwargs": {"buffer_size": 30_000, "learning_starts": 10**9},
        "learner_kwargs": {
            "ivf_kwargs": {"buffer_size": 30_000},
            "classifier_kwargs": {"max_examples": 5_000},
        },
    },
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default="314df00~1", help="git ref of the 'before' tree")
    p.add_argument("--reps", type=int, default=2, help="interleaved runs per tree")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--montezuma", action="store_true", help="also Montezuma (slow envs)")
    p.add_argument("--skip-episodes", action="store_true")
    args = p.parse_args()
    base = export(args.baseline)
    trees = {"before": base, "after": ROOT}
    print(f"baseline {args.baseline} exported to {base}; this tree: {ROOT}")

    r = ivf_save_load()
    print(
        f"IVF, 1e5-transition replay: save {r['old_save']:.3f} s -> {r['new_save']:.3f} s "
        f"({r['new_save'] / r['old_save']:.2f}x), load {r['old_load']:.3f} s -> "
        f"{r['new_load']:.3f} s ({r['new_load'] / r['old_load']:.2f}x), file "
        f"{r['old_bytes'] / 1e6:.1f} MB -> {r['new_bytes'] / 1e6:.1f} MB"
    )
    if not args.skip_episodes:
        per: dict[str, list[float]] = {"before": [], "after": []}
        for _ in range(args.reps):
            for name, tree in trees.items():
                res = worker(
                    tree, "InitSet-FourRooms-Symbolic-v0", args.episodes, SYMBOLIC_KW, False
                )
                per[name].append(res["per_episode_s"])
                print(f"  {name}: per-episode {res['per_episode_s']:.2f} s")
        b, a = statistics.median(per["before"]), statistics.median(per["after"])
        print(
            f"FourRooms symbolic accuracy run ({SYMBOLIC_KW}, checkpoint every episode): "
            f"per-episode {b:.2f} s -> {a:.2f} s ({a / b:.3f}x)"
        )
    domains = [d for d in DOMAINS if args.montezuma or "Montezuma" not in d]
    for env in domains:
        row = {}
        for name, tree in trees.items():
            row[name] = worker(tree, env, 1, DOMAINS[env], resume=True)
        b, a = row["before"], row["after"]
        print(
            f"{env}: checkpoint write {b['checkpoint_s']:.2f} s -> {a['checkpoint_s']:.2f} s "
            f"({a['checkpoint_s'] / b['checkpoint_s']:.2f}x), size "
            f"{b['checkpoint_bytes'] / 1e6:.1f} MB -> {a['checkpoint_bytes'] / 1e6:.1f} MB, "
            f"resume {b['resume_s']:.2f} s -> {a['resume_s']:.2f} s "
            f"({a['resume_s'] / b['resume_s']:.2f}x)"
        )


if __name__ == "__main__":
    main()
