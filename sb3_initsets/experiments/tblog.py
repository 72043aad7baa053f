"""TensorBoard scalars for experiments: one writer per run, one step per episode.

Every experiment takes ``tensorboard=DIR`` (``--tensorboard DIR`` on the CLI) and calls
:func:`open_tensorboard` once and ``log.scalars(episode, {...})`` after each episode. Experiments
that record initiation decisions X and outcomes Y per (start state, option) add
:func:`decision_scalars`. TensorBoard is the ``sweep`` extra; nothing imports it unless a
directory is given.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gym_options.errors import require

__all__ = ["ScalarLog", "open_tensorboard", "decision_scalars"]


class ScalarLog:
    """A TensorBoard event writer for per-episode scalars (``torch.utils.tensorboard``)."""

    def __init__(self, log_dir: str | os.PathLike) -> None:
        require("tensorboard", "sweep")
        from torch.utils.tensorboard import SummaryWriter

        self.log_dir = Path(log_dir)
        self._writer = SummaryWriter(log_dir=str(self.log_dir))

    def scalars(self, step: int, values: Mapping[str, float]) -> None:
        """Write each ``tag: value`` at ``step`` (NaN and None values are skipped)."""
        for tag, v in values.items():
            if v is not None and np.isfinite(v):
                self._writer.add_scalar(tag, float(v), global_step=int(step))
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()


def open_tensorboard(log_dir: str | os.PathLike | None) -> ScalarLog | None:
    """A :class:`ScalarLog` on ``log_dir``, or None when no directory is given."""
    return None if log_dir is None else ScalarLog(log_dir)


def decision_scalars(
    x: np.ndarray,
    y: np.ndarray,
    option_names: Sequence[str],
    stats: Mapping[str, Any],
    valid: np.ndarray | None = None,
) -> dict[str, float]:
    """One episode's scalars from decisions ``x`` and outcomes ``y`` (``[s0, option]`` bool),
    over the scored pairs ``valid`` (default: all).

    Tags: ``accuracy/<option>``, ``true_size/<option>``, ``predicted_size/<option>`` (and
    ``/all``); ``success/all`` (rollouts that reached the goal, over all pairs) and
    ``success/executed`` (over the pairs with X = 1, the ones that trained); every number in
    ``stats`` (policy loss, IVF loss/TD error/value/target, classifier fits) under ``train/``.
    """
    x, y = np.asarray(x, dtype=bool), np.asarray(y, dtype=bool)
    v = np.ones_like(x) if valid is None else np.asarray(valid, dtype=bool)  # scored pairs
    out: dict[str, float] = {}
    for o, name in enumerate([*option_names, "all"]):
        sl = slice(None) if name == "all" else o
        xs, ys = x[:, sl][v[:, sl]], y[:, sl][v[:, sl]]
        out[f"accuracy/{name}"] = float((xs == ys).mean())
        out[f"true_size/{name}"] = float(ys.mean())
        out[f"predicted_size/{name}"] = float(xs.mean())
    out["success/all"] = float(y[v].mean())
    out["success/executed"] = float(y[x & v].mean()) if (x & v).any() else float("nan")
    for k, v in stats.items():
        if isinstance(v, (int, float, np.number)):
            out[f"train/{k}"] = float(v)
    return out
