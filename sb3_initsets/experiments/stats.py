"""Aggregate scores over runs and tasks with rliable (Agarwal et al., 2021).

Scores are ``[runs, tasks]`` arrays (``[runs, tasks, episodes]`` for curves) per method. Every
interval is a 95% percentile interval of rliable's stratified bootstrap (runs resampled within
each task), drawn from a ``numpy.random.RandomState(seed)`` so a seed reproduces it exactly.
rliable is the ``sweep`` extra; it is imported on first use.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gym_options.errors import require

__all__ = [
    "Interval",
    "iqm",
    "aggregates",
    "probability_of_improvement",
    "performance_profiles",
    "curves",
]


@dataclass(frozen=True)
class Interval:
    """A point estimate and its 95% confidence interval."""

    value: float
    lo: float
    hi: float

    def __str__(self) -> str:
        return f"{self.value:.3f} [{self.lo:.3f}, {self.hi:.3f}]"


def _rly():
    require("rliable", "sweep")
    from rliable import library, metrics

    return library, metrics


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all scores (rliable: the mean of the middle 50%, 25% cut each end)."""
    return float(_rly()[1].aggregate_iqm(np.asarray(scores, dtype=np.float64)))


def _check(score_dict: Mapping[str, np.ndarray], ndim: int) -> dict[str, np.ndarray]:
    out = {}
    for k, v in score_dict.items():
        a = np.asarray(v, dtype=np.float64)
        if a.ndim != ndim or a.shape[0] < 1:
            want = "[runs, tasks]" if ndim == 2 else "[runs, tasks, episodes]"
            raise ValueError(f"scores of {k!r} have shape {a.shape}; expected {want}")
        out[k] = a
    return out


def _estimates(score_dict, func, reps: int, seed: int) -> dict[str, list[Interval]]:
    library, _ = _rly()
    # rliable 1.2's StratifiedBootstrap draws its indices from the global NumPy RNG whatever
    # random_state says: seed that too, and put the caller's global state back afterwards.
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():  # arch deprecates random_state; rliable still passes it
            warnings.simplefilter("ignore", FutureWarning)
            point, ci = library.get_interval_estimates(
                score_dict, func, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return {
        k: [
            Interval(float(p), float(lo), float(hi))
            for p, lo, hi in zip(np.ravel(point[k]), *np.reshape(ci[k], (2, -1)))
        ]
        for k in score_dict
    }


def aggregates(
    score_dict: Mapping[str, np.ndarray], *, reps: int = 2000, seed: int = 0
) -> dict[str, dict[str, Interval]]:
    """Per method ``{"iqm": Interval, "mean": Interval}`` of its ``[runs, tasks]`` scores."""
    _, metrics = _rly()
    scores = _check(score_dict, 2)

    def both(s: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(s), metrics.aggregate_mean(s)])

    est = _estimates(scores, both, reps, seed)
    return {k: {"iqm": v[0], "mean": v[1]} for k, v in est.items()}


def probability_of_improvement(
    score_dict: Mapping[str, np.ndarray],
    pairs: Sequence[tuple[str, str]] | None = None,
    *,
    reps: int = 2000,
    seed: int = 0,
) -> dict[tuple[str, str], Interval]:
    """P(X > Y) (Mann-Whitney, averaged over tasks) per pair, default every pair in order."""
    _, metrics = _rly()
    scores = _check(score_dict, 2)
    names = list(scores)
    pairs = pairs or [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    if not pairs:
        return {}
    paired = {f"{a}\0{b}": [scores[a], scores[b]] for a, b in pairs}
    est = _estimates(paired, metrics.probability_of_improvement, reps, seed)
    return {tuple(k.split("\0")): v[0] for k, v in est.items()}


def performance_profiles(
    score_dict: Mapping[str, np.ndarray],
    taus: np.ndarray,
    *,
    reps: int = 2000,
    seed: int = 0,
) -> dict[str, list[Interval]]:
    """Per method, the fraction of runs (averaged over tasks) scoring above each ``tau``."""
    scores = _check(score_dict, 2)
    taus = np.asarray(taus, dtype=np.float64)

    def profile(s: np.ndarray) -> np.ndarray:
        return (s[..., None] > taus).mean(axis=0).mean(axis=0)

    return _estimates(scores, profile, reps, seed)


def curves(
    score_dict: Mapping[str, np.ndarray], *, reps: int = 2000, seed: int = 0
) -> dict[str, dict[str, list[Interval]]]:
    """Per method and episode ``{"mean": [...], "iqm": [...]}`` of ``[runs, tasks, episodes]``."""
    from scipy.stats import trim_mean

    scores = _check(score_dict, 3)

    def per_episode(s: np.ndarray) -> np.ndarray:
        flat = s.reshape(-1, s.shape[-1])  # the same as rliable's IQM over runs x tasks
        return np.concatenate([trim_mean(flat, 0.25, axis=0), flat.mean(axis=0)])

    est = _estimates(scores, per_episode, reps, seed)
    out = {}
    for k, v in est.items():
        n = scores[k].shape[-1]
        out[k] = {"iqm": v[:n], "mean": v[n:]}
    return out
