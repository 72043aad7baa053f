"""TaskEpisode (several options in one task episode), observation(), state-seeing goal samplers."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import gym_options
from gym_options import Option, OptionExecution, TaskEpisode
from sb3_initsets.learners.toy_envs import PointMassEnv, SlipperyChainEnv


def toward(obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    return np.clip(10 * (goal - obs), -1, 1).astype(np.float32)


def test_options_run_back_to_back_without_reset() -> None:
    dom = PointMassEnv()  # corners: 0 (-.8, -.8), 1 (-.8, .8), 2 (.8, -.8), 3 (.8, .8)
    ep = TaskEpisode(dom, max_steps=100, task_option=0)
    s0 = ep.reset(seed=0, options={"start_state": 24})  # (0.8, 0.8): corner_3 already
    np.testing.assert_allclose(s0, [0.8, 0.8])
    np.testing.assert_allclose(ep.task_goal, [-0.8, -0.8])
    r1 = ep.run_option("corner_1", toward)
    # 0.1 per step: within the 0.15 tolerance of x = -0.8 after 15 steps
    assert r1.success and not r1.task_success and r1.steps == 15
    np.testing.assert_array_equal(r1.observations[0], s0)  # started where the episode was
    np.testing.assert_allclose(r1.observations[-1], [-0.8, 0.8], atol=0.15)
    r2 = ep.run_option(0, toward)
    np.testing.assert_allclose(r2.observations[0], r1.observations[-1])  # no reset in between
    assert r2.success and r2.task_success and ep.done and ep.steps == r1.steps + r2.steps
    assert r2.achieved_goals.shape == (r2.steps + 1, 2) and r2.actions.shape == (r2.steps, 2)
    with pytest.raises(RuntimeError, match=re.escape("the task episode is over")):
        ep.run_option(1, toward)


def test_one_step_budget_and_the_option_horizon() -> None:
    dom = PointMassEnv()
    ep = TaskEpisode(dom, max_steps=10, task_option=0)
    ep.reset(seed=0, options={"start_state": 24})
    stay = lambda obs, goal: np.zeros(2, np.float32)  # noqa: E731
    a = ep.run_option(1, stay, horizon=4)
    b = ep.run_option(1, stay)  # H = 30 but only 6 steps are left
    assert (a.steps, b.steps, ep.steps, ep.steps_left, ep.done) == (4, 6, 10, 0, True)
    assert not (a.success or b.success or ep.task_success)
    with pytest.raises(ValueError, match=re.escape("max_steps must be >= 1, got 0")):
        TaskEpisode(dom, max_steps=0)
    with pytest.raises(ValueError, match=re.escape("Unknown option 'corner_9'")):
        TaskEpisode(dom, max_steps=5, task_option="corner_9")


def test_goal_sampler_sees_the_state() -> None:
    dom = PointMassEnv()
    seen = []

    def ahead(rng: np.random.Generator, d) -> np.ndarray:
        seen.append(d.observation().copy())
        return np.clip(d.achieved_goal() - 0.3, -1, 1)

    dom.add_option(Option("ahead", goal=ahead, goal_sees_state=True, horizon=10))
    ep = TaskEpisode(dom, max_steps=50)
    ep.reset(seed=0, options={"start_state": 24})
    r = ep.run_option("ahead", toward)
    np.testing.assert_allclose(r.goal, [0.5, 0.5])
    np.testing.assert_allclose(seen[-1], [0.8, 0.8])
    # the option-execution view hands its sampler the domain after restoring the start state
    view = OptionExecution(dom)
    obs, _ = view.reset(seed=0, options={"option": "ahead", "start_state": 12})  # (0, 0)
    np.testing.assert_allclose(obs["desired_goal"], [-0.3, -0.3])
    with pytest.raises(ValueError, match=re.escape("call sample_goal(rng, domain)")):
        dom.options[-1].sample_goal(np.random.default_rng(0))
    with pytest.raises(TypeError, match=re.escape("goal_sees_state=True needs a sampler")):
        Option("fixed", goal=[0.0, 0.0], goal_sees_state=True)


def _domains() -> list[tuple[str, gym.Env]]:
    ids = [
        "InitSet-FourRooms-Symbolic-v0",
        "InitSet-FourRooms-v0",
        "InitSet-AntMediumMaze-v0",
        "InitSet-PointMediumMaze-v0",
        "InitSet-MontezumaRevenge-v0",
    ]
    return [(i, gym.make(i).unwrapped) for i in ids] + [
        ("SlipperyChain", SlipperyChainEnv()),
        ("PointMass", PointMassEnv()),
    ]


def test_observation_accessor_on_every_domain() -> None:
    """(The manipulation domains are checked in test_manipulation.py.)"""
    for env_id, dom in _domains():
        obs, _ = dom.reset(seed=0)
        np.testing.assert_array_equal(dom.observation(), obs, err_msg=env_id)
        step_obs = dom.step(dom.action_space.sample())[0]
        np.testing.assert_array_equal(dom.observation(), step_obs, err_msg=env_id)
        dom.close()
    assert gym_options.OptionsDomain.observation is not PointMassEnv.observation
