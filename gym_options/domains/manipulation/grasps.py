"""Grasp poses on a handle and the start states S0 built from them (paper Appendix B.2).

The paper generated grasps with GPG and arm configurations with IKFlow; neither is available
here, so S0 is built from the handle's own geometry:

1. :class:`HandleGeometry` reads the handle geom (a capsule or a box) at the object's closed
   position: its centre, bar axis b, half-length and cross-section.
2. :func:`sample_grasp` draws a grasp: a point along the bar (``t``, keeping the pads
   ``bar_margin`` from its ends), an approach direction a perpendicular to the bar at angle
   ``phi`` from the task's nominal approach, a closing direction c = +/-(b x a) (``sign``: the
   two wrist flips of the symmetric gripper) and a depth offset. The pads are centred on the
   bar (up to 6 mm palm-side of its axis) and closed to the bar's width along c, minus
   ``SQUEEZE`` per pad so they touch.
3. :func:`generate_start_states` keeps a grasp when damped-least-squares IK from random seeds
   finds ``n_ik`` distinct (pairwise joint distance > ``min_ik_distance``) arm
   configurations for it, each with both pads touching the handle, no other contact involving
   the robot within ``clearance`` (self, table, object, mount), and every arm joint more than
   ``limit_margin`` inside its range. Grasps closer than 1 cm and 15 degrees to a kept one are
   near-duplicates and rejected.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from gym_options.domains.manipulation.ik import ArmIK, classify_contacts, robot_geom_mask

__all__ = ["HandleGeometry", "Grasp", "sample_grasp", "generate_start_states", "SQUEEZE"]

#: how far each pad is pushed into the handle in a start state (m): the pads touch.
SQUEEZE = 0.0015
#: pad centre to grip site along the approach axis, and pad inner face to finger joint (m).
PAD_DEPTH = 0.0036
PAD_FACE = 0.0005
#: the Panda finger joints' range (each finger, m).
FINGER_MAX = 0.04


@dataclass(frozen=True)
class HandleGeometry:
    """A straight handle bar in world coordinates."""

    centre: np.ndarray
    axis: np.ndarray
    half_length: float
    #: capsule: (r, r) along any two perpendicular axes; box: half extents along ``cross``.
    half_width: tuple[float, float]
    cross: np.ndarray  # (2, 3) the two cross-section axes (box), arbitrary for a capsule
    capsule: bool

    @classmethod
    def from_geom(cls, model: Any, data: Any, geom: int) -> HandleGeometry:
        size = model.geom_size[geom]
        mat = data.geom_xmat[geom].reshape(3, 3)
        pos = data.geom_xpos[geom].copy()
        if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            return cls(
                pos, mat[:, 2].copy(), float(size[1]), (size[0],) * 2, mat[:, :2].T.copy(), True
            )
        if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX:
            k = int(np.argmax(size))
            o = [i for i in range(3) if i != k]
            return cls(
                pos,
                mat[:, k].copy(),
                float(size[k]),
                (size[o[0]], size[o[1]]),
                mat[:, o].T.copy(),
                False,
            )
        raise ValueError(f"handle geom {model.geom(geom).name!r} must be a capsule or a box")

    def width(self, closing: np.ndarray) -> float:
        """The bar's extent along ``closing`` (perpendicular to the axis)."""
        if self.capsule:
            return 2.0 * self.half_width[0]
        return 2.0 * float(
            abs(closing @ self.cross[0]) * self.half_width[0]
            + abs(closing @ self.cross[1]) * self.half_width[1]
        )


@dataclass(frozen=True)
class Grasp:
    """A grasp: grip-site pose (``pos``, ``mat``), finger joint value and its parameters."""

    pos: np.ndarray
    mat: np.ndarray
    finger: float
    params: np.ndarray  # (t, phi, sign, depth)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def sample_grasp(
    handle: HandleGeometry,
    approach: np.ndarray,
    rng: np.random.Generator,
    *,
    phi_max: float,
    bar_margin: float,
    max_depth: float = 0.006,
) -> Grasp:
    """Draw one grasp on ``handle`` around the nominal ``approach`` direction (world)."""
    b = handle.axis
    n0 = _unit(approach - (approach @ b) * b)
    t = rng.uniform(-handle.half_length + bar_margin, handle.half_length - bar_margin)
    phi = rng.uniform(-phi_max, phi_max)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    depth = rng.uniform(-max_depth, 0.0)  # pads centred on the bar or slightly palm-side of it
    a = np.cos(phi) * n0 + np.sin(phi) * np.cross(b, n0)
    c = sign * np.cross(b, a)
    mat = np.column_stack((c, np.cross(a, c), a))
    pos = handle.centre + t * b + (PAD_DEPTH + depth) * a
    finger = handle.width(c) / 2.0 + PAD_FACE - SQUEEZE
    return Grasp(pos, mat, float(finger), np.array((t, phi, sign, depth)))


