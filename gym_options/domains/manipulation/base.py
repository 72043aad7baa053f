"""InitSet manipulation domains: Door, Lever and Slide on robosuite with a Panda arm (Appendix A).

Description:
    A Panda arm on a table in front of a 1-DoF articulated object: robosuite's door (no latch),
    our crank lever, or our sliding knob (:mod:`.tasks`, :mod:`.objects`). Every episode starts
    from one of 250 arm configurations with the gripper closed on the object's handle
    (50 grasp poses x 5 inverse-kinematics solutions, paper Appendix B.2) and the agent must
    move the object's joint to its goal without letting go. One option per task (``open``,
    ``flip``, ``slide``) whose goal is the joint target; the goal space is the joint position.

Action Space:
    ``Box(-1, 1, (13,), float32)``, fed to robosuite's OSC_POSE controller in ``variable_kp``
    mode at 20 Hz, in the controller's own order:

    - ``[0:6]`` stiffness kp of (x, y, z, ax, ay, az), mapped linearly from [-1, 1] to the
      controller's [0, 300] (0 gives its default 150); robosuite sets kp to this value every
      step (damping follows, critically damped: kd = 2 sqrt(kp));
    - ``[6:9]`` end-effector position change, scaled to +/-0.05 m per step (robot base frame);
    - ``[9:12]`` end-effector orientation change (axis-angle), scaled to +/-0.5 rad per step;
    - ``[12]`` gripper: > 0 closes, < 0 opens (the Panda command moves 0.2 of its range a step).

Observation:
    ``Box(low, high, (48,), float32)`` with finite per-component bounds (:data:`OBS_BOUNDS`,
    joint ranges for joint positions; values are clipped to them); :data:`OBS_LAYOUT` gives the
    slices. Proprioception
    (33): arm joint positions (7), velocities (7), end-effector (grip site) position (3) and
    quaternion (4, w x y z), finger joint positions (2) and velocities (2), tactile: the two
    finger-pad touch sensors (2, N) and the wrist force (3, N) and torque (3, N m). Object
    (15): moving body position (3) and quaternion (4), joint position (1) and velocity (1),
    handle position (3) and handle minus end-effector position (3).

Rewards:
    Progress (Appendix B.2): whenever the joint position exceeds its maximum so far in the
    episode, the increase divided by the distance from the start to the goal; 0 otherwise.
    Reaching the goal from the start sums to 1.

Termination:
    ``terminated`` on success (joint position >= goal) or failure (:meth:`failed`): no finger
    touches the handle any more, or an arm joint is within 0.1 rad of its limit (robosuite's
    ``check_q_limits`` tolerance). ``truncated`` after ``horizon`` (250) steps.

Registered Configurations:
    ``InitSet-Door-v0`` (goal 0.3 rad), ``InitSet-Lever-v0`` (goal 1.0 rad),
    ``InitSet-Slide-v0`` (goal 0.12 m); ``gym.make`` returns the
    :class:`~gym_options.wrappers.OptionExecution` view.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain
from gym_options.errors import require
from gym_options.options import Option
from gym_options.rendering import (
    MujocoFrameRenderer,
    View,
    check_camera_name,
    check_render_mode,
)
from gym_options.snapshots.base import Snapshot
from gym_options.snapshots.robosuite import RobosuiteBackend, RobosuiteState

__all__ = [
    "ManipulationDomain",
    "DoorEnv",
    "LeverEnv",
    "SlideEnv",
    "TaskSpec",
    "OBS_LAYOUT",
    "ACTION_LAYOUT",
    "scripted_action",
]

#: name -> slice of the 48-dim observation.
OBS_LAYOUT: dict[str, slice] = {}
_sizes = [
    ("joint_pos", 7),
    ("joint_vel", 7),
    ("eef_pos", 3),
    ("eef_quat", 4),
    ("gripper_qpos", 2),
    ("gripper_qvel", 2),
    ("touch", 2),
    ("wrist_force", 3),
    ("wrist_torque", 3),
    ("object_pos", 3),
    ("object_quat", 4),
    ("object_joint_pos", 1),
    ("object_joint_vel", 1),
    ("handle_pos", 3),
    ("handle_to_eef", 3),
]
_i = 0
for _name, _n in _sizes:
    OBS_LAYOUT[_name] = slice(_i, _i + _n)
    _i += _n
OBS_DIM = _i
#: (low, high) of each observation component (joint ranges for the joint positions).
OBS_BOUNDS: dict[str, tuple[float, float]] = {
    "joint_vel": (-10.0, 10.0),
    "eef_pos": (-3.0, 3.0),
    "eef_quat": (-1.0, 1.0),
    "gripper_qpos": (-0.05, 0.05),
    "gripper_qvel": (-1.0, 1.0),
    "touch": (0.0, 1000.0),
    "wrist_force": (-1000.0, 1000.0),
    "wrist_torque": (-100.0, 100.0),
    "object_pos": (-3.0, 3.0),
    "object_quat": (-1.0, 1.0),
    "object_joint_vel": (-10.0, 10.0),
    "handle_pos": (-3.0, 3.0),
    "handle_to_eef": (-3.0, 3.0),
}
#: name -> slice of the 13-dim action (robosuite's variable_kp order).
ACTION_LAYOUT = {
    "kp": slice(0, 6),
    "delta_pos": slice(6, 9),
    "delta_ori": slice(9, 12),
    "gripper": slice(12, 13),
}
#: arm joints closer than this to a limit end the rollout (robosuite's check_q_limits value).
JOINT_LIMIT_TOLERANCE = 0.1
#: the gripper command in every start state: fully closed (Panda gripper ``current_action``).
CLOSED = np.array([-1.0, 1.0])


@dataclass(frozen=True)
class TaskSpec:
    """What distinguishes the three domains."""

    name: str
    task: str  # class name in .tasks
    option: str
    #: nominal approach direction (world) of the grasp sampler, and its spread about the bar.
    approach: tuple[float, float, float]
    phi_max: float
    bar_margin: float
    unit: str


TASKS: dict[str, TaskSpec] = {
    "door": TaskSpec("door", "DoorTask", "open", (0.0, -1.0, 0.0), np.deg2rad(80), 0.03, "rad"),
    "lever": TaskSpec("lever", "LeverTask", "flip", (1.0, 0.0, 0.0), np.deg2rad(80), 0.02, "rad"),
    "slide": TaskSpec("slide", "SlideTask", "slide", (0.0, 0.0, -1.0), np.deg2rad(80), 0.015, "m"),
}


def controller_config() -> dict[str, Any]:
    """robosuite's BASIC composite config for the Panda with OSC_POSE in variable_kp mode."""
    robosuite = require("robosuite", "robosuite")
    cfg = robosuite.load_composite_controller_config(controller="BASIC", robot="Panda")
    cfg["body_parts"]["right"]["impedance_mode"] = "variable_kp"
    return cfg


