"""The initiation decision I_o(s): a score, an optional bonus, a threshold and a gestation period.

``I_o(s) = True`` while option o is in its gestation period (until it has ``gestation``
successful rollouts, default 5, as in the authors' code: the option may start anywhere until
its learner has seen it succeed; ``gestation_by="rollouts"`` counts every rollout instead), else
``score(s) + bonus(s) > threshold``. The score is the IVF value V(s, g) (the GVF method) or a
classifier's probability. The optimistic threshold is 0.5 (Table 4), the pessimistic one 0.75;
pessimistic decisions never add the bonus.

Classes:
    InitiationDecision: per-option rollout counts and the thresholding rule.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["InitiationDecision", "GESTATION_BY"]

#: what ends an option's gestation: its successful rollouts, or all its rollouts
GESTATION_BY = ("successes", "rollouts")


class InitiationDecision:
    """Thresholding with a gestation period.

    Examples:
        >>> d = InitiationDecision(n_options=2, gestation=1)
        >>> d.decide(np.array([0.1, 0.1]), np.array([0, 1])).tolist()   # both in gestation
        [True, True]
        >>> d.record(0, success=False)   # a failure does not end gestation
        >>> d.decide(np.array([0.1]), np.array([0])).tolist()
        [True]
        >>> d.record(0, success=True)
        >>> d.decide(np.array([0.1, 0.6, 0.6]), np.array([0, 0, 0])).tolist()
        [False, True, True]
        >>> d.decide(np.array([0.6, 0.8]), np.array([0, 0]), pessimistic=True).tolist()
        [False, True]
    """

    def __init__(
        self,
        n_options: int,
        *,
        threshold: float = 0.5,
        pessimistic_threshold: float = 0.75,
        gestation: int = 5,
        gestation_by: str = "successes",
    ) -> None:
        if (
            isinstance(n_options, bool)
            or not isinstance(n_options, (int, np.integer))
            or n_options < 1
        ):
            raise ValueError(f"n_options must be a positive int, got {n_options!r}")
        if (
            isinstance(gestation, bool)
            or not isinstance(gestation, (int, np.integer))
            or gestation < 0
        ):
            raise ValueError(f"gestation must be an int >= 0, got {gestation!r}")
        if gestation_by not in GESTATION_BY:
            raise ValueError(
                f"gestation_by must be one of {list(GESTATION_BY)}, got {gestation_by!r}"
            )
        for name, t in (("threshold", threshold), ("pessimistic_threshold", pessimistic_threshold)):
            if not 0.0 <= t <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {t}")
        self.n_options = int(n_options)
        self.threshold, self.pessimistic_threshold = float(threshold), float(pessimistic_threshold)
        self.gestation = int(gestation)
        self.gestation_by = gestation_by
        self.rollouts = np.zeros(self.n_options, dtype=np.int64)
        self.successes = np.zeros(self.n_options, dtype=np.int64)

    def _options(self, options: Any, n: int) -> np.ndarray:
        o = np.asarray(options)
        if o.dtype.kind not in "iu" or o.shape != (n,):
            raise ValueError(
                f"options must be an int array of shape ({n},), got {o.dtype} {o.shape}"
            )
        if n and (o.min() < 0 or o.max() >= self.n_options):
            bad = int(o[(o < 0) | (o >= self.n_options)][0])
            raise ValueError(f"option {bad} is out of range 0..{self.n_options - 1}")
        return o

    def add_option(self) -> int:
        """Add an option (in its gestation period) at run time; returns its index."""
        self.rollouts = np.append(self.rollouts, np.int64(0))
        self.successes = np.append(self.successes, np.int64(0))
        self.n_options += 1
        return self.n_options - 1

    def record(self, option: int, n: int = 1, *, success: bool = True) -> None:
        """Count ``n`` finished rollouts of ``option``, successful or not."""
        if not 0 <= int(option) < self.n_options:
            raise ValueError(f"option {int(option)} is out of range 0..{self.n_options - 1}")
        self.rollouts[int(option)] += n
        if success:
            self.successes[int(option)] += n

    def _gestating(self, o: np.ndarray) -> np.ndarray:
        counts = self.successes if self.gestation_by == "successes" else self.rollouts
        return counts[o] < self.gestation

    def in_gestation(self, options: np.ndarray) -> np.ndarray:
        o = self._options(options, len(options))
        return self._gestating(o)

    def decide(
        self,
        scores: np.ndarray,
        options: np.ndarray,
        bonus: np.ndarray | None = None,
        *,
        pessimistic: bool = False,
    ) -> np.ndarray:
        """Bool ``[N]``: gestation, or ``score (+ bonus unless pessimistic) > threshold``."""
        s = np.asarray(scores, dtype=np.float64)
        o = self._options(options, s.shape[0])
        if pessimistic:
            passed = s > self.pessimistic_threshold
        else:
            if bonus is not None:
                s = s + np.asarray(bonus, dtype=np.float64)
            passed = s > self.threshold
        return passed | self._gestating(o)

    def state_dict(self) -> dict[str, Any]:
        return {"rollouts": self.rollouts.copy(), "successes": self.successes.copy()}

    def load_state_dict(self, st: dict[str, Any]) -> None:
        self.rollouts = np.asarray(st["rollouts"], dtype=np.int64).copy()
        self.successes = np.asarray(st.get("successes", st["rollouts"]), dtype=np.int64).copy()
