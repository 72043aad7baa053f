"""InitSet-FourRooms: layout, start states, options, rendering and ground-truth reachability."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gym_options
from gym_options.domains.four_rooms import ROOM_CENTRES, FourRoomsEnv
from tests.conftest import strict_check_env

IDS = ["InitSet-FourRooms-v0", "InitSet-FourRooms-Symbolic-v0"]


@pytest.fixture(scope="module")
def sym() -> gym.Env:
    return gym.make("InitSet-FourRooms-Symbolic-v0")


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id: str) -> None:
    strict_check_env(gym.make(env_id))
    sb3_check_env(gym.make(env_id))


def test_layout_and_start_states(sym: gym.Env) -> None:
    d: FourRoomsEnv = sym.unwrapped
    free = d.free
    # walls on the border and on x = 9 and y = 9, except one doorway per inner wall segment
    assert not free[0, :].any() and not free[:, 0].any() and not free[18, :].any()
    assert free[9, :].sum() == 2 and free[:, 9].sum() == 2
    assert len(d.start_states) == 260 == free.sum()
    for name, cell in ROOM_CENTRES.items():
        assert free[cell], name
    labels = {s.label for s in d.start_states}
    assert len(labels) == 260


def test_reset_to_every_start_state(sym: gym.Env) -> None:
    d: FourRoomsEnv = sym.unwrapped
    for i, snap in enumerate(d.start_states):
        obs, info = sym.reset(options={"option": 0, "start_state": i})
        assert info["start_state"] == i
        assert d.agent_cell == snap.state.agent_pos and d.agent_dir == 0
        x, y = snap.state.agent_pos
        np.testing.assert_allclose(obs["observation"], [x / 18, y / 18, 0.0], atol=1e-7)
        np.testing.assert_allclose(obs["achieved_goal"], [x / 18, y / 18], atol=1e-7)


def test_layout_is_fixed_and_seed_configurable() -> None:
    a, b = FourRoomsEnv(obs_type="symbolic"), FourRoomsEnv(obs_type="symbolic")
    np.testing.assert_array_equal(a.free, b.free)
    c = FourRoomsEnv(obs_type="symbolic", layout_seed=3)
    assert not np.array_equal(a.free, c.free)
    with pytest.raises(ValueError, match=re.escape("Snapshot from another env")):
        c.set_state(a.start_states[0])


@pytest.mark.parametrize("H", [50, 12])
def test_bfs_controller_reaches_centre_iff_path_within_horizon(H: int) -> None:
    """From every start state, BFS succeeds exactly when the shortest path fits in H, on that step."""
    sym = gym_options.OptionExecution(FourRoomsEnv(obs_type="symbolic", horizon=H))
    d: FourRoomsEnv = sym.unwrapped
    n_far = 0
    for o, (name, cell) in enumerate(ROOM_CENTRES.items()):
        dist = d.distances_to(cell)
        for i, snap in enumerate(d.start_states):
            x, y = snap.state.agent_pos
            need = int(dist[x, y, 0])
            obs, info = sym.reset(options={"option": name, "start_state": i})
            steps, terminated, truncated, success = 0, False, False, False
            while not (terminated or truncated):
                xyd = np.array([[*d.agent_cell, d.agent_dir]])
                obs, r, terminated, truncated, info = sym.step(int(d.greedy_actions(dist, xyd)[0]))
                steps += 1
                success = info["is_success"]
                assert r == (1.0 if success else 0.0)
            if need <= H:
                # a rollout that starts on the centre succeeds on its first step (a turn in place)
                assert success and terminated and not truncated and steps == max(need, 1), (o, i)
            else:
                n_far += 1
                assert not success and truncated and steps == H, (o, i, need, steps)
    # H = 50 reaches every centre from every cell; H = 12 leaves most pairs out of reach
    assert (n_far == 0) if H == 50 else (n_far > 500)


def test_image_observation_matches_minigrid_render() -> None:
    rgb = FourRoomsEnv(obs_type="rgb", render_mode="rgb_array")
    gray = FourRoomsEnv(obs_type="grayscale")
    obs_rgb, _ = rgb.reset(options={"start_state": 17})
    obs_gray, _ = gray.reset(options={"start_state": 17})
    full = rgb.render()  # MiniGrid's own full-grid rendering, 19 * 8 pixels
    assert full.shape == (152, 152, 3)
    idx = np.arange(84) * 152 // 84
    np.testing.assert_array_equal(obs_rgb, full[np.ix_(idx, idx)])
    expect = (full[np.ix_(idx, idx)].astype(np.float32) @ [0.299, 0.587, 0.114]).round()
    np.testing.assert_array_equal(obs_gray[..., 0], expect.astype(np.uint8))
    # the agent is visible: moving it changes the frame
    obs2, *_ = gray.step(2)
    obs3, *_ = gray.step(0)
    assert not np.array_equal(obs2, obs3)


def test_options_and_goals(sym: gym.Env) -> None:
    d = sym.unwrapped
    assert d.option_names == list(ROOM_CENTRES)
    for o, cell in zip(d.options, ROOM_CENTRES.values()):
        np.testing.assert_allclose(o.sample_goal(d.np_random), np.array(cell) / 18)
        assert o.horizon == 50


def test_bad_input() -> None:
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Unknown obs_type 'symbolc'; choose from ['grayscale', 'rgb', 'symbolic']. Did you mean 'symbolic'?"
        ),
    ):
        FourRoomsEnv(obs_type="symbolc")
    with pytest.raises(TypeError, match=re.escape("layout_seed must be an int, got 1.5")):
        FourRoomsEnv(layout_seed=1.5)
    with pytest.raises(
        ValueError, match=re.escape("render_mode must be None or 'rgb_array', got 'human'")
    ):
        FourRoomsEnv(render_mode="human")
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Unknown env id 'InitSet-FourRoom-v0'. Did you mean 'InitSet-FourRooms-v0'"
        ),
    ):
        gym_options.make("InitSet-FourRoom-v0")


@pytest.mark.parametrize("full", [False, True])
def test_dynamics_match_minigrid_step_for_step(full: bool) -> None:
    """Our step equals MiniGridEnv.step on the same layout, over a long random action sequence."""
    import minigrid  # noqa: F401

    ours = FourRoomsEnv(obs_type="symbolic", full_action_space=full)
    ref = gym.make("MiniGrid-FourRooms-v0", max_steps=10**9).unwrapped
    ref.reset(seed=0)
    np.testing.assert_array_equal(
        [
            [ref.grid.get(x, y) is None or ref.grid.get(x, y).type == "goal" for y in range(19)]
            for x in range(19)
        ],
        ours.free,
    )
    rng = np.random.default_rng(0)
    for i in rng.choice(len(ours.start_states), 20, replace=False):
        ours.reset(options={"start_state": int(i)})
        ref.agent_pos, ref.agent_dir = ours.agent_pos, 0
        for a in rng.integers(0, ours.action_space.n, 200):
            if (
                a == 2
                and ref.grid.get(*ref.front_pos) is not None
                and ref.grid.get(*ref.front_pos).type == "goal"
            ):
                continue  # MiniGrid's own goal object ends its episode; ours has no goal object
            ours.step(a)
            ref.step(a)
            assert (
                ours.agent_cell == tuple(int(v) for v in ref.agent_pos)
                and ours.agent_dir == ref.agent_dir
            )
