"""Plots and summaries of manipulation runs (the CSVs that ``run_manipulation`` writes).

Functions:
    load_run: a run directory's config, episode rows and evaluation rows.
    moving_average: trailing mean over a window (shorter at the start).
    plot_run: ``success.png``, ``accuracy.png``, ``size.png`` of one run.
    compare_runs: per-condition curves with 95% confidence bands over seeds, and a table.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["load_run", "moving_average", "plot_run", "compare_runs", "condition_name"]


def _read(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        return {}
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def load_run(
    run_dir: str | Path,
) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(config, episodes, evaluations)``; the CSV columns as float arrays."""
    d = Path(run_dir)
    cfg = json.loads((d / "config.json").read_text())
    return cfg, _read(d / "episodes.csv"), _read(d / "evaluations.csv")


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` values (over all values so far at the start)."""
    x = np.asarray(x, np.float64)
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


def condition_name(cfg: dict[str, Any]) -> str:
    """``weighted+bonus0.5``, ``binary``, ``random`` ... (the bonus in use, if any)."""
    from sb3_initsets.experiments.manipulation import DEFAULT_BONUS

    b = DEFAULT_BONUS[cfg["method"]] if cfg.get("bonus") is None else float(cfg["bonus"])
    if cfg["method"] == "random" or b == 0:
        return cfg["method"]
    return f"{cfg['method']}+bonus{b:g}"


def _window(n: int) -> int:
    return int(min(500, max(10, n // 10)))


def plot_run(run_dir: str | Path) -> list[Path]:
    """Write success.png, accuracy.png and size.png into ``run_dir``."""
    d = Path(run_dir)
    cfg, ep, ev = load_run(d)
    label = f"{cfg['task']}, {condition_name(cfg)}, seed {cfg['seed']}"
    paths = []
    if ep:
        w = _window(len(ep["success"]))
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(ep["steps"], moving_average(ep["success"], w))
        ax.set(
            title=f"Training success ({w}-episode mean): {label}",
            xlabel="environment steps",
            ylabel="success of the chosen starts",
            ylim=(-0.02, 1.02),
        )
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(d / "success.png", dpi=110)
        plt.close(fig)
        paths.append(d / "success.png")
    if ev:
        for name, cols, ylabel in (
            ("accuracy", ("accuracy",), "initiation accuracy over S0"),
            ("size", ("true_size", "predicted_size"), "fraction of S0"),
        ):
            fig, ax = plt.subplots(figsize=(6, 4))
            for c in cols:
                ax.plot(ev["steps"], ev[c], marker="o", label=c.replace("_", " "))
            ax.set(
                title=f"{name.capitalize()}: {label}",
                xlabel="environment steps",
                ylabel=ylabel,
                ylim=(-0.02, 1.02),
            )
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            fig.tight_layout()
            fig.savefig(d / f"{name}.png", dpi=110)
            plt.close(fig)
            paths.append(d / f"{name}.png")
    return paths


def _ci95(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and the half-width of the t-based 95% confidence interval over axis 0."""
    from scipy import stats

    m = a.mean(axis=0)
    n = a.shape[0]
    if n < 2:
        return m, np.zeros_like(m)
    return m, stats.t.ppf(0.975, n - 1) * a.std(axis=0, ddof=1) / np.sqrt(n)


def compare_runs(run_dirs: Sequence[str | Path], out: str | Path, *, grid: int = 200) -> str:
    """Curves per condition (mean and 95% band over seeds) and a Markdown table of per-seed
    numbers: final-window training success, last evaluation's accuracy and sizes."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups: dict[str, list[tuple[dict, dict, dict]]] = defaultdict(list)
    task = None
    for d in run_dirs:
        cfg, ep, ev = load_run(d)
        if not ep:
            continue
        task = cfg["task"]
        groups[condition_name(cfg)].append((cfg, ep, ev))
    if not groups:
        raise ValueError(f"no finished episodes in {list(map(str, run_dirs))}")
    max_steps = min(max(ep["steps"][-1] for _, ep, _ in runs) for runs in groups.values())
    xs = np.linspace(0, max_steps, grid)
    rows = [
        "| condition | seed | steps | episodes | success (last 20% of episodes) | "
        "accuracy | true size | predicted size |",
        "|---|---|---|---|---|---|---|---|",
    ]
    figs = {
        k: plt.subplots(figsize=(6.5, 4))
        for k in ("success", "accuracy", "true_size", "predicted_size")
    }
    for name, runs in sorted(groups.items()):
        curves = []
        for cfg, ep, ev in runs:
            w = _window(len(ep["success"]))
            curves.append(np.interp(xs, ep["steps"], moving_average(ep["success"], w)))
            tail = ep["success"][int(0.8 * len(ep["success"])) :]
            last = {
                k: (f"{ev[k][-1]:.3f}" if ev else "-")
                for k in ("accuracy", "true_size", "predicted_size")
            }
            rows.append(
                f"| {name} | {cfg['seed']} | {int(ep['steps'][-1])} | {len(ep['success'])} | "
                f"{tail.mean():.3f} | {last['accuracy']} | {last['true_size']} | {last['predicted_size']} |"
            )
        m, h = _ci95(np.array(curves))
        ax = figs["success"][1]
        (line,) = ax.plot(xs, m, label=f"{name} (n={len(runs)})")
        ax.fill_between(xs, m - h, m + h, color=line.get_color(), alpha=0.2)
        evs = [ev for _, _, ev in runs if ev]
        if evs:
            k = min(len(ev["steps"]) for ev in evs)
            ex = np.mean([ev["steps"][:k] for ev in evs], axis=0)
            for key in ("accuracy", "true_size", "predicted_size"):
                m, h = _ci95(np.array([ev[key][:k] for ev in evs]))
                ax = figs[key][1]
                (line,) = ax.plot(ex, m, marker="o", label=f"{name} (n={len(evs)})")
                ax.fill_between(ex, m - h, m + h, color=line.get_color(), alpha=0.2)
    titles = {
        "success": "training success of the chosen starts (moving average)",
        "accuracy": "initiation accuracy over the 250 starts",
        "true_size": "true initiation-set size (fraction of S0)",
        "predicted_size": "predicted initiation-set size (fraction of S0)",
    }
    for key, (fig, ax) in figs.items():
        ax.set(title=f"{task}: {titles[key]}", xlabel="environment steps", ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"{task}_{key}.png", dpi=110)
        plt.close(fig)
    table = "\n".join(rows)
    (out / "summary.md").write_text(table + "\n")
    return table