def make_task(name: str, **kwargs: Any) -> Any:
    """Build the robosuite task ``name`` headless, deterministic and without its own horizon."""
    require("robosuite", "robosuite")
    from gym_options.domains.manipulation import tasks

    spec = TASKS[name]
    opts = dict(
        robots="Panda",
        controller_configs=controller_config(),
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        horizon=250,
        ignore_done=True,
        hard_reset=False,
        initialization_noise=None,
    )
    opts.update(kwargs)
    return getattr(tasks, spec.task)(**opts)


def start_state_file(name: str) -> str:
    return str(resources.files("gym_options") / "data" / f"manipulation_{name}.npz")


@dataclass(frozen=True, eq=False)
class ManipulationState:
    """Domain payload: the robosuite state plus the episode's best joint position and step."""

    sim: Any
    best: float
    t: int


class ManipulationDomain(gym.Env, OptionsDomain):
    """Shared implementation of :class:`DoorEnv`, :class:`LeverEnv` and :class:`SlideEnv`."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}
    spec_name: ClassVar[str] = ""
    #: ``camera_name`` choices: robosuite's cameras of the scene.
    RENDER_VIEWS: ClassVar[tuple[str, ...]] = (
        "frontview",
        "agentview",
        "sideview",
        "birdview",
        "robot0_robotview",
        "robot0_eye_in_hand",
    )

    def __init__(
        self,
        *,
        horizon: int = 250,
        start_states: str | None = None,
        render_mode: str | None = None,
        width: int = 256,
        height: int = 256,
        camera_name: str = "frontview",
    ) -> None:
        check_render_mode(render_mode, self.metadata)
        check_camera_name(camera_name, self.RENDER_VIEWS)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
            raise TypeError(f"horizon must be an int, got {horizon!r}")
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        mujoco = require("mujoco", "robosuite")
        self._mujoco = mujoco
        self.task_spec = TASKS[self.spec_name]
        self.horizon = int(horizon)
        self.sim_env = make_task(self.spec_name)
        self.sim_env.reset()
        rs = self.sim_env
        self._m, self._d = rs.sim.model._model, rs.sim.data._data
        robot = rs.robots[0]
        self.robot = robot
        self._arm_q = np.asarray(robot._ref_joint_pos_indexes)
        self._arm_v = np.asarray(robot._ref_joint_vel_indexes)
        self._grip_q = np.asarray(robot._ref_gripper_joint_pos_indexes["right"])
        self._grip_v = np.asarray(robot._ref_gripper_joint_vel_indexes["right"])
        gripper = robot.gripper["right"]
        self._eef_site = rs.sim.model.site_name2id(gripper.important_sites["grip_site"])
        name2id = lambda kind, n: mujoco.mj_name2id(self._m, kind, n)  # noqa: E731
        g = mujoco.mjtObj.mjOBJ_GEOM
        p = gripper.naming_prefix
        self._finger_geoms = np.array(
            [
                name2id(g, p + n)
                for n in (
                    "finger1_collision",
                    "finger1_pad_collision",
                    "finger2_collision",
                    "finger2_pad_collision",
                )
            ]
        )
        self._sensor_adr = {}
        for name in ("initset_touch_left", "initset_touch_right", p + "force_ee", p + "torque_ee"):
            sid = name2id(mujoco.mjtObj.mjOBJ_SENSOR, name)
            self._sensor_adr[name] = slice(
                self._m.sensor_adr[sid], self._m.sensor_adr[sid] + self._m.sensor_dim[sid]
            )
        self._touch = (
            self._sensor_adr["initset_touch_left"],
            self._sensor_adr["initset_touch_right"],
        )
        self._force, self._torque = (
            self._sensor_adr[p + "force_ee"],
            self._sensor_adr[p + "torque_ee"],
        )
        self._obj_q, self._obj_v = rs.object_qpos_addr, rs.object_qvel_addr
        jnt = self._m.jnt_range[robot._ref_joint_indexes]
        obj_jnt = rs.sim.model.joint_name2id(rs.object_joint)
        self.joint_range = self._m.jnt_range[obj_jnt].astype(np.float32)
        self._arm_lo = jnt[:, 0] + JOINT_LIMIT_TOLERANCE
        self._arm_hi = jnt[:, 1] - JOINT_LIMIT_TOLERANCE
        self.joint_goal = float(rs.joint_goal)
        low, high = robot.action_limits
        self._kp_lo, self._kp_hi = low[:6], high[:6]
        self._substeps = int(round(rs.control_timestep / rs.model_timestep))
        self.backend = RobosuiteBackend()

        self.action_space = spaces.Box(-1.0, 1.0, (13,), np.float32)
        self.observation_space = self._observation_box(jnt)
        self.goal_space = spaces.Box(self.joint_range[:1], self.joint_range[1:], (1,), np.float32)
        self.options = [
            Option(
                self.task_spec.option,
                goal=np.array([self.joint_goal], np.float32),
                horizon=self.horizon,
                info={"unit": self.task_spec.unit},
            )
        ]
        self.snapshot_domain = f"InitSet-{self.spec_name.capitalize()}"
        self.start_state_data = self._load_start_states(
            start_states or start_state_file(self.spec_name)
        )
        self.start_states = self._make_start_snapshots(self.start_state_data)
        self._start_joint = 0.0
        self._best = 0.0
        self._t = 0
        self.render_mode, self.camera_name = render_mode, camera_name
        self.renderer: MujocoFrameRenderer | None = None
        if render_mode == "rgb_array":  # our own offscreen renderer on robosuite's model/data
            # (robosuite's has_offscreen_renderer would also render camera observables)
            views = {
                name: View(camera=name, shadows=False, reflections=False, geom_groups=(1, 2))
                for name in self.RENDER_VIEWS
            }
            self.renderer = MujocoFrameRenderer(self._m, self._d, views, width=width, height=height)
        self._start_index = -1

    def _observation_box(self, arm_range: np.ndarray) -> spaces.Box:
        """Finite bounds per component (:data:`OBS_BOUNDS`); observations are clipped to them."""
        lo = np.empty(OBS_DIM, np.float32)
        hi = np.empty(OBS_DIM, np.float32)
        for name, sl in OBS_LAYOUT.items():
            b = OBS_BOUNDS.get(name)
            if name == "joint_pos":
                lo[sl], hi[sl] = arm_range[:, 0], arm_range[:, 1]
            elif name == "object_joint_pos":
                lo[sl], hi[sl] = self.joint_range[0] - 0.05, self.joint_range[1] + 0.05
            else:
                lo[sl], hi[sl] = b
        self._obs_lo, self._obs_hi = lo, hi
        return spaces.Box(lo, hi, (OBS_DIM,), np.float32)

    # -- start states ------------------------------------------------------------------------
    def _load_start_states(self, path: str) -> dict[str, np.ndarray]:
        try:
            with np.load(path) as f:
                data = {k: f[k] for k in f.files}
        except FileNotFoundError:
            raise FileNotFoundError(
                f"start-state file {path!r} not found; generate it with "
                f"scripts/generate_manipulation_start_states.py --task {self.spec_name}"
            ) from None
        for key, width in (("arm_qpos", 7), ("gripper_qpos", 2)):
            a = data.get(key)
            if a is None or a.ndim != 2 or a.shape[1] != width:
                raise ValueError(
                    f"start-state file {path!r}: {key!r} must be an (N, {width}) array, got "
                    f"{None if a is None else a.shape}"
                )
        return data

    def _make_start_snapshots(self, data: dict[str, np.ndarray]) -> list[Snapshot]:
        base = self._d.qpos.copy()
        snaps = []
        for i, (q, g, o) in enumerate(
            zip(data["arm_qpos"], data["gripper_qpos"], data["object_qpos"])
        ):
            qpos = base.copy()
            qpos[self._arm_q], qpos[self._grip_q], qpos[self._obj_q] = q, g, o
            physics = self.backend.physics_from_qpos(self.sim_env, qpos)
            # the arm's nullspace posture target is the start configuration itself, so holding
            # still keeps this IK solution instead of drifting toward robosuite's home pose
            sim = RobosuiteState(physics, ((CLOSED.copy(),),), 0, ({"right": q.copy()},))
            label = f"grasp {int(data['grasp_index'][i])}, IK solution {i % 5}"
            snaps.append(Snapshot(self.snapshot_domain, ManipulationState(sim, float(o), 0), label))
        return snaps

    # -- options-domain contract -------------------------------------------------------------
    @property
    def joint_pos(self) -> float:
        """The object's joint position (rad for hinges, m for the slider)."""
        return float(self._d.qpos[self._obj_q])

    def achieved_goal(self) -> np.ndarray:
        """The joint position, clipped to the joint range (soft limits overshoot by ~1e-4)."""
        q = np.array([self.joint_pos], dtype=np.float32)
        return np.clip(q, self.goal_space.low, self.goal_space.high)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """The joint is at or past the goal (goals are targets to reach, not to hold exactly)."""
        a = np.asarray(achieved, dtype=np.float32)[..., 0]
        return a >= np.asarray(desired, dtype=np.float32)[..., 0]

    def handle_contact(self) -> bool:
        """Does any finger geom touch the handle geom now?"""
        d = self._d
        n = d.ncon
        if n == 0:
            return False
        g = d.contact.geom[:n]
        h = self.sim_env.handle_geom_id
        other = np.where(g[:, 0] == h, g[:, 1], np.where(g[:, 1] == h, g[:, 0], -1))
        return bool(np.isin(other, self._finger_geoms).any())

    def at_joint_limit(self) -> bool:
        q = self._d.qpos[self._arm_q]
        return bool(np.any(q <= self._arm_lo) or np.any(q >= self._arm_hi))

    def failure_reason(self) -> str | None:
        if not self.handle_contact():
            return "contact_lost"
        if self.at_joint_limit():
            return "joint_limit"
        return None

    def failed(self) -> bool:
        return self.failure_reason() is not None

    def state_key(self) -> tuple[int, int]:
        """``(start index, step)``: the S0 entry this episode began from (-1 for a Snapshot off
        S0) and the steps since. Every start state has the same joint position (0), so the
        default key (the achieved goal) would give all 250 of them one count."""
        return (self._start_index, self._t)

    def _capture(self) -> ManipulationState:
        return ManipulationState(self.backend.capture(self.sim_env), self._best, self._t)

    def _restore(self, state: ManipulationState) -> None:
        if not isinstance(state, ManipulationState):
            raise TypeError(f"expected a ManipulationState payload, got {type(state).__name__}")
        self.backend.restore(self.sim_env, state.sim)
        self._best, self._t = float(state.best), int(state.t)

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        idx = self._reset_to_start_state(options)
        self._best = self._start_joint = self.joint_pos
        self._t = 0
        self._start_index = idx
        return self._observe(), {"start_state": idx, "joint_pos": self.joint_pos}

    def robosuite_action(self, action: np.ndarray) -> np.ndarray:
        """Map a [-1, 1]^13 action to robosuite's (kp in [0, 300], deltas, gripper)."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (13,):
            raise ValueError(f"action must have shape (13,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a}")
        a = np.clip(a, -1.0, 1.0)
        out = a.copy()
        out[:6] = self._kp_lo + (a[:6] + 1.0) * 0.5 * (self._kp_hi - self._kp_lo)
        return out

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        rs_action = self.robosuite_action(action)
        rs, sim = self.sim_env, self.sim_env.sim
        policy_step = True
        for _ in range(self._substeps):  # robosuite's step loop without its observables
            sim.step1()
            rs._pre_action(rs_action, policy_step)
            sim.step2()
            policy_step = False
        rs.timestep += 1
        rs.cur_time += rs.control_timestep
        self._t += 1
        q = self.joint_pos
        span = max(self.joint_goal - self._start_joint, 1e-6)
        reward = max(0.0, q - self._best) / span
        self._best = max(self._best, q)
        success = bool(self.goal_reached(self.achieved_goal(), self.options[0].goal))
        reason = None if success else self.failure_reason()
        info = {"joint_pos": q, "is_success": success, "failure": reason}
        truncated = self._t >= self.horizon
        return self._observe(), float(reward), bool(success or reason), bool(truncated), info

    def observation(self) -> np.ndarray:
        return self._observe()

    def _observe(self) -> np.ndarray:
        d = self._d
        eef = d.site_xpos[self._eef_site]
        quat = np.empty(4)
        self._mujoco.mju_mat2Quat(quat, d.site_xmat[self._eef_site])
        body = self.sim_env.moving_body_id
        handle = d.site_xpos[self.sim_env.handle_site_id]
        s = d.sensordata
        obs = np.concatenate(
            (
                d.qpos[self._arm_q],
                d.qvel[self._arm_v],
                eef,
                quat,
                d.qpos[self._grip_q],
                d.qvel[self._grip_v],
                s[self._touch[0]],
                s[self._touch[1]],
                s[self._force],
                s[self._torque],
                d.xpos[body],
                d.xquat[body],
                d.qpos[self._obj_q : self._obj_q + 1],
                d.qvel[self._obj_v : self._obj_v + 1],
                handle,
                handle - eef,
            )
        )
        return np.clip(obs, self._obs_lo, self._obs_hi).astype(np.float32)

    def render(self) -> np.ndarray | None:
        if self.renderer is None:
            return None
        return self.renderer.render(self.camera_name)

    def render_view(self, view: str) -> np.ndarray:
        """A frame from camera ``view`` (one of :data:`RENDER_VIEWS`), whatever ``camera_name`` is."""
        if self.renderer is None:
            raise ValueError('render_view needs an env made with render_mode="rgb_array"')
        return self.renderer.render(view)

    def close(self) -> None:
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None
        sim_env = getattr(self, "sim_env", None)
        if sim_env is not None:
            sim_env.close()
            self.sim_env = None


def scripted_action(env: ManipulationDomain, *, speed: float = 0.5, kp: float = 1.0) -> np.ndarray:
    """A hand-written policy that drives the object joint forward through the grasp.

    It moves the end-effector along the handle's instantaneous velocity for a positive joint
    velocity (the handle site's Jacobian column for the object joint) and, for hinges, turns
    it with the object, keeping the gripper closed. ``speed`` scales the delta (in action
    units); ``kp`` is the stiffness action. Used by the tests and the docs.
    """
    m, d, mj = env._m, env._d, env._mujoco
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mj.mj_jacSite(m, d, jp, jr, env.sim_env.handle_site_id)
    v, w = jp[:, env._obj_v], jr[:, env._obj_v]  # handle twist per unit joint velocity
    norm = max(float(np.linalg.norm(v)), 1e-9)
    a = np.zeros(13, dtype=np.float32)
    a[ACTION_LAYOUT["kp"]] = kp
    a[ACTION_LAYOUT["delta_pos"]] = v / norm * speed
    # the joint change that linear step implies (speed * 0.05 m / |v|), as rotation in 0.5 rad units
    a[ACTION_LAYOUT["delta_ori"]] = np.clip(w * (speed * 0.05 / norm) / 0.5, -1.0, 1.0)
    a[ACTION_LAYOUT["gripper"]] = 1.0
    return a


class DoorEnv(ManipulationDomain):
    """InitSet-Door: open robosuite's door (no latch) to 0.3 rad; option ``open``.

    Examples:
        >>> from gym_options.domains.manipulation import DoorEnv, scripted_action
        >>> env = DoorEnv(); obs, info = env.reset(options={"start_state": 0})
        >>> obs.shape, env.option_names, env.joint_goal, len(env.start_states)
        ((48,), ['open'], 0.3, 250)
        >>> for _ in range(20):
        ...     obs, reward, terminated, truncated, info = env.step(scripted_action(env))
        ...     if terminated: break
        >>> info["is_success"], info["failure"]
        (True, None)
    """

    spec_name = "door"


class LeverEnv(ManipulationDomain):
    """InitSet-Lever: flip the crank lever from 0 to 1.0 rad; option ``flip``."""

    spec_name = "lever"


class SlideEnv(ManipulationDomain):
    """InitSet-Slide: slide the knob along its rail from 0 to 0.12 m; option ``slide``."""

    spec_name = "slide"
