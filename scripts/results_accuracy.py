"""Make docs/results.md's numbers: every method x seed of the accuracy experiment, then a summary.

    .venv/bin/python scripts/results_accuracy.py --out runs/results --jobs 2
    .venv/bin/python scripts/results_accuracy.py --out runs/results --summary-only [--at-sweep N]

Runs are resumable (each run directory checkpoints every sweep; a finished run is skipped), so
rerunning the same command after an interruption finishes only what is missing. The summary
(``summary.csv``, ``summary.json``, ``curves.png``) gives per method the final-sweep accuracy and
true size with mean and 95% percentile-bootstrap intervals over seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from sb3_initsets.experiments.accuracy import METHODS as ALL_METHODS

#: the results table's methods: every learner and the random guess ("always" learns nothing)
METHODS = [m for m in ALL_METHODS if m != "always"]


def _one(method: str, seed: int, out: str, preset: str, overrides: dict) -> str:
    import torch

    from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy

    torch.set_num_threads(1)
    cfg = AccuracyConfig.from_preset(preset, method=method, seed=seed, **overrides)
    res = run_accuracy(cfg, out, progress=False)
    return f"{method} seed {seed}: acc {res.overall_accuracy[-1]:.3f} size {res.overall_true_size[-1]:.3f}"


def _finished(d: Path, episodes: int) -> bool:
    """Done, with every metric the summary reads (a run finished by an older version is
    reopened from its last checkpoint, which runs no sweep and rewrites its metrics)."""
    f = d / "metrics.json"
    if not f.exists():
        return False
    j = json.loads(f.read_text())
    return j["episodes_done"] >= episodes and "overall_balanced_accuracy" in j


def _per_seed(runs: list[dict], n_ep: int, key: str) -> np.ndarray:
    """``[seed, sweep]`` of an overall metric (NaN where it was undefined or is missing)."""
    return np.array(
        [[np.nan if v is None else v for v in j.get(key, [None] * n_ep)[:n_ep]] for j in runs],
        dtype=float,
    )


def bootstrap_ci(x: np.ndarray, n: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of the mean of ``x`` (resampling seeds)."""
    rng = np.random.default_rng(seed)
    means = rng.choice(x, size=(n, len(x)), replace=True).mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def summarise(out: Path, methods: list[str], seeds: list[int], upto: int | None = None) -> dict:
    """Per method, the metrics at the last sweep all its seeds have (or at sweep ``upto``,
    1-based, written to ``summary-sweepN.*`` and ``curves-sweepN.png``)."""
    tag = "" if upto is None else f"-sweep{upto}"
    rows, curves = {}, {}
    for m in methods:
        runs = []
        for s in seeds:
            f = out / f"{m}-seed{s}" / "metrics.json"
            if f.exists():
                runs.append(json.loads(f.read_text()))
        if not runs:
            continue
        n_ep = min(len(j["overall_accuracy"]) for j in runs)
        if upto is not None:
            if n_ep < upto:
                continue
            n_ep = upto

        A, S = _per_seed(runs, n_ep, "overall_accuracy"), _per_seed(runs, n_ep, "overall_true_size")
        P, BA = (
            _per_seed(runs, n_ep, "overall_predicted_size"),
            _per_seed(runs, n_ep, "overall_balanced_accuracy"),
        )
        R, SP = (
            _per_seed(runs, n_ep, "overall_recall"),
            _per_seed(runs, n_ep, "overall_specificity"),
        )
        curves[m] = (A, BA, S)
        rows[m] = {
            "seeds": len(A),
            "episodes": n_ep,
            "accuracy": float(A[:, -1].mean()),
            "accuracy_ci": bootstrap_ci(A[:, -1]),
            "true_size": float(S[:, -1].mean()),
            "true_size_ci": bootstrap_ci(S[:, -1]),
            "predicted_size": float(P[:, -1].mean()),
            # what saying "no" everywhere would score on this run's own outcomes
            "no_everywhere_accuracy": float(1 - S[:, -1].mean()),
            "balanced_accuracy": float(BA[:, -1].mean()),
            "balanced_accuracy_ci": bootstrap_ci(BA[:, -1]),
            "recall": float(R[:, -1].mean()),
            "recall_ci": bootstrap_ci(R[:, -1]),
            "specificity": float(SP[:, -1].mean()),
            "specificity_ci": bootstrap_ci(SP[:, -1]),
            "accuracy_mean_over_sweeps": float(A.mean()),
            "accuracy_mean_over_sweeps_ci": bootstrap_ci(A.mean(axis=1)),
            "per_seed_accuracy": A[:, -1].round(4).tolist(),
            "per_seed_true_size": S[:, -1].round(4).tolist(),
            "per_seed_balanced_accuracy": BA[:, -1].round(4).tolist(),
            "true_size_curve": S.mean(axis=0).round(4).tolist(),
        }
    (out / f"summary{tag}.json").write_text(json.dumps(rows, indent=1))
    with open(out / f"summary{tag}.csv", "w") as f:
        cols = ("accuracy", "true_size", "balanced_accuracy", "recall", "specificity")
        f.write("method,seeds,episodes," + ",".join(f"{c},{c}_lo,{c}_hi" for c in cols) + "\n")
        for m, r in rows.items():
            vals = ",".join(f"{r[c]:.4f},{r[c + '_ci'][0]:.4f},{r[c + '_ci'][1]:.4f}" for c in cols)
            f.write(f"{m},{r['seeds']},{r['episodes']},{vals}\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 3, figsize=(15, 4))
        for m, Zs in curves.items():
            x = np.arange(Zs[0].shape[1])
            for ax, Z in zip(axes, Zs):
                lo_hi = np.array([bootstrap_ci(Z[:, t]) for t in x])
                (line,) = ax.plot(x, Z.mean(axis=0), label=m)
                ax.fill_between(x, lo_hi[:, 0], lo_hi[:, 1], alpha=0.15, color=line.get_color())
        axes[0].set_title("initiation accuracy (all options)")
        axes[1].set_title("balanced accuracy (mean of recall and specificity)")
        axes[2].set_title("true initiation-set size (all options)")
        for ax in axes:
            ax.set_xlabel("sweep")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"curves{tag}.png", dpi=110)
    except ImportError:
        pass
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/results")
    p.add_argument("--methods", nargs="+", default=METHODS)
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    p.add_argument("--preset", default="cpu")
    p.add_argument("--overrides", default="{}", help="JSON AccuracyConfig overrides")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--summary-only", action="store_true")
    p.add_argument(
        "--at-sweep", type=int, default=None, help="summarise the first N sweeps (1-based) only"
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    overrides = json.loads(args.overrides)
    if not args.summary_only:
        from sb3_initsets.experiments.accuracy import AccuracyConfig

        episodes = AccuracyConfig.from_preset(args.preset, **overrides).episodes
        todo = [
            (m, s)
            for s in args.seeds
            for m in args.methods
            if not _finished(out / f"{m}-seed{s}", episodes)
        ]
        print(f"{len(todo)} runs to do", flush=True)
        with ProcessPoolExecutor(args.jobs) as pool:
            futs = [
                pool.submit(_one, m, s, str(out / f"{m}-seed{s}"), args.preset, overrides)
                for m, s in todo
            ]
            for f in as_completed(futs):
                print(f.result(), flush=True)
    rows = summarise(out, args.methods, args.seeds, args.at_sweep)
    for m, r in rows.items():
        print(
            f"{m:20s} n={r['seeds']} acc {r['accuracy']:.3f} [{r['accuracy_ci'][0]:.3f}, "
            f"{r['accuracy_ci'][1]:.3f}]  size {r['true_size']:.3f} [{r['true_size_ci'][0]:.3f}, "
            f"{r['true_size_ci'][1]:.3f}]  balanced {r['balanced_accuracy']:.3f} "
            f"[{r['balanced_accuracy_ci'][0]:.3f}, {r['balanced_accuracy_ci'][1]:.3f}]"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
