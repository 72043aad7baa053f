"""gym.make passes the option-execution view's settings through; the spec rebuilds the stack."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import gym_options
from gym_options import FixedSampler, OptionExecution, UniformSampler
from gym_options.registration import VIEW_KWARGS


def test_view_settings_through_gym_make() -> None:
    env = gym.make(
        "InitSet-FourRooms-Symbolic-v0", sampler="uniform", reward_type="negative", horizon=7
    )
    assert isinstance(env, OptionExecution)
    assert isinstance(env.sampler, UniformSampler)
    assert env.reward_type == "negative" and env.horizon_override == 7
    assert env.unwrapped.options[0].horizon == 7  # FourRooms takes a horizon too
    env.reset(seed=0, options={"option": 0, "start_state": 0})
    rewards, done = [], False
    while not done:
        _, r, term, trunc, _ = env.step(0)  # turning in place never reaches the goal
        rewards.append(r)
        done = term or trunc
    assert trunc and len(rewards) == 7 and set(rewards) == {-1.0}


def test_spec_records_and_rebuilds_the_view_settings() -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0", sampler=FixedSampler(2, 9), horizon=11)
    assert env.spec.kwargs["horizon"] == 11
    assert env.spec.additional_wrappers[-1].kwargs["sampler"] == FixedSampler(2, 9)
    rebuilt = gym.make(env.spec)
    assert str(rebuilt) == str(env) and rebuilt.spec == env.spec
    assert rebuilt.horizon_override == 11 and rebuilt.sampler == FixedSampler(2, 9)
    a, ia = env.reset(seed=1)
    b, ib = rebuilt.reset(seed=1)
    assert (ia["option"], ia["start_state"]) == (ib["option"], ib["start_state"]) == (2, 9)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_defaults_unchanged_and_make_returns_the_view() -> None:
    env = gym_options.make("InitSet-FourRooms-Symbolic-v0")
    assert isinstance(env, OptionExecution)  # attributes such as compute_reward are reachable
    assert env.reward_type == "sparse" and env.horizon_override is None
    assert set(env.spec.additional_wrappers[-1].kwargs) == set(VIEW_KWARGS)


def test_a_bad_view_setting_names_the_choices() -> None:
    with pytest.raises(ValueError, match=r"Unknown sampler 'unifrom'.*Did you mean 'uniform'\?"):
        gym.make("InitSet-FourRooms-Symbolic-v0", sampler="unifrom")


def test_four_rooms_task_variant_rewards_the_task_cell() -> None:
    from tests.conftest import strict_check_env

    env = gym.make("InitSet-FourRooms-Task-v0")
    strict_check_env(env)
    d = env.unwrapped
    assert d.task_cell == (14, 14)
    start = [i for i, s in enumerate(d.start_states) if s.state.agent_pos == (13, 14)][0]
    env.reset(options={"option": "bottom_right", "start_state": start})  # facing east
    _, r, term, _, info = env.step(2)  # forward onto (14, 14): the task and the option's goal
    assert (r, term, info["is_success"], info["task_reward"]) == (1.0, True, True, 1.0)
    plain = gym.make("InitSet-FourRooms-Symbolic-v0")
    plain.reset(options={"option": "bottom_right", "start_state": start})
    assert plain.step(2)[4]["task_reward"] == 0.0  # the plain ids have no task reward
    with pytest.raises(ValueError, match=re.escape("task_cell (9, 9) is not a free cell")):
        gym.make("InitSet-FourRooms-Symbolic-v0", task_cell=(9, 9))
