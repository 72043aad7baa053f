"""InitSet-Door / -Lever / -Slide: spaces, start states S0, scripted success, failures, errors."""

from __future__ import annotations

import doctest
import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import gym_options  # noqa: F401 - registers the ids
from gym_options.domains.manipulation import (
    ACTION_LAYOUT,
    OBS_LAYOUT,
    DoorEnv,
    ManipulationDomain,
    scripted_action,
)
from gym_options.domains.manipulation.ik import classify_contacts, robot_geom_mask
from tests.conftest import strict_check_env

IDS = {"door": "InitSet-Door-v0", "lever": "InitSet-Lever-v0", "slide": "InitSet-Slide-v0"}
GOALS = {"door": 0.3, "lever": 1.0, "slide": 0.12}
OPTIONS = {"door": "open", "lever": "flip", "slide": "slide"}


@pytest.fixture(scope="module", params=list(IDS))
def view(request: pytest.FixtureRequest) -> gym.Env:
    """The gym.make view of one task, built once per module (construction ~1 s)."""
    env = gym.make(IDS[request.param])
    env.task_name = request.param  # type: ignore[attr-defined]
    yield env
    env.close()


def test_check_env(view: gym.Env) -> None:
    strict_check_env(view)


def test_spaces_options_and_layout(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    name = view.task_name
    assert d.action_space.shape == (13,) and np.all(d.action_space.low == -1)
    assert d.observation_space.shape == (48,) and d.observation_space.dtype == np.float32
    assert sum(s.stop - s.start for s in OBS_LAYOUT.values()) == 48
    assert [s.stop - s.start for s in ACTION_LAYOUT.values()] == [6, 3, 3, 1]
    assert d.option_names == [OPTIONS[name]]
    np.testing.assert_allclose(d.options[0].goal, [GOALS[name]])
    assert d.options[0].horizon == 250 and d.horizon == 250
    assert d.goal_space.shape == (1,)
    ach = np.array([[GOALS[name] - 0.01], [GOALS[name]], [GOALS[name] + 0.01]])
    np.testing.assert_array_equal(d.goal_reached(ach, d.options[0].goal), [False, True, True])
    # kp maps [-1, 1] -> [0, 300]; deltas and gripper pass through
    a = np.zeros(13)
    a[:6] = (-1, 0, 1, 0.5, -0.5, 0)
    a[6:] = 0.25
    np.testing.assert_allclose(d.robosuite_action(a)[:6], (0, 150, 300, 225, 75, 150))
    np.testing.assert_allclose(d.robosuite_action(a)[6:], 0.25)


def test_observation_matches_simulator(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    obs, _ = d.reset(options={"start_state": 7})
    data = d.sim_env.sim.data._data
    np.testing.assert_allclose(obs[OBS_LAYOUT["joint_pos"]], data.qpos[:7], atol=1e-6)
    np.testing.assert_allclose(obs[OBS_LAYOUT["object_joint_pos"]], [d.joint_pos], atol=1e-6)
    eef = data.site_xpos[d._eef_site]
    np.testing.assert_allclose(obs[OBS_LAYOUT["eef_pos"]], eef, atol=1e-6)
    handle = data.site_xpos[d.sim_env.handle_site_id]
    np.testing.assert_allclose(obs[OBS_LAYOUT["handle_to_eef"]], handle - eef, atol=1e-6)
    assert np.all(obs[OBS_LAYOUT["touch"]] > 0), "both finger pads feel the handle at a start state"
    np.testing.assert_array_equal(d.observation(), obs)  # the public current-observation accessor


def test_all_start_states_grasp_the_handle_without_collisions(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    data_file = d.start_state_data
    assert len(d.start_states) == 250
    assert len(np.unique(data_file["grasp_index"])) == 50
    assert np.all(np.bincount(data_file["grasp_index"]) == 5)
    rs = d.sim_env
    m, data = rs.sim.model._model, rs.sim.data._data
    mask = robot_geom_mask(m)
    p = rs.robots[0].gripper["right"].naming_prefix
    gid = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, p + n)
        for n in (
            "finger1_collision",
            "finger1_pad_collision",
            "finger2_collision",
            "finger2_pad_collision",
        )
    ]
    fingers = np.zeros(m.ngeom, dtype=bool)
    fingers[gid] = True
    q = np.empty((250, 7))
    for i, snap in enumerate(d.start_states):
        d.set_state(snap)
        rep = classify_contacts(
            m, data, robot=mask, fingers=fingers, pads=(gid[1], gid[3]), handle=rs.handle_geom_id
        )
        assert rep.pads_touching == (True, True), (i, rep)
        assert rep.collisions == (), (i, rep.collisions)
        assert d.handle_contact() and not d.failed(), i
        q[i] = data.qpos[:7]
    # the 5 IK solutions of each grasp are distinct configurations, all away from the limits
    for g in range(50):
        qs = q[data_file["grasp_index"] == g]
        dist = np.linalg.norm(qs[:, None] - qs[None], axis=-1)
        assert dist[np.triu_indices(5, 1)].min() > 0.3, g
    assert np.all(q > d._arm_lo) and np.all(q < d._arm_hi)


def test_scripted_controller_succeeds(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    successes = 0
    for i in (0, 125):
        obs, info = view.reset(options={"option": 0, "start_state": i})
        assert info["start_state"] == i and not info["is_success"]
        total = 0.0
        for _ in range(250):
            obs, r, term, trunc, info = view.step(scripted_action(d))
            total += info["task_reward"]
            if term or trunc:
                break
        if info["is_success"]:
            successes += 1
            assert term and r == 1.0 and info["failure"] is None
            assert obs["achieved_goal"][0] >= GOALS[view.task_name]
            # progress reward: the gain over the start, normalised by the distance to the goal
            gain = d._best - d.start_state_data["object_qpos"][i]
            assert total == pytest.approx(gain / GOALS[view.task_name], rel=1e-6)
    assert successes >= 1


def test_opening_the_gripper_loses_contact_and_fails(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    view.reset(options={"option": 0, "start_state": 3})
    a = np.zeros(13, dtype=np.float32)
    a[12] = -1.0  # open
    steps = 0
    term = False
    while not term and steps < 30:
        _, r, term, trunc, info = view.step(a)
        steps += 1
    assert term and not trunc and r == 0.0 and not info["is_success"]
    assert info["failure"] == "contact_lost" and d.failed() and steps < 30


def test_joint_limit_fails(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    d.reset(options={"start_state": 0})
    assert d.failure_reason() is None
    data = d.sim_env.sim.data._data
    data.qpos[0] = d._arm_hi[0] + 0.01
    assert d.at_joint_limit() and d.failure_reason() == "joint_limit"


def test_holding_still_keeps_the_start_configuration(view: gym.Env) -> None:
    """Start states are rest states: the OSC nullspace target is the start configuration."""
    d: ManipulationDomain = view.unwrapped
    hold = np.zeros(13, dtype=np.float32)
    hold[12] = 1.0
    for i in (2, 131, 249):
        d.reset(options={"start_state": i})
        q0 = d.sim_env.sim.data.qpos[:7].copy()
        for _ in range(10):
            *_, term, _, info = d.step(hold)
            assert not term, (i, info)
        assert np.abs(d.sim_env.sim.data.qpos[:7] - q0).max() < 0.01, i


def test_state_key_is_per_start_state(view: gym.Env) -> None:
    """Every start has joint position 0: the key must still tell the 250 of them apart."""
    d: ManipulationDomain = view.unwrapped
    keys = []
    for i in (0, 1, 249):
        d.reset(options={"start_state": i})
        keys.append(d.state_key())
    assert keys == [(0, 0), (1, 0), (249, 0)]
    d.step(np.zeros(13, np.float32))
    assert d.state_key() == (249, 1)


def test_reward_only_for_new_maxima() -> None:
    env = DoorEnv(horizon=5)
    env.reset(options={"start_state": 0})
    a = scripted_action(env)
    _, r1, *_ = env.step(a)
    assert r1 > 0
    back = -scripted_action(env)
    back[:6], back[12] = 1.0, 1.0
    _, r2, _, _, info = env.step(back)
    assert r2 == 0.0 and info["joint_pos"] < env._best
    for _ in range(3):
        *_, trunc, _ = env.step(np.zeros(13, np.float32))
    assert trunc
    env.close()


def test_bad_input_raises_clear_errors(view: gym.Env) -> None:
    d: ManipulationDomain = view.unwrapped
    with pytest.raises(ValueError, match=re.escape("start_state index 250 is outside S0 (0..249)")):
        d.reset(options={"start_state": 250})
    with pytest.raises(ValueError, match=re.escape("Unknown reset option 'start_sate'")):
        d.reset(options={"start_sate": 1})
    d.reset(options={"start_state": 0})
    with pytest.raises(ValueError, match=re.escape("action must have shape (13,), got (12,)")):
        d.step(np.zeros(12))
    with pytest.raises(ValueError, match=re.escape("action must be finite")):
        d.step(np.full(13, np.nan))
    with pytest.raises(ValueError, match=re.escape("Unknown option 'opne'")):
        view.reset(options={"option": "opne"})


def test_constructor_errors(tmp_path) -> None:  # noqa: ANN001
    with pytest.raises(ValueError, match=re.escape("horizon must be >= 1, got 0")):
        DoorEnv(horizon=0)
    with pytest.raises(TypeError, match=re.escape("horizon must be an int, got 2.5")):
        DoorEnv(horizon=2.5)  # type: ignore[arg-type]
    missing = str(tmp_path / "none.npz")
    with pytest.raises(
        FileNotFoundError, match=re.escape(f"start-state file {missing!r} not found")
    ):
        DoorEnv(start_states=missing)
    bad = tmp_path / "bad.npz"
    np.savez(bad, arm_qpos=np.zeros((3, 6)), gripper_qpos=np.zeros((3, 2)))
    with pytest.raises(
        ValueError, match=re.escape("'arm_qpos' must be an (N, 7) array, got (3, 6)")
    ):
        DoorEnv(start_states=str(bad))


@pytest.mark.parametrize(
    "module", ["gym_options.domains.manipulation.base", "gym_options.snapshots.robosuite"]
)
def test_docstring_examples_run(module: str) -> None:
    import importlib

    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
