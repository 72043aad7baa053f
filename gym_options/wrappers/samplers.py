"""Which (option, start state) pair the next option-execution episode uses."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from gym_options.errors import suggest

__all__ = ["TaskSampler", "RoundRobinSampler", "UniformSampler", "FixedSampler", "make_sampler"]


class TaskSampler(ABC):
    """Picks ``(option_index, start_state_index)`` for the next episode.

    ``start_state_index`` may be None for "let the domain reset as it likes" (used when the
    domain has no S0). Samplers are cheap, picklable objects; the experiment harness and the
    initiation learners substitute their own.
    """

    @abstractmethod
    def sample(
        self, rng: np.random.Generator, n_options: int, n_start_states: int
    ) -> tuple[int, int | None]:
        """Return the next pair."""

    def restart(self) -> None:
        """Forget any internal position (called on a seeded reset so seeding is reproducible)."""

    # Value semantics: gym.make(env.spec) rebuilds the view from a copy of the sampler and
    # checks that the rebuilt wrapper spec equals the recorded one.
    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and vars(self) == vars(other)

    def __hash__(self) -> int:
        return hash(type(self))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({args})"


class RoundRobinSampler(TaskSampler):
    """Cycle through every start state and, inside each, every option (Algorithm 1's order)."""

    def __init__(self) -> None:
        self._k = 0

    def restart(self) -> None:
        self._k = 0

    def sample(
        self, rng: np.random.Generator, n_options: int, n_start_states: int
    ) -> tuple[int, int | None]:
        k = self._k
        self._k += 1
        if n_start_states == 0:
            return k % n_options, None
        k %= n_options * n_start_states
        return k % n_options, k // n_options


class UniformSampler(TaskSampler):
    """Draw the option and the start state uniformly and independently."""

    def sample(
        self, rng: np.random.Generator, n_options: int, n_start_states: int
    ) -> tuple[int, int | None]:
        o = int(rng.integers(n_options))
        return o, (int(rng.integers(n_start_states)) if n_start_states else None)


class FixedSampler(TaskSampler):
    """Always the same pair; set ``option`` / ``start_state`` from outside between episodes."""

    def __init__(self, option: int = 0, start_state: int | None = None) -> None:
        self.option = option
        self.start_state = start_state

    def sample(
        self, rng: np.random.Generator, n_options: int, n_start_states: int
    ) -> tuple[int, int | None]:
        return self.option, self.start_state


_SAMPLERS = {"round_robin": RoundRobinSampler, "uniform": UniformSampler, "fixed": FixedSampler}


def make_sampler(sampler: str | TaskSampler) -> TaskSampler:
    """Build a sampler from its name (``round_robin``, ``uniform``, ``fixed``) or pass one through."""
    if isinstance(sampler, TaskSampler):
        return sampler
    if isinstance(sampler, str):
        if sampler not in _SAMPLERS:
            raise ValueError(
                f"Unknown sampler {sampler!r}; choose from {sorted(_SAMPLERS)}.{suggest(sampler, _SAMPLERS)}"
            )
        return _SAMPLERS[sampler]()
    raise TypeError(f"sampler must be a name or a TaskSampler, got {sampler!r}")
