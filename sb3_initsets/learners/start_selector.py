"""Choosing each episode's start state by a learned initiation score plus a count bonus.

The paper's robot experiment (Appendix B.2; the authors' ``robot_td3.py``) picks, before every
episode, one of the start states S0 of an options domain:

    priority_i = score_i + c / sqrt(N_i + 1)

where ``score_i`` is the initiation learner's score of start state i (classifier probability,
IVF value, or 1 for the uniform baseline) and ``N_i`` counts how often start i was chosen.
The start is then drawn with probability proportional to the priority (the reference's
default), or taken as the argmax, or drawn uniformly. A start state is *predicted* to be in
the initiation set when its priority exceeds ``threshold`` (0.5), as Fig. 8 reports.

Counts are kept per start *index*, not per :meth:`~gym_options.domain.OptionsDomain.state_key`.

Classes:
    StartScorer: the protocol of a scorer (``scores(obs) -> [N]``; optional ``update(episode)``).
    StartStateSelector: the scores, the counts and the choice.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from gym_options.errors import suggest

__all__ = ["StartScorer", "StartStateSelector", "CHOICES", "UniformScorer"]

#: how a start is chosen from the priorities.
CHOICES = ("proportional", "argmax", "uniform")


@runtime_checkable
class StartScorer(Protocol):
    """Anything that scores a batch of start observations, e.g. ``StartInitiationLearner``."""

    def scores(self, obs: np.ndarray) -> np.ndarray: ...


class UniformScorer:
    """Score 1 for every start state (the random baseline's score)."""

    def scores(self, obs: np.ndarray) -> np.ndarray:
        return np.ones(len(obs))


class StartStateSelector:
    """Scores every start state, adds ``c / sqrt(N_i + 1)`` and chooses one.

    Args:
        start_observations: the observation of each start state, ``[n_starts, ...]``
            (:meth:`from_domain` collects them by resetting a domain to each start).
        scorer: a :class:`StartScorer`; ``update(episode)`` is forwarded to it when it has one.
        bonus: the count-bonus scale c >= 0.
        choice: ``"proportional"`` (sample i with probability priority_i / sum), ``"argmax"``
            (ties broken at random) or ``"uniform"``.
        threshold: the predicted initiation set is ``priority > threshold``.
        seed: seeds the choice.

    Example:
        >>> sel = StartStateSelector(np.zeros((3, 1)), UniformScorer(), bonus=1.0, seed=0)
        >>> sel.priorities().tolist()
        [2.0, 2.0, 2.0]
        >>> i = sel.select(); sel.counts.tolist()[i], int(sel.counts.sum())
        (1, 1)
        >>> round(float(sel.bonus()[i]), 4)
        0.7071
    """

    def __init__(
        self,
        start_observations: np.ndarray,
        scorer: StartScorer,
        *,
        bonus: float = 0.0,
        choice: str = "proportional",
        threshold: float = 0.5,
        seed: int | None = None,
    ) -> None:
        obs = np.asarray(start_observations)
        if obs.ndim < 1 or len(obs) == 0:
            raise ValueError(
                f"start_observations must hold at least one start state, got shape {obs.shape}"
            )
        if not isinstance(scorer, StartScorer):
            raise TypeError(f"scorer needs a scores(obs) method, got {type(scorer).__name__}")
        if isinstance(bonus, bool) or not np.isfinite(bonus) or bonus < 0:
            raise ValueError(f"bonus must be a finite number >= 0, got {bonus!r}")
        if choice not in CHOICES:
            raise ValueError(
                f"Unknown choice {choice!r}; choices are {list(CHOICES)}.{suggest(choice, CHOICES)}"
            )
        self.start_observations = obs
        self.scorer = scorer
        self.bonus_scale = float(bonus)
        self.choice = choice
        self.threshold = float(threshold)
        self.rng = np.random.default_rng(seed)
        self.counts = np.zeros(len(obs), np.int64)

    @classmethod
    def from_domain(cls, env: Any, scorer: StartScorer, **kwargs: Any) -> StartStateSelector:
        """Collect the observation of each start state of an options domain (by resetting to
        it) and build the selector. The env is left in the state of the last start."""
        from gym_options.domain import find_domain

        n = len(find_domain(env).start_states)
        if n == 0:
            raise ValueError(f"{env} has no start states S0 to choose from")
        obs = np.stack([env.reset(options={"start_state": i})[0] for i in range(n)])
        return cls(obs, scorer, **kwargs)

    @property
    def n_starts(self) -> int:
        return len(self.counts)

    def check_index(self, index: Any) -> int:
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"start index must be an int, got {index!r}")
        if not 0 <= int(index) < self.n_starts:
            raise ValueError(
                f"start index {int(index)} is outside S0 (0..{self.n_starts - 1}); the selector "
                f"has {self.n_starts} start states"
            )
        return int(index)

    # -- scores -----------------------------------------------------------------------------
    def scores(self) -> np.ndarray:
        """The scorer's score of every start state, ``[n_starts]`` float64."""
        s = np.asarray(self.scorer.scores(self.start_observations), dtype=np.float64)
        if s.shape != (self.n_starts,) or not np.all(np.isfinite(s)) or np.any(s < 0):
            raise ValueError(
                f"scorer must return {self.n_starts} finite scores >= 0, got shape {s.shape} "
                f"(min {np.min(s) if s.size else None})"
            )
        return s

    def bonus(self) -> np.ndarray:
        """``c / sqrt(N_i + 1)`` per start state."""
        return self.bonus_scale / np.sqrt(self.counts + 1.0)

    def priorities(self, scores: np.ndarray | None = None) -> np.ndarray:
        """score + bonus per start state."""
        return (self.scores() if scores is None else scores) + self.bonus()

    def predicted(self, scores: np.ndarray | None = None) -> np.ndarray:
        """Bool ``[n_starts]``: priority > threshold (the predicted initiation set)."""
        return self.priorities(scores) > self.threshold

    # -- choice -----------------------------------------------------------------------------
    def probabilities(self, priorities: np.ndarray | None = None) -> np.ndarray:
        """The distribution the next choice is drawn from (one-hot-ish for argmax)."""
        p = self.priorities() if priorities is None else np.asarray(priorities, np.float64)
        n = self.n_starts
        if self.choice == "uniform":
            return np.full(n, 1.0 / n)
        if self.choice == "argmax":
            top = p == p.max()
            return top / top.sum()
        total = p.sum()
        if total <= 0:  # nothing scores above zero and no bonus: fall back to uniform
            return np.full(n, 1.0 / n)
        return p / total

    def choose(self) -> int:
        """Draw the next start index (the counts do not change)."""
        return int(self.rng.choice(self.n_starts, p=self.probabilities()))

    def record(self, index: int) -> None:
        """N_index += 1."""
        self.counts[self.check_index(index)] += 1

    def select(self) -> int:
        """Score, choose and count: the start of the next episode."""
        i = self.choose()
        self.record(i)
        return i

    def update(self, episode: Any) -> dict[str, float]:
        """Forward a finished episode to the scorer (if it learns)."""
        upd = getattr(self.scorer, "update", None)
        return upd(episode) if callable(upd) else {}

    # -- persistence ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"counts": self.counts.copy(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, st: dict[str, Any]) -> None:
        counts = np.asarray(st["counts"], np.int64)
        if counts.shape != self.counts.shape:
            raise ValueError(
                f"counts for {counts.shape} start states, this selector has {self.n_starts}"
            )
        self.counts = counts.copy()
        self.rng.bit_generator.state = st["rng"]
