"""OptionsMDP: the semi-MDP whose actions are options, with an initiation mask."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, Protocol, SupportsFloat, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain, find_domain

__all__ = ["OptionsMDP", "OptionPolicy", "InitiationWarning"]


class InitiationWarning(UserWarning):
    """No option may start in the current state of an :class:`OptionsMDP`."""


def _refuse_option_execution(env: gym.Env) -> None:
    from gym_options.wrappers.option_execution import OptionExecution

    e: Any = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, OptionExecution):
            raise TypeError(
                f"OptionsMDP needs the options domain, not an option-execution view: got {env}. "
                "Pass the domain (e.g. gym.make('InitSet-...').unwrapped) and the option policy "
                "trained on the view."
            )
        e = e.env


@runtime_checkable
class _Predictor(Protocol):
    def predict(self, observation: Any, deterministic: bool = ...) -> tuple[Any, Any]: ...


#: A low-level goal-conditioned policy: HER-style observation dict -> primitive action.
OptionPolicy = Callable[[dict[str, Any]], Any]

#: A learned initiation function: ``(domain, observation) -> bool array over options``.
InitiationFn = Callable[[OptionsDomain, Any], np.ndarray]


class OptionsMDP(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Options-MDP view: action = option index; one step runs that option to completion.

    A step samples g ~ beta_o, runs the low-level ``option_policy`` on HER-style observations
    until beta_o holds, the domain fails or ends, or H primitive steps pass, and returns the
    discounted sum of the domain's (task) rewards. ``info`` has ``option``, ``duration`` (primitive
    steps), ``option_success`` and ``option_goal``.

    ``initiation_mask()`` (alias ``action_masks()``, so sb3-contrib's MaskablePPO can use it)
    returns which options may start here: a learned ``initiation_fn`` if set, otherwise each
    option's own ``initiation`` predicate, otherwise everywhere.

    Args:
        env: an options domain (or a stack containing one). Not the option-execution view.
        option_policy: a callable on HER-style dicts, or any object with SB3's ``predict``.
        gamma: discount of the option's cumulative reward.
        max_decisions: truncate an episode after this many option executions (None: never).
        initiation_fn: optional learned initiation function ``(domain, obs) -> bool[n_options]``.

    The action space is fixed at construction; options added to the domain later are not
    selectable from this view (build a new one).
    """

    def __init__(
        self,
        env: gym.Env,
        option_policy: OptionPolicy | _Predictor,
        *,
        gamma: float = 0.99,
        max_decisions: int | None = 100,
        initiation_fn: InitiationFn | None = None,
    ) -> None:
        _refuse_option_execution(env)
        domain = find_domain(env)
        if not domain.options:
            raise ValueError(f"{type(domain).__name__} has no options; add one with add_option()")
        if not (callable(option_policy) or isinstance(option_policy, _Predictor)):
            raise TypeError(
                f"option_policy must be callable or have .predict(), got {option_policy!r}"
            )
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if max_decisions is not None and max_decisions < 1:
            raise ValueError(f"max_decisions must be >= 1 or None, got {max_decisions}")
        gym.utils.RecordConstructorArgs.__init__(
            self,
            option_policy=option_policy,
            gamma=gamma,
            max_decisions=max_decisions,
            initiation_fn=initiation_fn,
        )
        super().__init__(env)
        self.domain = domain
        self.gamma = float(gamma)
        self.max_decisions = max_decisions
        self.initiation_fn = initiation_fn
        if isinstance(option_policy, _Predictor) and not callable(option_policy):
            self._act = lambda o: option_policy.predict(o, deterministic=True)[0]
        else:
            self._act = option_policy
        self.action_space = spaces.Discrete(len(domain.options))
        self._obs: Any = None
        self._decisions = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        self._decisions = 0
        return obs, info

    def initiation_mask(self) -> np.ndarray:
        """Bool array over options: may each option start in the current state?"""
        d = self.domain
        n = self.action_space.n
        if self.initiation_fn is not None:
            mask = np.asarray(self.initiation_fn(d, self._obs), dtype=bool).reshape(-1)[:n]
            if mask.shape != (n,):
                raise ValueError(f"initiation_fn returned {mask.shape[0]} values for {n} options")
        else:
            mask = np.array([o.initiation is None or bool(o.initiation(d)) for o in d.options[:n]])
        if not mask.any():
            # MaskablePPO cannot sample from an all-False mask (its distribution becomes NaN)
            warnings.warn(
                f"OptionsMDP: no option can start in the current state {d.state_key()!r} "
                f"(initiation mask {mask.tolist()} over {d.option_names[:n]}); a masked policy "
                "has nothing to choose. Check the initiation_fn / Option.initiation predicates.",
                InitiationWarning,
                stacklevel=2,
            )
        return mask

    action_masks = initiation_mask

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not an option index in {self.action_space}")
        d = self.domain
        o = int(action)
        option = d.options[o]
        goal = option.sample_goal(d.np_random, d)
        obs = self._obs
        ret, discount, k = 0.0, 1.0, 0
        terminated = truncated = success = False
        info: dict[str, Any] = {}
        while k < option.horizon:
            a = self._act(
                {"observation": obs, "achieved_goal": d.achieved_goal(), "desired_goal": goal}
            )
            obs, r, terminated, truncated, info = self.env.step(a)
            ret += discount * float(r)
            discount *= self.gamma
            k += 1
            success = d.termination(o, goal)
            if success or terminated or truncated or d.failed():
                break
        self._obs = obs
        self._decisions += 1
        if self.max_decisions is not None and self._decisions >= self.max_decisions:
            truncated = True
        info.update(option=o, duration=k, option_success=success, option_goal=goal)
        return obs, ret, terminated, truncated, info
