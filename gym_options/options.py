"""Options: a name, a termination predicate, a goal sampler, an initiation predicate and a horizon."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gym_options.domain import OptionsDomain

__all__ = ["Option", "GoalSampler", "Termination", "Initiation"]

#: g ~ beta_o: draws the goal handed to a goal-conditioned option policy.
GoalSampler = Callable[[np.random.Generator], np.ndarray]
#: beta_o(s): True when the option terminates successfully in the domain's current state.
Termination = Callable[["OptionsDomain", np.ndarray], bool]
#: Optional hand-written initiation predicate I_o(s) on the domain's current state.
Initiation = Callable[["OptionsDomain"], bool]


@dataclass
class Option:
    """An option o = (I_o, pi_o, beta_o) with a goal-conditioned policy left to the learner.

    Args:
        name: unique name within a domain.
        goal: the goal g given to the option policy; a fixed vector or a sampler ``rng -> goal``.
        horizon: H, the maximum number of primitive steps of one rollout.
        termination: ``(domain, goal) -> bool``; by default the domain's ``goal_reached`` on its
            achieved goal, so success and HER's ``compute_reward`` agree.
        initiation: an optional known initiation predicate ``domain -> bool`` (used by the
            options-MDP view when no learned initiation function is set).
        info: free-form metadata (e.g. the region a goal was drawn from).

    Examples:
        >>> import numpy as np
        >>> o = Option("reach_corner", goal=np.array([1.0, 1.0]), horizon=20)
        >>> o.sample_goal(np.random.default_rng(0))
        array([1., 1.], dtype=float32)
    """

    name: str
    goal: np.ndarray | GoalSampler
    horizon: int = 50
    termination: Termination | None = None
    initiation: Initiation | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"Option name must be a non-empty string, got {self.name!r}")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, (int, np.integer)):
            raise TypeError(f"Option {self.name!r}: horizon must be an int, got {self.horizon!r}")
        if self.horizon < 1:
            raise ValueError(f"Option {self.name!r}: horizon must be >= 1, got {self.horizon}")
        if not callable(self.goal):
            self.goal = np.asarray(self.goal, dtype=np.float32)
        for attr in ("termination", "initiation"):
            fn = getattr(self, attr)
            if fn is not None and not callable(fn):
                raise TypeError(f"Option {self.name!r}: {attr} must be callable, got {fn!r}")

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """Draw g ~ beta_o (a copy of the fixed goal, or the sampler's draw) as float32."""
        if callable(self.goal):
            return np.asarray(self.goal(rng), dtype=np.float32)
        return self.goal.copy()