def _duplicate(g: Grasp, kept: list[Grasp]) -> bool:
    for k in kept:
        ang = np.arccos(np.clip(g.mat[:, 2] @ k.mat[:, 2], -1.0, 1.0))
        if (
            np.linalg.norm(g.pos - k.pos) < 0.01
            and ang < np.deg2rad(15.0)
            and g.params[2] == k.params[2]
        ):
            return True
    return False


def generate_start_states(
    task: Any,
    *,
    approach: np.ndarray,
    phi_max: float,
    bar_margin: float,
    seed: int = 0,
    n_grasps: int = 50,
    n_ik: int = 5,
    seeds_per_grasp: int = 60,
    min_ik_distance: float = 0.3,
    clearance: float = 0.003,
    limit_margin: float = 0.15,
    max_grasp_tries: int = 5000,
    home_noise: float = 0.8,
) -> dict[str, np.ndarray]:
    """Build S0 for a reset robosuite task (object at its closed position); see the module doc.

    Returns arrays: ``arm_qpos`` (N, 7), ``gripper_qpos`` (N, 2), ``object_qpos`` (N,),
    ``grasp_index`` (N,), ``grasp_pos`` (G, 3), ``grasp_mat`` (G, 3, 3), ``grasp_params`` (G, 4)
    and ``stats`` (tried grasps, duplicates, grasps without enough IK solutions).
    """
    rng = np.random.default_rng(seed)
    robot = task.robots[0]
    model = copy.copy(task.sim.model._model)
    model.geom_margin[:] = clearance  # report anything within `clearance` as a contact
    data = mujoco.MjData(model)
    base_qpos = task.sim.data._data.qpos.copy()
    arm_q = np.asarray(robot._ref_joint_pos_indexes)
    arm_v = np.asarray(robot._ref_joint_vel_indexes)
    grip_q = np.asarray(robot._ref_gripper_joint_pos_indexes["right"])
    site = task.sim.model.site_name2id(robot.gripper["right"].important_sites["grip_site"])
    ik = ArmIK(model, site, arm_q, arm_v)
    home = np.asarray(robot.init_qpos, dtype=np.float64)
    lo, hi = ik.lo + limit_margin, ik.hi - limit_margin
    mask = robot_geom_mask(model)
    prefix = robot.gripper["right"].naming_prefix
    gid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, prefix + n)  # noqa: E731
    pads = (gid("finger1_pad_collision"), gid("finger2_pad_collision"))
    fingers = np.zeros(model.ngeom, dtype=bool)
    fingers[[gid("finger1_collision"), gid("finger2_collision"), *pads]] = True
    handle_id = task.handle_geom_id
    mujoco.mj_forward(model, data)
    handle = HandleGeometry.from_geom(model, task.sim.data._data, handle_id)
    approach = np.asarray(approach, dtype=np.float64)

    kept: list[Grasp] = []
    configs: list[np.ndarray] = []
    grips: list[np.ndarray] = []
    index: list[int] = []
    tried = dups = short = 0
    while len(kept) < n_grasps:
        if tried >= max_grasp_tries:
            raise RuntimeError(
                f"only {len(kept)} of {n_grasps} grasps after {tried} tries; relax the sampler"
            )
        tried += 1
        g = sample_grasp(handle, approach, rng, phi_max=phi_max, bar_margin=bar_margin)
        if not 0.0 <= g.finger <= FINGER_MAX or _duplicate(g, kept):
            dups += 1
            continue
        qpos = base_qpos.copy()
        qpos[grip_q] = (g.finger, -g.finger)
        sols: list[np.ndarray] = []
        for k in range(seeds_per_grasp):
            if len(sols) == n_ik or (k >= seeds_per_grasp // 2 and not sols):
                break
            if k % 2 == 0:
                s = home + rng.normal(0.0, home_noise, home.shape)
            else:
                s = rng.uniform(ik.lo, ik.hi)
            q, ok = ik.solve(qpos, g.pos, g.mat, s)
            if not ok or np.any(q < lo) or np.any(q > hi):
                continue
            if any(np.linalg.norm(q - o) < min_ik_distance for o in sols):
                continue
            data.qpos[:] = qpos
            data.qpos[arm_q] = q
            mujoco.mj_forward(model, data)
            rep = classify_contacts(
                model, data, robot=mask, fingers=fingers, pads=pads, handle=handle_id
            )
            if rep.valid:
                sols.append(q)
        if len(sols) < n_ik:
            short += 1
            continue
        kept.append(g)
        for q in sols:
            configs.append(q)
            grips.append(np.array((g.finger, -g.finger)))
            index.append(len(kept) - 1)
    obj = np.full(len(configs), float(base_qpos[task.object_qpos_addr]))
    return {
        "arm_qpos": np.array(configs),
        "gripper_qpos": np.array(grips),
        "object_qpos": obj,
        "grasp_index": np.array(index, dtype=np.int64),
        "grasp_pos": np.array([g.pos for g in kept]),
        "grasp_mat": np.array([g.mat for g in kept]),
        "grasp_params": np.array([g.params for g in kept]),
        "stats": np.array((tried, dups, short), dtype=np.int64),
    }
