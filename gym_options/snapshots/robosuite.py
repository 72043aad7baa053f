"""Snapshot backend for robosuite envs: the full MuJoCo physics state plus the controller state.

robosuite keeps state outside MuJoCo that a physics restore alone would leave stale: each
gripper's ``current_action`` (the Panda gripper integrates its command, 0.2 per step), the
controllers' goals, cached kinematics and nullspace posture targets (``initial_joint``), and
the env's step counter. :class:`RobosuiteBackend`
captures the physics with ``mj_getState(mjSTATE_INTEGRATION)`` (time, qpos, qvel, act, warm
start, ctrl, applied forces, mocap, ...) and restores it with ``mj_setState`` + ``mj_forward``,
then puts the gripper commands and nullspace targets back and resets every controller's goal
to the restored pose
(what robosuite's own reset does), so the first action after a restore is a delta from there.

Examples:
    >>> from gym_options.domains.manipulation import DoorEnv
    >>> from gym_options.snapshots.robosuite import RobosuiteBackend
    >>> env = DoorEnv(); _ = env.reset(options={"start_state": 0})
    >>> backend = RobosuiteBackend(); saved = backend.capture(env)
    >>> _ = env.step(env.action_space.sample()); backend.restore(env, saved)
    >>> bool((env.sim_env.sim.data.qpos[:7] == env.start_state_data["arm_qpos"][0]).all())
    True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gym_options.errors import require
from gym_options.snapshots.base import SnapshotBackend

__all__ = ["RobosuiteState", "RobosuiteBackend", "robosuite_env"]


@dataclass(frozen=True, eq=False)
class RobosuiteState:
    """One robosuite state.

    Args:
        physics: ``mj_getState(model, data, mjSTATE_INTEGRATION)`` (float64 vector).
        gripper_actions: per robot, per arm (``robot.arms`` order), the gripper's
            ``current_action``.
        timestep: the env's step counter.
        nullspace_targets: per robot, ``{part name: initial_joint}`` of its controllers: the
            joint configuration OSC's nullspace torques pull the arm toward (robosuite sets it
            to the home configuration when a controller is built). Parts left out keep theirs.
    """

    physics: np.ndarray
    gripper_actions: tuple[tuple[np.ndarray, ...], ...] = field(default=())
    timestep: int = 0
    nullspace_targets: tuple[dict[str, np.ndarray], ...] = field(default=())


def robosuite_env(env: Any) -> Any:
    """The robosuite env inside ``env``: itself, or found through ``.unwrapped`` (gymnasium
    wrappers, robosuite's own wrappers and its GymWrapper), then ``.sim_env`` (the manipulation
    domains) or ``.env`` (any other holder)."""
    # gymnasium envs and robosuite's own wrappers (not gym.Envs, attributes forwarded by
    # __getattr__: writing through one would set the wrapper's attribute) both unwrap
    e = getattr(env, "unwrapped", env)
    for attr in ("sim_env", "env"):
        if "sim" not in getattr(e, "__dict__", {}) and hasattr(e, attr):
            e = getattr(e, attr)
    if not hasattr(e, "sim") or not hasattr(e, "robots"):
        raise TypeError(f"expected a robosuite env (with .sim and .robots), got {type(e).__name__}")
    return e


class RobosuiteBackend(SnapshotBackend):
    """Save/restore any robosuite ``RobotEnv`` exactly (physics, gripper commands, controller)."""

    name = "robosuite"

    def __init__(self) -> None:
        self._mujoco = require("mujoco", "robosuite")
        self._spec = self._mujoco.mjtState.mjSTATE_INTEGRATION

    def _md(self, rs: Any) -> tuple[Any, Any]:
        return rs.sim.model._model, rs.sim.data._data

    def capture(self, env: Any) -> RobosuiteState:
        rs = robosuite_env(env)
        m, d = self._md(rs)
        physics = np.empty(self._mujoco.mj_stateSize(m, self._spec))
        self._mujoco.mj_getState(m, d, physics, self._spec)
        grippers = tuple(
            tuple(np.array(r.gripper[a].current_action, dtype=np.float64) for a in r.arms)
            for r in rs.robots
        )
        targets = tuple(
            {
                name: np.array(c.initial_joint, dtype=np.float64)
                for name, c in r.composite_controller.part_controllers.items()
                if getattr(c, "initial_joint", None) is not None
            }
            for r in rs.robots
        )
        return RobosuiteState(physics, grippers, int(rs.timestep), targets)

    def physics_from_qpos(self, env: Any, qpos: np.ndarray) -> np.ndarray:
        """A physics vector for configuration ``qpos`` at rest (zero velocity), from the current one."""
        rs = robosuite_env(env)
        m, d = self._md(rs)
        saved = np.empty(self._mujoco.mj_stateSize(m, self._spec))
        self._mujoco.mj_getState(m, d, saved, self._spec)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.time = 0.0
        out = np.empty_like(saved)
        self._mujoco.mj_getState(m, d, out, self._spec)
        self._mujoco.mj_setState(m, d, saved, self._spec)
        return out

    def restore(self, env: Any, state: RobosuiteState) -> None:
        rs = robosuite_env(env)
        m, d = self._md(rs)
        physics = np.asarray(state.physics, dtype=np.float64)
        size = self._mujoco.mj_stateSize(m, self._spec)
        if physics.shape != (size,):
            raise ValueError(
                f"physics state has shape {physics.shape}, this model needs ({size},): "
                "the snapshot comes from another model"
            )
        self._mujoco.mj_setState(m, d, physics, self._spec)
        self._mujoco.mj_forward(m, d)
        for r, actions in zip(rs.robots, state.gripper_actions):
            for arm, a in zip(r.arms, actions):
                r.gripper[arm].current_action = np.array(a, dtype=np.float64)
        for r, targets in zip(rs.robots, state.nullspace_targets):
            parts = r.composite_controller.part_controllers
            for name, q in targets.items():
                parts[name].initial_joint = np.array(q, dtype=np.float64)
        for r in rs.robots:
            cc = r.composite_controller
            cc.update_state()
            for c in cc.part_controllers.values():
                c.update(force=True)
            cc.reset()
        rs.timestep = int(state.timestep)
        rs.cur_time = float(d.time)
        rs.done = False

    def observe(self, env: Any) -> Any:
        """robosuite's own observation dict of the restored state."""
        return robosuite_env(env)._get_observations(force_update=True)
