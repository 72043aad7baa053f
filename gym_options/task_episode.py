"""Several options executed inside one task episode: one reset, one step budget, one task goal.

The option-execution view (:class:`~gym_options.wrappers.OptionExecution`) resets the domain
for every option rollout. Skill chaining (and any policy over options that is not an SB3
model) instead runs option after option from wherever the last one stopped, until the task
goal is reached or the task's step budget is spent. :class:`TaskEpisode` does that on any
options domain:

- ``reset()`` resets the domain once and draws the task goal from the task option;
- ``run_option(option, act)`` executes one option from the current state (no reset) until
  its termination holds, the domain reports a failure, the task goal is reached, its horizon
  passes or the episode's budget is spent, and returns the :class:`OptionRollout`.

Classes:
    OptionRollout: one executed option: states, actions, goals and how it ended.
    TaskEpisode: the driver.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from gym_options.domain import OptionsDomain, find_domain
from gym_options.options import Option

__all__ = ["OptionRollout", "TaskEpisode", "ActFn"]

#: ``(observation, goal) -> action``: the option policy, one state at a time.
ActFn = Callable[[Any, np.ndarray], Any]
#: ``(obs, action, next_obs, achieved_goal) -> None``: called after every primitive step.
StepFn = Callable[[Any, Any, Any, np.ndarray], None]


@dataclass
class OptionRollout:
    """One executed option ``s_0 .. s_T`` (``T = len(actions)``).

    ``success``: the option's termination held at s_T. ``task_success``: the task goal was
    reached at s_T (the episode is over). ``failed``: the domain reported a failure.
    """

    option: int
    goal: np.ndarray
    observations: np.ndarray
    achieved_goals: np.ndarray
    actions: np.ndarray
    success: bool
    task_success: bool
    failed: bool

    @property
    def steps(self) -> int:
        return len(self.actions)


class TaskEpisode:
    """Run options one after another in a single task episode of an options domain.

    Args:
        env: an options domain (or a wrapper stack containing one; the domain is stepped
            directly).
        max_steps: the task episode's step budget shared by all its options.
        task_option: the option (index, name or object) whose goal is the task goal; its
            termination is the task's success test.

    Example:
        >>> import numpy as np
        >>> from gym_options import Option
        >>> from gym_options.domains.point_maze import PointMediumMazeEnv
        >>> dom = PointMediumMazeEnv(eval_mode=True)  # starts around (0, 0)
        >>> _ = dom.add_option(Option("east", goal=np.array([2.0, 0.0]), horizon=200))
        >>> ep = TaskEpisode(dom, max_steps=300)  # the task option: reach_goal
        >>> _ = ep.reset(seed=0)
        >>> toward = lambda obs, g: np.clip((g - obs[:2]) - 0.3 * obs[2:], -1, 1) * [1, -1]
        >>> east = ep.run_option("east", toward)  # stops where it reaches (2, 0)
        >>> rest = ep.run_option("reach_goal", toward)  # no reset in between, same budget
        >>> east.success, rest.task_success, ep.done, ep.steps == east.steps + rest.steps
        (True, True, True, True)
    """

    def __init__(self, env: gym.Env, *, max_steps: int, task_option: int | str | Option = 0):
        self.domain: OptionsDomain = find_domain(env)
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)):
            raise TypeError(f"max_steps must be an int, got {max_steps!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.max_steps = int(max_steps)
        self.task_option = self.domain.option_index(task_option)
        self.task_goal = np.zeros(self.domain.goal_space.shape, np.float32)
        self.steps = 0
        self.task_success = False
        self.failed = False
        self._obs: Any = None

    @property
    def steps_left(self) -> int:
        return self.max_steps - self.steps

    @property
    def done(self) -> bool:
        """The episode is over: task goal reached, a failure, or the budget spent."""
        return self.task_success or self.failed or self.steps >= self.max_steps

    @property
    def observation(self) -> Any:
        return self._obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the domain (its own ``reset`` options) and draw the task goal; return s_0."""
        d = self.domain
        self._obs, _ = d.reset(seed=seed, options=options)  # type: ignore[attr-defined]
        self.task_goal = d.options[self.task_option].sample_goal(d.np_random, d)  # type: ignore[attr-defined]
        self.steps = 0
        self.failed = False
        self.task_success = bool(d.termination(self.task_option, self.task_goal))
        return self._obs

    def run_option(
        self,
        option: int | str | Option,
        act: ActFn,
        *,
        goal: np.ndarray | None = None,
        horizon: int | None = None,
        on_step: StepFn | None = None,
    ) -> OptionRollout:
        """Execute ``option`` from the current state; see the module docstring for the stops.

        ``goal`` defaults to a draw from the option's sampler (which may read the current
        state); ``horizon`` to the option's H. ``on_step`` sees every transition as it happens.

        Raises:
            RuntimeError: the episode is already over (reset first).
        """
        if self._obs is None or self.done:
            raise RuntimeError(
                "TaskEpisode.run_option: the task episode is over (or was never reset); "
                "call reset() first"
            )
        d = self.domain
        o = d.option_index(option)
        opt = d.options[o]
        g = opt.sample_goal(d.np_random, d) if goal is None else np.asarray(goal, np.float32)  # type: ignore[attr-defined]
        h = opt.horizon if horizon is None else int(horizon)
        if h < 1:
            raise ValueError(f"horizon must be >= 1, got {h}")
        obs, achieved, actions = [self._obs], [d.achieved_goal()], []
        success = False
        for _ in range(min(h, self.steps_left)):
            a = act(self._obs, g)
            nxt, _, _, _, _ = d.step(a)  # type: ignore[attr-defined]
            self.steps += 1
            ag = d.achieved_goal()
            if on_step is not None:
                on_step(self._obs, a, nxt, ag)
            self._obs = nxt
            obs.append(nxt)
            achieved.append(ag)
            actions.append(np.asarray(a))
            success = bool(d.termination(o, g))
            self.task_success = bool(d.termination(self.task_option, self.task_goal))
            self.failed = bool(d.failed())
            if success or self.task_success or self.failed:
                break
        return OptionRollout(
            option=o,
            goal=g,
            observations=np.stack(obs),
            achieved_goals=np.stack(achieved).astype(np.float32),
            actions=np.stack(actions) if actions else np.zeros((0,)),
            success=success,
            task_success=self.task_success,
            failed=self.failed,
        )
