"""Optimism for initiation decisions (paper Sec. 3.3; bonus scales from appendix Table 2).

An optimistic learner adds a bonus to its initiation score so that rarely tried (or still
changing) state-option pairs are tried again:

- **count bonus** ``c / sqrt(N(s, o) + 1)``, where ``N(s, o)`` counts the rollouts of option o
  started from a state with key ``key(s)`` (a user-given key function; domains provide
  ``state_key()``);
- **competence progress** ``|V_online(s, g) - V_target(s, g)|``, the IVF's recent change of
  opinion, scaled by ``competence_scale``.

"Optimistic Binary", "Optimistic GVF" and "Optimistic Weighted" are one mechanism with
different scales: ``OPTIMISM_SCALES`` = Table 2 (0.1 binary, 0.5 GVF and weighted).

Classes:
    CountBonus: the visit counts and the count bonus.
    Optimism: count bonus plus (optionally) competence progress.

Functions:
    default_key: a hashable key for one observation (rounded vector, or image bytes).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sb3_initsets.learners.ivf import IVF

__all__ = ["CountBonus", "Optimism", "OPTIMISM_SCALES", "default_key"]

#: Table 2 of the appendix: bonus scale c per method.
OPTIMISM_SCALES: dict[str, float] = {"binary": 0.1, "gvf": 0.5, "weighted": 0.5}


def default_key(obs: Any) -> Hashable:
    """Key of one observation: floats rounded to 3 decimals, integer/uint8 arrays by bytes,
    dicts key by key. Prefer the domain's ``state_key()`` where you have it."""
    if isinstance(obs, dict):
        return tuple((k, default_key(v)) for k, v in sorted(obs.items()))
    a = np.asarray(obs)
    if a.dtype.kind in "fc":
        return tuple(np.round(a.astype(np.float64).ravel(), 3).tolist())
    return (a.shape, a.tobytes())


class CountBonus:
    """``c / sqrt(N(s, o) + 1)`` over hashable state keys.

    Examples:
        >>> cb = CountBonus(n_options=2, scale=0.5)
        >>> cb.count([(1, 2), (1, 2), (3, 4)], [0, 0, 1])
        >>> cb.bonus([(1, 2), (3, 4), (1, 2)], [0, 1, 1]).round(4).tolist()
        [0.2887, 0.3536, 0.5]
    """

    def __init__(self, n_options: int, scale: float) -> None:
        if (
            isinstance(n_options, bool)
            or not isinstance(n_options, (int, np.integer))
            or n_options < 1
        ):
            raise ValueError(f"n_options must be a positive int, got {n_options!r}")
        if scale < 0:
            raise ValueError(f"bonus scale must be >= 0, got {scale}")
        self.n_options, self.scale = int(n_options), float(scale)
        self.counts: dict[tuple[Hashable, int], int] = {}

    def _options(self, options: Iterable[int], n: int) -> np.ndarray:
        o = np.broadcast_to(np.asarray(options, dtype=np.int64), (n,))
        if n and (o.min() < 0 or o.max() >= self.n_options):
            bad = int(o[(o < 0) | (o >= self.n_options)][0])
            raise ValueError(f"option {bad} is out of range 0..{self.n_options - 1}")
        return o

    def add_option(self) -> int:
        """Add an option (no visits yet) at run time; returns its index."""
        self.n_options += 1
        return self.n_options - 1

    def count(self, keys: Sequence[Hashable], options: Iterable[int] | int) -> None:
        """N(key_i, option_i) += 1 for every i."""
        for k, o in zip(keys, self._options(options, len(keys)).tolist()):
            self.counts[(k, o)] = self.counts.get((k, o), 0) + 1

    def n(self, keys: Sequence[Hashable], options: Iterable[int] | int) -> np.ndarray:
        o = self._options(options, len(keys)).tolist()
        return np.array([self.counts.get((k, oi), 0) for k, oi in zip(keys, o)], dtype=np.int64)

    def bonus(self, keys: Sequence[Hashable], options: Iterable[int] | int) -> np.ndarray:
        """``scale / sqrt(N + 1)`` per (key, option), shape ``[N]``."""
        return self.scale / np.sqrt(self.n(keys, options) + 1.0)

    def state_dict(self) -> dict[str, Any]:
        return {"n_options": self.n_options, "scale": self.scale, "counts": dict(self.counts)}

    def load_state_dict(self, st: dict[str, Any]) -> None:
        self.n_options, self.scale, self.counts = (
            int(st["n_options"]),
            float(st["scale"]),
            dict(st["counts"]),
        )


class Optimism:
    """The optimism bonus: ``CountBonus`` plus ``competence_scale * |V - V_target|``.

    Args:
        n_options: number of options.
        scale: count-bonus scale c (``None``: Table 2's value for ``method``).
        method: ``"binary"``, ``"gvf"`` or ``"weighted"`` (only picks the default scale).
        competence_scale: weight of the competence-progress term (0 disables it; it needs an
            IVF at bonus time).
        key_fn: observation -> hashable key, used when ``bonus``/``count`` get no keys.
    """

    def __init__(
        self,
        n_options: int,
        *,
        scale: float | None = None,
        method: str = "gvf",
        competence_scale: float = 0.0,
        key_fn: Callable[[Any], Hashable] = default_key,
    ) -> None:
        if scale is None:
            if method not in OPTIMISM_SCALES:
                raise ValueError(f"method must be one of {list(OPTIMISM_SCALES)}, got {method!r}")
            scale = OPTIMISM_SCALES[method]
        if competence_scale < 0:
            raise ValueError(f"competence_scale must be >= 0, got {competence_scale}")
        self.counts = CountBonus(n_options, scale)
        self.competence_scale = float(competence_scale)
        self.key_fn = key_fn

    @property
    def scale(self) -> float:
        return self.counts.scale

    @property
    def n_options(self) -> int:
        return self.counts.n_options

    def add_option(self) -> int:
        """Add an option at run time (its counts start at 0); returns its index."""
        return self.counts.add_option()

    def keys_of(self, obs: Any, keys: Sequence[Hashable] | None) -> list[Hashable]:
        if keys is not None:
            return list(keys)
        if isinstance(obs, dict):
            n = len(next(iter(obs.values())))
            return [self.key_fn({k: v[i] for k, v in obs.items()}) for i in range(n)]
        return [self.key_fn(o) for o in obs]

    def count(self, keys: Sequence[Hashable], options: Iterable[int] | int) -> None:
        self.counts.count(keys, options)

    def bonus(
        self,
        keys: Sequence[Hashable],
        options: Iterable[int],
        *,
        obs: Any = None,
        goals: np.ndarray | None = None,
        ivf: IVF | None = None,
    ) -> np.ndarray:
        """The bonus per (state, option), shape ``[N]``."""
        b = self.counts.bonus(keys, options)
        if self.competence_scale > 0:
            if ivf is None or obs is None or goals is None:
                raise ValueError("competence progress needs obs=, goals= and ivf=")
            b = b + self.competence_scale * ivf.competence_progress(obs, goals)
        return b
