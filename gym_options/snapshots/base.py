"""The snapshot protocol: save and restore a simulator's exact state."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

__all__ = ["Snapshot", "SnapshotBackend"]


@dataclass(frozen=True, eq=False)
class Snapshot:
    """An exact simulator state that ``env.reset(options={"start_state": snapshot})`` restores.

    Args:
        domain: identifies the env (and layout) the state belongs to; restoring into another
            domain is refused.
        state: the backend-specific payload (treat as opaque).
        label: a human-readable description, e.g. ``"(3, 4) facing east"``.
    """

    domain: str
    state: Any
    label: str = field(default="")

    def __repr__(self) -> str:
        return f"Snapshot(domain={self.domain!r}, label={self.label!r})"


class SnapshotBackend(ABC):
    """Captures and restores the state of one family of simulators.

    Backends are stateless strategy objects: a domain owns one and calls it with its simulator.
    ``capture`` must return something that ``restore`` puts back exactly (including RNG state
    where the simulator is stochastic), and ``observe`` returns the observation of the state
    just restored, so a reset to a snapshot needs no extra step.
    """

    #: short family name, e.g. "minigrid", "ale", "mujoco", "robosuite".
    name: str = "base"

    @abstractmethod
    def capture(self, env: gym.Env) -> Any:
        """Return an opaque payload describing the exact current state of ``env``."""

    @abstractmethod
    def restore(self, env: gym.Env, state: Any) -> None:
        """Put ``env`` exactly into ``state`` (a payload returned by :meth:`capture`)."""

    @abstractmethod
    def observe(self, env: gym.Env) -> Any:
        """Return ``env``'s observation of its current state (after :meth:`restore`)."""
