"""Misuse a new user runs into gets an error (or warning) that quotes the value and the fix."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import gym_options  # noqa: F401 - registers InitSet-*
from gym_options import OptionsMDP
from gym_options.domains.four_rooms import FourRoomsEnv
from gym_options.wrappers.options_mdp import InitiationWarning


def _stay(obs: dict) -> int:
    return 0


def test_options_mdp_refuses_the_option_execution_view() -> None:
    view = gym.make("InitSet-FourRooms-Symbolic-v0")
    msg = (
        "OptionsMDP needs the options domain, not an option-execution view: got "
        "<OptionExecution<FourRoomsEnv<InitSet-FourRooms-Symbolic-v0>>>. Pass the domain "
        "(e.g. gym.make('InitSet-...').unwrapped)"
    )
    with pytest.raises(TypeError, match=re.escape(msg)):
        OptionsMDP(view, _stay)
    OptionsMDP(view.unwrapped, _stay)  # the domain itself is fine


def test_options_mdp_warns_when_no_option_can_start() -> None:
    env = OptionsMDP(FourRoomsEnv(obs_type="symbolic"), _stay, initiation_fn=lambda d, o: [0] * 4)
    env.reset(seed=0, options={"start_state": 0})
    msg = (
        "OptionsMDP: no option can start in the current state (1, 1, 0) (initiation mask "
        "[False, False, False, False] over ['top_left', 'top_right', 'bottom_left', "
        "'bottom_right'])"
    )
    with pytest.warns(InitiationWarning, match=re.escape(msg)):
        mask = env.action_masks()
    assert not mask.any()


def test_goal_outside_the_goal_space() -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    msg = "goal [5.0, 5.0] is outside the goal space Box(0.0, 1.0, (2,), float32) (low [0.0, 0.0], high [1.0, 1.0])"
    with pytest.raises(ValueError, match=re.escape(msg)):
        env.reset(options={"option": 0, "start_state": 0, "goal": [5.0, 5.0]})
    with pytest.raises(ValueError, match=re.escape("goal has shape (3,), expected (2,)")):
        env.reset(options={"option": 0, "start_state": 0, "goal": [0.1, 0.1, 0.1]})
    obs, _ = env.reset(options={"option": 0, "start_state": 0, "goal": [0.5, 0.5]})
    np.testing.assert_array_equal(obs["desired_goal"], [0.5, 0.5])


def test_action_outside_the_action_space() -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    env.reset(seed=0)
    msg = "action 5 is not in the action space Discrete(3): expected an int in 0..2"
    with pytest.raises(ValueError, match=re.escape(msg)):
        env.step(5)
    with pytest.raises(ValueError, match=re.escape("action 1.5 is not in the action space")):
        env.step(1.5)
    env.step(np.int64(2))  # what SB3 passes


def test_compute_reward_with_mismatched_shapes() -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    msg = (
        "compute_reward: achieved_goal has shape (4, 2) and desired_goal (3, 2); they must have "
        "the same shape, ending in the goal dimension 2 (e.g. (2,) or (batch, 2))"
    )
    with pytest.raises(ValueError, match=re.escape(msg)):
        env.compute_reward(np.zeros((4, 2)), np.zeros((3, 2)), None)
    with pytest.raises(ValueError, match=re.escape("has shape (4, 3) and desired_goal (4, 3)")):
        env.compute_reward(np.zeros((4, 3)), np.zeros((4, 3)), None)
    np.testing.assert_array_equal(env.compute_reward(np.zeros((4, 2)), np.zeros((4, 2)), None), 1)
