"""The generic OptionsEnv adapter, the Option record and the MiniGrid snapshot backend."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gym_options import Option, OptionExecution, OptionsEnv, Snapshot
from gym_options.snapshots.base import SnapshotBackend
from gym_options.snapshots.minigrid import MiniGridBackend


class PendulumBackend(SnapshotBackend):
    name = "pendulum"

    def capture(self, env):
        return env.unwrapped.state.copy()

    def restore(self, env, state):
        env.unwrapped.state = state.copy()

    def observe(self, env):
        return env.unwrapped._get_obs()


def make_pendulum() -> OptionsEnv:
    return OptionsEnv(
        gym.make("Pendulum-v1").unwrapped,
        [Option("upright", goal=[0.0], horizon=20)],
        achieved_goal=lambda e: np.array([np.arctan2(np.sin(e.state[0]), np.cos(e.state[0]))]),
        goal_space=gym.spaces.Box(-np.pi, np.pi, (1,), np.float32),
        backend=PendulumBackend(),
        goal_tolerance=0.2,
    )


def test_adapter_start_states_and_view() -> None:
    env = make_pendulum()
    env.reset(seed=0)
    env.unwrapped.state = np.array([0.1, 0.0])
    s_up = env.add_start_state()
    env.unwrapped.state = np.array([3.0, 0.0])
    env.add_start_state()
    view = OptionExecution(env)
    obs, info = view.reset(options={"option": 0, "start_state": 0})
    np.testing.assert_allclose(obs["achieved_goal"], [0.1], atol=1e-6)
    assert info["start_state"] == 0 and isinstance(s_up, Snapshot)
    _, r, term, _, info = view.step(np.zeros(1, np.float32))
    assert term and info["is_success"] and r == 1.0
    obs, info = view.reset(options={"option": 0, "start_state": 1})
    _, r, term, trunc, info = view.step(np.zeros(1, np.float32))
    assert not term and not info["is_success"]
    with warnings.catch_warnings():  # only Pendulum's own advisories (its [-2, 2] actions)
        warnings.simplefilter("ignore")
        check_env(OptionExecution(make_pendulum()))


def test_runtime_option_with_custom_termination() -> None:
    env = make_pendulum()
    idx = env.add_option(
        Option(
            "fast", goal=[0.0], horizon=5, termination=lambda d, g: abs(d.unwrapped.state[1]) > 1.0
        )
    )
    assert idx == 1
    env.reset(seed=0)
    env.unwrapped.state = np.array([1.5, 0.0])
    view = OptionExecution(env)
    view.reset(options={"option": "fast", "start_state": env.add_start_state()})
    done = False
    for _ in range(5):
        _, _, done, trunc, info = view.step(np.zeros(1, np.float32))
        if done or trunc:
            break
    assert done and info["is_success"]  # falling from 1.5 rad builds |velocity| > 1 quickly
    with pytest.raises(ValueError, match=re.escape("An option named 'fast' already exists")):
        env.add_option(Option("fast", goal=[0.0]))


def test_minigrid_backend_restores_grid_and_carrying() -> None:
    import minigrid  # noqa: F401

    env = gym.make("MiniGrid-DoorKey-5x5-v0").unwrapped
    env.reset(seed=1)
    b = MiniGridBackend()
    state = b.capture(env)
    key_pos = next(
        (x, y)
        for x in range(5)
        for y in range(5)
        if env.grid.get(x, y) and env.grid.get(x, y).type == "key"
    )
    env.grid.set(*key_pos, None)
    env.agent_pos = (1, 1)
    env.step_count = 9
    b.restore(env, state)
    assert env.grid.get(*key_pos).type == "key"
    assert tuple(env.agent_pos) == state.agent_pos and env.step_count == state.step_count
    np.testing.assert_array_equal(env.grid.encode(), state.grid)
    assert b.observe(env)["image"].shape == (7, 7, 3)


def test_option_validation() -> None:
    with pytest.raises(ValueError, match=re.escape("Option 'a': horizon must be >= 1, got 0")):
        Option("a", goal=[0.0], horizon=0)
    with pytest.raises(
        TypeError, match=re.escape("Option name must be a non-empty string, got ''")
    ):
        Option("", goal=[0.0])
    with pytest.raises(
        TypeError, match=re.escape("Option 'a': termination must be callable, got 3")
    ):
        Option("a", goal=[0.0], termination=3)
    o = Option("s", goal=lambda rng: rng.uniform(size=2))
    g = o.sample_goal(np.random.default_rng(0))
    assert g.dtype == np.float32 and g.shape == (2,)


def test_adapter_bad_input() -> None:
    with pytest.raises(
        TypeError, match=re.escape("goal_space must be a gymnasium.spaces.Box, got Discrete(2)")
    ):
        OptionsEnv(
            gym.make("Pendulum-v1"),
            [],
            achieved_goal=lambda e: 0,
            goal_space=gym.spaces.Discrete(2),
            backend=PendulumBackend(),
        )
    env = OptionsEnv(
        gym.make("Pendulum-v1").unwrapped,
        [],
        achieved_goal=lambda e: 0,
        goal_space=gym.spaces.Box(0, 1),
        backend=PendulumBackend(),
    )
    with pytest.raises(
        ValueError, match=re.escape("OptionsEnv has no options; add one with add_option()")
    ):
        OptionExecution(env)


def test_minigrid_backend_carrying_step_count_and_static_grid() -> None:
    # found by mutation testing (scripts/mutate.py snapshots_minigrid): the carried object and
    # the step count were never compared with values known independently of the capture
    import minigrid  # noqa: F401
    from minigrid.core.world_object import Box, Key

    env = gym.make("MiniGrid-DoorKey-5x5-v0").unwrapped
    env.reset(seed=1)
    for _ in range(3):
        env.step(0)  # turn left: step_count 3
    env.carrying = Box("red", contains=Key("yellow"))
    b = MiniGridBackend()
    state = b.capture(env)
    assert state.step_count == 3
    env.carrying.contains.color = "blue"  # the live object changes after the capture
    env.carrying, env.step_count = None, 0
    b.restore(env, state)
    assert env.step_count == 3
    assert (env.carrying.type, env.carrying.color) == ("box", "red")
    assert (env.carrying.contains.type, env.carrying.contains.color) == ("key", "yellow")
    env.carrying.contains.color = "green"  # and the restored one is not the snapshot's
    b.restore(env, state)
    assert env.carrying.contains.color == "yellow"

    static = MiniGridBackend(static_grid=True)
    s = static.capture(env)
    assert s.grid is None
    door = next(
        (x, y)
        for x in range(5)
        for y in range(5)
        if env.grid.get(x, y) and env.grid.get(x, y).type == "door"
    )
    env.grid.set(*door, None)
    static.restore(env, s)  # a static grid is left as it is
    assert env.grid.get(*door) is None
