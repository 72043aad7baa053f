"""The pictures of ``initsets compare`` (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_all", "curve_filename"]

_FILES = {"overall_accuracy": "compare_accuracy.png", "overall_true_size": "compare_size.png"}


def curve_filename(key: str) -> str:
    return _FILES.get(key, f"compare_{key}.png")


def _band(ax, ivs, label: str, **kw) -> None:
    v = np.array([[i.value, i.lo, i.hi] for i in ivs])
    x = np.arange(len(v))
    (line,) = ax.plot(x, v[:, 0], label=label, **kw)
    ax.fill_between(x, v[:, 1], v[:, 2], alpha=0.2, color=line.get_color())


def plot_all(
    results: Mapping[str, Mapping[str, Any]], metrics: Mapping[str, str], taus, out: Path
) -> list[Path]:
    paths = []
    for key, ylabel in metrics.items():  # the curves: mean over runs and its 95% band, as before
        res = results[key]
        fig, ax = plt.subplots(figsize=(6.5, 4))
        for m, c in res["curves"].items():
            _band(ax, c["mean"], f"{m} (n={res['n'][m]})")
        label = "\n".join(textwrap.wrap(f"{ylabel} (mean, 95% CI)", 40))  # long ones: 2 lines
        ax.set(xlabel="episode", ylabel=label, ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(out / curve_filename(key))
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    keys = list(metrics)
    first = results[keys[0]]
    methods = list(first["agg"])
    fig, axes = plt.subplots(
        len(keys), 2, figsize=(8, 0.5 + 0.45 * len(methods) * len(keys) + 0.8), squeeze=False
    )
    for r, key in enumerate(keys):
        for c, stat in enumerate(("iqm", "mean")):
            ax = axes[r][c]
            for i, m in enumerate(methods):
                iv = results[key]["agg"][m][stat]
                ax.errorbar(
                    [iv.value],
                    [i],
                    xerr=[[iv.value - iv.lo], [iv.hi - iv.value]],
                    fmt="o",
                    capsize=4,
                    color=f"C{i}",
                )
            ax.set_yticks(range(len(methods)), methods if c == 0 else [""] * len(methods))
            ax.set_xlabel(f"{stat.upper() if stat == 'iqm' else 'mean'}: {metrics[key]}")
            ax.grid(alpha=0.3, axis="x")
    fig.suptitle("Last episode, 95% stratified-bootstrap CIs", fontsize=10)
    fig.tight_layout()
    paths.append(out / "compare_aggregates.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    poi = first["poi"]
    if poi:
        fig, ax = plt.subplots(figsize=(6, 0.6 + 0.45 * len(poi)))
        for i, iv in enumerate(poi.values()):
            ax.errorbar(
                [iv.value], [i], xerr=[[iv.value - iv.lo], [iv.hi - iv.value]], fmt="o", capsize=4
            )
        ax.axvline(0.5, color="gray", ls="--", lw=1)
        ax.set_yticks(range(len(poi)), [f"P({x} > {y})" for x, y in poi])
        ax.set(xlim=(-0.02, 1.02), xlabel=f"probability of improvement: {metrics[keys[0]]}")
        ax.grid(alpha=0.3, axis="x")
        fig.tight_layout()
        paths.append(out / "compare_poi.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    fig, axes = plt.subplots(1, len(keys), figsize=(4.5 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        for m, prof in results[key]["profiles"].items():
            v = np.array([[i.value, i.lo, i.hi] for i in prof])
            (line,) = ax.plot(taus, v[:, 0], label=m)
            ax.fill_between(taus, v[:, 1], v[:, 2], alpha=0.2, color=line.get_color())
        ax.set(
            xlabel=f"{metrics[key]} threshold tau",
            ylabel="fraction of runs with score > tau",
            ylim=(-0.02, 1.02),
        )
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Performance profiles, last episode (95% CI bands)", fontsize=10)
    fig.tight_layout()
    paths.append(out / "compare_profiles.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
