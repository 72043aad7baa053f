"""RobosuiteBackend: exact save/restore of physics, gripper command and controller state."""

from __future__ import annotations

import re
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from gym_options.domains.manipulation import DoorEnv, scripted_action
from gym_options.snapshots.robosuite import RobosuiteBackend, RobosuiteState, robosuite_env


@pytest.fixture(scope="module")
def env() -> DoorEnv:
    e = DoorEnv()
    yield e
    e.close()


def _rollout(env: DoorEnv, actions: list[np.ndarray]) -> np.ndarray:
    return np.stack([env.step(a)[0] for a in actions])


def test_restore_replays_bit_identically(env: DoorEnv) -> None:
    env.reset(options={"start_state": 10})
    for _ in range(3):
        env.step(scripted_action(env))
    snap = env.get_state()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-0.3, 0.3, 13).astype(np.float32) for _ in range(8)]
    for a in actions:
        a[12] = 1.0
    first = _rollout(env, actions)
    best_after = env._best
    env.set_state(snap)
    second = _rollout(env, actions)
    np.testing.assert_array_equal(first, second)
    assert env._best == best_after


def test_restore_resets_gripper_command_and_controller_goal(env: DoorEnv) -> None:
    env.reset(options={"start_state": 0})
    snap = env.get_state()
    rs = robosuite_env(env)
    opening = np.zeros(13, np.float32)
    opening[12] = -1.0
    for _ in range(3):
        env.step(opening)
    assert rs.robots[0].gripper["right"].current_action[0] > -1.0  # opening was integrated
    env.set_state(snap)
    np.testing.assert_array_equal(rs.robots[0].gripper["right"].current_action, [-1.0, 1.0])
    controller = rs.robots[0].part_controllers["right"]
    np.testing.assert_allclose(controller.goal_pos, controller.ref_pos)
    # the nullspace posture target is the start configuration, not robosuite's home pose
    np.testing.assert_array_equal(controller.initial_joint, env.start_state_data["arm_qpos"][0])
    eef = rs.sim.data.site_xpos[env._eef_site].copy()
    hold = np.zeros(13, np.float32)
    hold[12] = 1.0
    env.step(hold)  # a zero delta right after a restore holds the restored pose
    assert np.linalg.norm(rs.sim.data.site_xpos[env._eef_site] - eef) < 0.005
    assert rs.timestep == 1


def test_capture_is_a_copy_and_observe_gives_robosuite_obs(env: DoorEnv) -> None:
    backend = RobosuiteBackend()
    env.reset(options={"start_state": 5})
    state = backend.capture(env)
    assert isinstance(state, RobosuiteState) and state.timestep == 0
    saved = state.physics.copy()
    env.step(scripted_action(env))
    np.testing.assert_array_equal(state.physics, saved)
    backend.restore(env, state)
    obs = backend.observe(env)
    np.testing.assert_allclose(obs["robot0_joint_pos"], env.start_state_data["arm_qpos"][5])


def test_errors(env: DoorEnv) -> None:
    backend = RobosuiteBackend()
    with pytest.raises(
        ValueError, match=re.escape("physics state has shape (3,), this model needs")
    ):
        backend.restore(env, RobosuiteState(np.zeros(3)))
    with pytest.raises(
        TypeError, match=re.escape("expected a robosuite env (with .sim and .robots), got int")
    ):
        backend.capture(3)


# -- found by mutation testing (docs/testing.md) --------------------------------------------
def test_restore_through_a_robosuite_wrapper_reaches_the_env_itself(env: DoorEnv) -> None:
    # robosuite's Wrapper is no gym.Env and forwards attributes: the step counter and the done
    # flag must be written on the env inside, not on the wrapper (they once were)
    from robosuite.wrappers import Wrapper

    env.reset(options={"start_state": 0})
    rs = robosuite_env(env)

    class Holder:  # any object keeping the env as .env, without forwarding
        def __init__(self, inner) -> None:
            self.env = inner

    wrappers = (Wrapper(rs), Wrapper(Wrapper(rs)), rs, gym.wrappers.TimeLimit(env, 50), Holder(rs))
    for wrapped in wrappers:
        assert robosuite_env(wrapped) is rs
    backend = RobosuiteBackend()
    state = backend.capture(Wrapper(rs))
    rs.timestep, rs.done = 7, True
    backend.restore(Wrapper(rs), state)
    assert rs.timestep == 0 and rs.done is False
    rs.step(np.zeros(rs.action_dim))  # robosuite's own step refuses a done episode


def test_only_an_env_with_a_simulator_and_robots_is_accepted() -> None:
    class SimOnly:
        sim = object()

    with pytest.raises(TypeError, match=re.escape("(with .sim and .robots), got SimOnly")):
        robosuite_env(SimOnly())


def test_the_nullspace_targets_come_back_from_the_snapshot(env: DoorEnv) -> None:
    env.reset(options={"start_state": 3})
    rs, backend = robosuite_env(env), RobosuiteBackend()
    arm = rs.robots[0].part_controllers["right"]
    target = np.asarray(arm.initial_joint, dtype=np.float64).copy()
    state = backend.capture(env)
    assert set(state.nullspace_targets[0]) >= {"right"}
    np.testing.assert_array_equal(state.nullspace_targets[0]["right"], target)
    arm.initial_joint = target + 0.3
    backend.restore(env, state)
    np.testing.assert_array_equal(arm.initial_joint, target)


def test_a_second_restore_without_a_step_refreshes_the_controller(env: DoorEnv) -> None:
    # a controller skips its kinematics update unless it stepped since the last one: a restore
    # must force it, or two restores in a row leave the first one's reference pose
    backend = RobosuiteBackend()
    env.reset(options={"start_state": 0})
    rs = robosuite_env(env)
    a = backend.capture(env)
    env.reset(options={"start_state": 20})
    b = backend.capture(env)
    backend.restore(env, a)
    backend.restore(env, b)
    arm = rs.robots[0].part_controllers["right"]
    np.testing.assert_allclose(arm.ref_pos, rs.sim.data.site_xpos[env._eef_site], atol=1e-9)
    np.testing.assert_allclose(arm.joint_pos, rs.sim.data.qpos[:7], atol=1e-12)


def test_physics_from_qpos_is_that_configuration_at_rest_and_leaves_the_env_alone(env) -> None:
    from gym_options.snapshots.mujoco import MujocoState, _layout

    env.reset(options={"start_state": 2})
    for _ in range(3):
        env.step(scripted_action(env))
    rs, backend = robosuite_env(env), RobosuiteBackend()
    before = backend.capture(env).physics
    m, d = rs.sim.model._model, rs.sim.data._data
    assert np.abs(d.qvel).max() > 0 and d.time > 0 and np.abs(d.qacc_warmstart).max() > 0
    q = d.qpos.copy() + 0.01
    spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    out = MujocoState(backend.physics_from_qpos(env, q), spec, _layout(m, spec))
    np.testing.assert_array_equal(out.qpos, q)
    assert not out.qvel.any() and not out["warmstart"].any() and out.time == 0.0
    np.testing.assert_array_equal(backend.capture(env).physics, before)  # env untouched


def test_errors_name_the_other_model_and_the_extra(env: DoorEnv, monkeypatch) -> None:
    from gym_options.errors import DependencyNotInstalled

    with pytest.raises(ValueError, match=re.escape("the snapshot comes from another model")):
        RobosuiteBackend().restore(env, RobosuiteState(np.zeros(3)))
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(
        DependencyNotInstalled, match=re.escape('pip install "initsets[robosuite]"')
    ):
        RobosuiteBackend()
