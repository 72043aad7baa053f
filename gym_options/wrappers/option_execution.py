"""OptionExecution: one episode is one rollout of one option from one start state."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import find_domain
from gym_options.errors import reject_unknown, suggest
from gym_options.wrappers.samplers import TaskSampler, make_sampler

__all__ = ["OptionExecution"]

_RESET_KEYS = ("option", "start_state", "goal")
#: reward conventions: "sparse" 1 on success / 0 otherwise; "negative" 0 on success / -1 otherwise.
REWARD_TYPES = ("sparse", "negative")


class OptionExecution(gym.Wrapper[dict[str, Any], Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Option-execution view of an options domain, for training goal-conditioned option policies.

    Each ``reset`` picks an option o and a start state s0 (from the sampler, or from
    ``reset(options={"option": o, "start_state": i, "goal": g})``), restores s0 and draws
    g ~ beta_o. Observations are HER-style dicts: ``observation`` (the domain's observation),
    ``achieved_goal`` and ``desired_goal``.

    - ``terminated`` when beta_o holds (success, reward 1.0) or the domain reports a failure
      (e.g. a lost life, reward 0.0); with ``reward_type="negative"`` the rewards are 0.0 on
      success and -1.0 on every other step (the -1/0 task reward of the paper's Ant Maze);
    - ``truncated`` after the option's horizon H (failure);
    - ``info`` carries ``option``, ``start_state``, ``is_success``, the domain's
      ``task_reward``, the rollout's ``horizon`` H and ``steps_left`` (H minus the steps taken:
      a time-aware IVF reads the fraction of the horizon left from these two).

    ``compute_reward(achieved_goal, desired_goal, info)`` is vectorised, so SB3's
    HerReplayBuffer relabels with it.

    Args:
        env: an options domain (or a wrapper stack containing one).
        sampler: ``"round_robin"`` (default), ``"uniform"``, ``"fixed"`` or a TaskSampler.
        horizon: overrides every option's horizon H when given.
        reward_type: ``"sparse"`` (default; 1/0) or ``"negative"`` (0 on success, else -1);
            ``compute_reward`` follows the same convention.

    Examples:
        >>> import gymnasium as gym, gym_options
        >>> env = gym.make("InitSet-FourRooms-Symbolic-v0")
        >>> obs, info = env.reset(seed=0, options={"option": "top_left", "start_state": 0})
        >>> sorted(obs), info["option"], info["start_state"]
        (['achieved_goal', 'desired_goal', 'observation'], 0, 0)
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        sampler: str | TaskSampler = "round_robin",
        horizon: int | None = None,
        reward_type: str = "sparse",
    ) -> None:
        domain = find_domain(env)
        if not domain.options:
            raise ValueError(f"{type(domain).__name__} has no options; add one with add_option()")
        if horizon is not None and (not isinstance(horizon, (int, np.integer)) or horizon < 1):
            raise ValueError(f"horizon must be a positive int or None, got {horizon!r}")
        if reward_type not in REWARD_TYPES:
            raise ValueError(
                f"Unknown reward_type {reward_type!r}; choose from {list(REWARD_TYPES)}."
                f"{suggest(str(reward_type), REWARD_TYPES)}"
            )
        gym.utils.RecordConstructorArgs.__init__(
            self, sampler=sampler, horizon=horizon, reward_type=reward_type
        )
        super().__init__(env)
        self.domain = domain
        self.sampler = make_sampler(sampler)
        self.horizon_override = horizon
        self.reward_type = reward_type
        self.observation_space = spaces.Dict(
            {
                "observation": env.observation_space,
                "achieved_goal": domain.goal_space,
                "desired_goal": domain.goal_space,
            }
        )
        self.option = 0
        self.start_state: int = -1
        self.goal = np.zeros(domain.goal_space.shape, np.float32)  # set by every reset
        self._horizon = 1
        self._t = 0

    @property
    def n_options(self) -> int:
        return len(self.domain.options)

    @property
    def option_names(self) -> list[str]:
        """Names of the domain's options, in index order (what ``reset`` accepts as ``option``)."""
        return self.domain.option_names

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            super().reset(seed=seed)  # seeds the domain's np_random; real reset follows
            self.sampler.restart()
        options = options or {}
        reject_unknown(options, _RESET_KEYS, "reset option", accepts="OptionExecution accepts")
        d = self.domain
        rng = d.np_random
        o, s = None, None
        if "option" not in options or "start_state" not in options:
            o, s = self.sampler.sample(rng, len(d.options), len(d.start_states))
        o = d.option_index(options.get("option", o))
        s = options.get("start_state", s)
        obs, info = self.env.reset(options={"start_state": s} if s is not None else None)
        option = d.options[o]
        goal = options.get("goal")
        goal = option.sample_goal(rng, d) if goal is None else self._check_goal(goal)
        self.option, self.goal = o, goal
        self.start_state = int(info.get("start_state", -1))
        self._horizon = self.horizon_override or option.horizon
        self._t = 0
        info["option"] = o
        info["is_success"] = False
        info["horizon"], info["steps_left"] = self._horizon, self._horizon
        obs_dict = {
            "observation": obs,
            "achieved_goal": d.achieved_goal(),
            "desired_goal": goal.copy(),
        }
        return obs_dict, info

    def _check_goal(self, goal: Any) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float32)
        space = self.domain.goal_space
        if g.shape != space.shape:
            raise ValueError(
                f"goal has shape {g.shape}, expected {space.shape} (the goal space {space})"
            )
        if not space.contains(g):
            raise ValueError(
                f"goal {g.tolist()} is outside the goal space {space} "
                f"(low {space.low.tolist()}, high {space.high.tolist()})"
            )
        return g.copy()

    def _check_action(self, action: Any) -> None:
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            if not space.contains(action):
                hi = space.start + space.n - 1
                raise ValueError(
                    f"action {action!r} is not in the action space {space}: expected an int in "
                    f"{space.start}..{hi}"
                )
        elif isinstance(space, spaces.Box) and np.shape(action) != space.shape:
            # Box bounds are left to the domain (SB3 clips; envs clip), the shape is not
            raise ValueError(
                f"action has shape {np.shape(action)}, expected {space.shape} (the action space {space})"
            )

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        self._check_action(action)
        obs, task_reward, term, trunc, info = self.env.step(action)
        self._t += 1
        d = self.domain
        success = d.termination(self.option, self.goal)
        terminated = success or term or d.failed()
        truncated = not terminated and (trunc or self._t >= self._horizon)
        info["task_reward"] = task_reward
        info["option"] = self.option
        info["start_state"] = self.start_state
        info["is_success"] = success
        info["horizon"], info["steps_left"] = self._horizon, self._horizon - self._t
        obs_dict = {
            "observation": obs,
            "achieved_goal": d.achieved_goal(),
            "desired_goal": self.goal.copy(),
        }
        reward = float(success) - (1.0 if self.reward_type == "negative" else 0.0)
        return obs_dict, reward, terminated, truncated, info

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """Vectorised reward (HER-compatible): 1/0 where the goal is reached/not (``"sparse"``),
        0/-1 with ``reward_type="negative"``.

        Raises:
            ValueError: when the two goal arrays differ in shape or their last axis is not the
                goal dimension.
        """
        a, d = np.asarray(achieved_goal), np.asarray(desired_goal)
        dim = self.domain.goal_space.shape[-1]
        if a.shape != d.shape or a.shape[-1:] != (dim,):
            raise ValueError(
                f"compute_reward: achieved_goal has shape {a.shape} and desired_goal {d.shape}; "
                f"they must have the same shape, ending in the goal dimension {dim} "
                f"(e.g. ({dim},) or (batch, {dim}))"
            )
        r = np.asarray(self.domain.goal_reached(a, d), dtype=np.float32)
        return r - 1.0 if self.reward_type == "negative" else r
