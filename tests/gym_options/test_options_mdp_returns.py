"""SMDP discounting in OptionsMDP on a domain with a task reward and known discounted returns."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from gym_options import OptionsMDP
from gym_options.domain import OptionsDomain
from gym_options.options import Option
from gym_options.snapshots.base import Snapshot

L = 8  # cells 0..L; cell 0 is a pit, cell L ends the episode


class TollRoad(gym.Env, OptionsDomain):
    """A corridor that pays ``c`` for entering cell c, and 100 for reaching the end (terminal).

    Deterministic: action 1 moves right, 0 left. Goals are ``cell / L``.
    """

    metadata = {"render_modes": []}

    def __init__(self, horizon: int = 10) -> None:
        self.observation_space = spaces.Box(0, L, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.goal_space = spaces.Box(0, 1, (1,), np.float32)
        self.snapshot_domain = "TollRoad"
        self.options = [Option(f"reach_{c}", goal=[c / L], horizon=horizon) for c in (3, 6, L, 0)]
        self.start_states = [Snapshot(self.snapshot_domain, c) for c in range(1, L)]
        self.pos = 1

    def achieved_goal(self) -> np.ndarray:
        return np.array([self.pos / L], np.float32)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        return np.all(np.abs(np.asarray(achieved) - np.asarray(desired)) < 0.5 / L, axis=-1)

    def failed(self) -> bool:
        return self.pos == 0

    def _capture(self) -> int:
        return self.pos

    def _restore(self, state: int) -> None:
        self.pos = int(state)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return self._obs(), {"start_state": self._reset_to_start_state(options)}

    def _obs(self) -> np.ndarray:
        return np.array([self.pos], np.float32)

    def step(self, action: Any):
        self.pos = int(np.clip(self.pos + (1 if int(action) == 1 else -1), 0, L))
        end = self.pos == L
        return self._obs(), 100.0 if end else float(self.pos), end, False, {}


def toward_goal(obs: dict) -> int:
    return int(obs["achieved_goal"][0] < obs["desired_goal"][0])


def _mdp(gamma: float, horizon: int = 10) -> tuple[OptionsMDP, TollRoad]:
    d = TollRoad(horizon)
    return OptionsMDP(d, toward_goal, gamma=gamma, max_decisions=None), d


def test_option_return_is_discounted_per_primitive_step_and_restarts_each_option() -> None:
    env, d = _mdp(gamma=0.5)
    env.reset(options={"start_state": 0})  # cell 1
    _, ret, term, _, info = env.step(0)  # reach_3: enters 2, 3
    assert (ret, info["duration"], info["option_success"], term) == (2 + 0.5 * 3, 2, True, False)
    _, ret, term, _, info = env.step(1)  # reach_6 from 3: the discount starts again at 1
    assert (ret, info["duration"], term) == (4 + 0.5 * 5 + 0.25 * 6, 3, False)
    _, ret, term, _, info = env.step(2)  # reach_end from 6: enters 7, then the terminal cell
    assert (ret, info["duration"], term, info["option_success"]) == (7 + 0.5 * 100, 2, True, True)


def test_horizon_and_failure_cut_the_return() -> None:
    env, d = _mdp(gamma=0.9, horizon=2)
    env.reset(options={"start_state": 0})
    _, ret, _, _, info = env.step(1)  # reach_6 from 1 with H = 2: enters 2, 3 only
    assert ret == pytest.approx(2 + 0.9 * 3) and info["duration"] == 2
    assert not info["option_success"] and d.pos == 3
    env, d = _mdp(gamma=0.9)
    env.reset(options={"start_state": 1})  # cell 2
    _, ret, _, _, info = env.step(3)  # reach_0: enters 1, then the pit (pays 0) ends it
    assert ret == pytest.approx(1 + 0.9 * 0) and info["duration"] == 2 and d.failed()


@pytest.mark.parametrize("gamma", [0.0, 0.37, 1.0])
def test_return_matches_the_discounted_sum_of_the_rewards_seen(gamma: float) -> None:
    env, d = _mdp(gamma=gamma)
    for s0 in range(len(d.start_states)):
        for o in range(len(d.options)):
            env.reset(options={"start_state": s0})
            # the option simulated by hand: step toward the goal until it, the pit, the end
            # or the horizon (an option started on its goal steps off and back)
            pos, goal, rewards = d.pos, round(float(d.options[o].goal[0]) * L), []
            while len(rewards) < 10:
                pos += 1 if pos < goal else -1
                rewards.append(100.0 if pos == L else float(pos))
                if pos in (goal, 0, L):
                    break
            _, ret, term, _, info = env.step(o)
            assert info["duration"] == len(rewards) and d.pos == pos
            assert ret == pytest.approx(sum(gamma**t * r for t, r in enumerate(rewards)))
            assert term == (pos == L)


# -- found by mutation testing (scripts/mutate.py options_mdp) ---------------------------------


def test_failure_termination_and_truncation_each_end_the_option_alone() -> None:
    d = TollRoad()
    env = OptionsMDP(d, lambda obs: 0, gamma=0.5, max_decisions=None)  # always left
    env.reset(options={"start_state": 1})  # cell 2
    _, ret, term, trunc, info = env.step(0)  # reach_3, walking away: enters 1, then the pit
    assert (ret, info["duration"], info["option_success"], term, trunc) == (
        1.0,
        2,
        False,
        False,
        False,
    )
    assert d.failed()
    env = OptionsMDP(d, lambda obs: 1, gamma=0.5, max_decisions=None)  # always right
    env.reset(options={"start_state": 6})  # cell 7
    _, ret, term, trunc, info = env.step(0)  # reach_3, walking away: the terminal cell
    assert (ret, info["duration"], info["option_success"], term, trunc) == (
        100.0,
        1,
        False,
        True,
        False,
    )
    limited = gym.wrappers.TimeLimit(d, max_episode_steps=3)
    env = OptionsMDP(limited, lambda obs: 1, gamma=0.5, max_decisions=None)
    env.reset(options={"start_state": 0})  # cell 1
    _, ret, term, trunc, info = env.step(0)  # reach_3 (cells 2, 3): reached at step 2
    assert (info["duration"], info["option_success"], trunc) == (2, True, False)
    _, ret, term, trunc, info = env.step(2)  # reach_end from 3: the time limit after one step
    assert (ret, info["duration"], info["option_success"], term, trunc) == (
        4.0,
        1,
        False,
        False,
        True,
    )
