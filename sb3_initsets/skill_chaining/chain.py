"""The skill chain: its options, their initiation classifiers, growth and selection rules.

- :class:`ChainOption`: one option of the chain, its classifier (binary or Equation-1
  weighted), its success count (gestation ends after ``gestation`` *successful* rollouts) and
  its goal hits (its epsilon-greedy exploration drops after ``epsilon_hits``).
- :func:`label_rollout`: the robust-DSC labelling: a success makes its start state and its
  last ``tail`` states positives, a failure makes its start state a negative.
- :func:`reachability_probabilities`: subgoal probabilities from IVF values (appendix B.3,
  "Picking a goal for option execution").
- :class:`SkillChain`: the growth rule (Algorithm 3 with the reference's conditions) and the
  policy over options.

Everything here is numpy / torch over batches of observations; the domain is not touched.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_initsets.learners.classifiers import InitiationClassifier

__all__ = [
    "ChainOption",
    "SkillChain",
    "label_rollout",
    "reachability_probabilities",
    "GLOBAL",
]

#: index used for the global option (initiation everywhere, not part of the chain).
GLOBAL = -1


def label_rollout(
    observations: np.ndarray, success: bool, *, tail: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """Examples of one option rollout ``s_0..s_T``: ``(states, labels)``.

    A success labels s_0 and the last ``tail`` states positive; a failure labels s_0 only,
    negative.

    Example:
        >>> s = np.arange(6, dtype=np.float32)[:, None]  # s_0..s_5
        >>> x, y = label_rollout(s, True, tail=2)
        >>> x.ravel().tolist(), y.tolist()
        ([0.0, 4.0, 5.0], [True, True, True])
        >>> x, y = label_rollout(s, False, tail=2)
        >>> x.ravel().tolist(), y.tolist()
        ([0.0], [False])
    """
    obs = np.asarray(observations)
    if len(obs) < 1:
        raise ValueError("a rollout needs at least its start state")
    if not success:
        return obs[:1], np.zeros(1, bool)
    last = obs[max(1, len(obs) - tail) :] if tail > 0 else obs[:0]
    x = np.concatenate([obs[:1], last])
    return x, np.ones(len(x), bool)


def reachability_probabilities(
    values: np.ndarray, how: str = "sum", *, temperature: float = 1.0
) -> np.ndarray:
    """P(candidate i) from its IVF value V(s, g_i): ``"sum"`` p ~ V + 1e-6 (the reference's
    default), ``"argmax"`` all mass on the first maximum (the appendix), ``"softmax"``.

    Example:
        >>> reachability_probabilities(np.array([0.1, 0.3, 0.0])).round(4).tolist()
        [0.25, 0.75, 0.0]
        >>> reachability_probabilities(np.array([0.1, 0.3, 0.3]), "argmax").tolist()
        [0.0, 1.0, 0.0]
    """
    v = np.asarray(values, np.float64)
    if v.ndim != 1 or len(v) == 0:
        raise ValueError(f"values must be a non-empty 1-D array, got shape {v.shape}")
    if how == "sum":
        p = v + 1e-6
    elif how == "argmax":
        p = np.zeros_like(v)
        p[int(np.argmax(v))] = 1.0
    elif how == "softmax":
        z = v / temperature
        p = np.exp(z - z.max())
    else:
        raise ValueError(f"Unknown sampling {how!r}; choose from ['sum', 'argmax', 'softmax']")
    return p / p.sum()


@dataclass
class ChainOption:
    """One option of the chain.

    ``parent`` is the index of the option whose initiation set this option targets (None for
    the goal option, whose termination is the task goal).
    """

    index: int
    name: str
    parent: int | None
    classifier: InitiationClassifier
    successes: int = 0
    rollouts: int = 0
    goal_hits: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    def in_gestation(self, gestation: int) -> bool:
        return self.successes < gestation

    def probability(self, obs: np.ndarray) -> np.ndarray:
        return self.classifier.predict_proba(obs)


class SkillChain:
    """The chain's options (goal option first), growth and the policy over options.

    Args:
        observation_space, goal_space: what the classifiers see and store.
        method: ``"binary"`` or ``"weighted"``.
        gestation, optimistic_threshold, pessimistic_threshold: initiation decisions.
        classifier_kwargs: :class:`InitiationClassifier` arguments.
        seed: base seed of the classifiers (option i gets ``seed + 1 + i``).
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        goal_space: spaces.Box,
        *,
        method: str,
        reweight: str = "negatives",
        gestation: int = 5,
        optimistic_threshold: float = 0.5,
        pessimistic_threshold: float = 0.75,
        classifier_kwargs: dict[str, Any] | None = None,
        seed: int | None = None,
    ) -> None:
        self.observation_space, self.goal_space = observation_space, goal_space
        self.method = method
        self.reweight = "none" if method == "binary" else reweight
        self.gestation = int(gestation)
        self.optimistic_threshold = float(optimistic_threshold)
        self.pessimistic_threshold = float(pessimistic_threshold)
        self.classifier_kwargs = dict(classifier_kwargs or {})
        self.seed = seed
        self.options: list[ChainOption] = []

    def __len__(self) -> int:
        return len(self.options)

    # -- growth --------------------------------------------------------------------------
    def add_option(self, name: str, parent: int | None) -> ChainOption:
        """Append an option (in gestation) targeting ``parent``'s initiation set."""
        i = len(self.options)
        if parent is not None and not 0 <= parent < i:
            raise ValueError(f"parent {parent} is not an option of the chain (0..{i - 1})")
        clf = InitiationClassifier(
            self.observation_space,
            self.goal_space,
            reweight=self.reweight,
            seed=None if self.seed is None else self.seed + 1 + i,
            **self.classifier_kwargs,
        )
        opt = ChainOption(i, name, parent, clf)
        self.options.append(opt)
        return opt

    def mature(self) -> list[ChainOption]:
        return [o for o in self.options if not o.in_gestation(self.gestation)]

    def should_grow(self, start_obs: np.ndarray) -> bool:
        """Create a new option? Only when none is pending (every option out of gestation)
        and the start state is in no mature option's optimistic initiation set."""
        if not self.options or any(o.in_gestation(self.gestation) for o in self.options):
            return False
        s0 = np.asarray(start_obs, np.float32)[None]
        return not any(self.initiates(o.index, s0)[0] for o in self.options)

    def newest_mature(self) -> ChainOption | None:
        m = self.mature()
        return m[-1] if m else None

    # -- initiation ----------------------------------------------------------------------
    def initiates(self, option: int, obs: np.ndarray, *, pessimistic: bool = False) -> np.ndarray:
        """I_o(s) for a batch: gestation, or P(s in I_o) above the (pessimistic) threshold."""
        o = self.options[option]
        n = len(obs)
        if o.in_gestation(self.gestation):
            return np.ones(n, bool)
        t = self.pessimistic_threshold if pessimistic else self.optimistic_threshold
        return o.probability(obs) > t

    def select(self, obs: np.ndarray, goal_already_reached: Callable[[int], bool]) -> int:
        """The policy over options: the first option in chain order whose optimistic (or
        pessimistic) initiation holds at ``obs`` and whose subgoal is not already reached;
        :data:`GLOBAL` when none qualifies."""
        s = np.asarray(obs, np.float32)[None]
        for o in self.options:
            if self.initiates(o.index, s)[0] or self.initiates(o.index, s, pessimistic=True)[0]:
                if not goal_already_reached(o.index):
                    return o.index
        return GLOBAL

    # -- learning ------------------------------------------------------------------------
    def record(
        self,
        option: int,
        observations: np.ndarray,
        goal: np.ndarray,
        success: bool,
        *,
        tail: int,
    ) -> None:
        """Label one rollout of a chain option (see :func:`label_rollout`) and count it."""
        o = self.options[option]
        x, y = label_rollout(observations, success, tail=tail)
        o.classifier.add(x, np.asarray(goal, np.float32), y)
        o.rollouts += 1
        if success:
            o.successes += 1
            o.goal_hits += 1

    def refit(
        self, value_fn: Callable[[np.ndarray, np.ndarray], np.ndarray] | None, *, min_examples: int
    ) -> int:
        """Refit every option's classifier from scratch (Eq. 1 weights when weighted);
        returns how many were fit (those with both classes and > ``min_examples``)."""
        n = 0
        for o in self.options:
            c = o.classifier
            if c.can_fit() and c.n_positive + c.n_negative > min_examples:
                c.fit(value_fn if self.reweight != "none" else None, from_scratch=True)
                n += 1
        return n
