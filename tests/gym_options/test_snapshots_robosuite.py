"""RobosuiteBackend: exact save/restore of physics, gripper command and controller state."""

from __future__ import annotations

import re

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
