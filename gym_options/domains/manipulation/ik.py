"""Inverse kinematics and contact checks for start-state generation, on a private MuJoCo copy.

- :class:`ArmIK`: damped-least-squares IK of the arm (7 joints) for a pose of the gripper's
  ``grip_site``, from a given seed; clamps to the joint ranges.
- :func:`classify_contacts`: splits the contacts of a configuration into touches (finger
  geoms on the handle) and collisions (anything else involving the robot).

Both work on a copy of the env's ``MjModel`` with its own ``MjData``, so the env is untouched.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

__all__ = ["ArmIK", "ContactReport", "classify_contacts", "robot_geom_mask", "rotation_error"]

#: body-name prefixes of everything that belongs to the robot (arm, gripper, mount).
ROBOT_PREFIXES = ("robot0_", "gripper0_", "fixed_mount0_")


def rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``current`` (3x3) to ``target`` (3x3)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (target @ current.T).reshape(-1))
    q *= np.sign(q[0]) if q[0] != 0 else 1.0
    s = np.linalg.norm(q[1:])
    if s < 1e-12:
        return np.zeros(3)
    return 2.0 * np.arctan2(s, q[0]) * q[1:] / s


class ArmIK:
    """Damped least squares IK for ``site`` over the joints ``qpos_idx`` / ``dof_idx``.

    Args:
        model: an ``MjModel`` (a private copy is fine; its data is created here).
        site: the site whose pose is solved for (the gripper's ``grip_site``).
        qpos_idx, dof_idx: the arm's qpos and dof addresses.
        damping: lambda of ``dq = J^T (J J^T + lambda^2 I)^-1 e``.
    """

    def __init__(
        self,
        model: Any,
        site: int,
        qpos_idx: np.ndarray,
        dof_idx: np.ndarray,
        *,
        damping: float = 0.05,
        max_iters: int = 150,
        pos_tol: float = 5e-4,
        rot_tol: float = 5e-3,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = site
        self.qpos_idx = np.asarray(qpos_idx)
        self.dof_idx = np.asarray(dof_idx)
        jnt = model.dof_jntid[self.dof_idx]
        self.lo, self.hi = model.jnt_range[jnt, 0], model.jnt_range[jnt, 1]
        self.damping = damping
        self.max_iters = max_iters
        self.pos_tol, self.rot_tol = pos_tol, rot_tol
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))

    def site_pose(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()

    def solve(
        self, qpos: np.ndarray, target_pos: np.ndarray, target_mat: np.ndarray, seed: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """Arm joints reaching the target from ``seed`` (other joints from ``qpos``); (q, converged)."""
        m, d = self.model, self.data
        d.qpos[:] = qpos
        q = np.clip(np.asarray(seed, dtype=np.float64), self.lo, self.hi)
        lam2 = self.damping**2 * np.eye(6)
        for _ in range(self.max_iters):
            d.qpos[self.qpos_idx] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            ep = target_pos - d.site_xpos[self.site]
            er = rotation_error(d.site_xmat[self.site].reshape(3, 3), target_mat)
            if np.linalg.norm(ep) < self.pos_tol and np.linalg.norm(er) < self.rot_tol:
                return q, True
            mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
            jac = np.vstack((self._jp[:, self.dof_idx], self._jr[:, self.dof_idx]))
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2, np.concatenate((ep, er)))
            n = np.linalg.norm(dq)
            if n > 0.4:
                dq *= 0.4 / n
            q = np.clip(q + dq, self.lo, self.hi)
        return q, False


def robot_geom_mask(model: Any) -> np.ndarray:
    """Bool per geom: does it belong to the robot (arm, gripper or mount)?"""
    names = [model.body(int(b)).name for b in model.geom_bodyid]
    return np.array([n.startswith(ROBOT_PREFIXES) for n in names], dtype=bool)


@dataclass(frozen=True)
class ContactReport:
    """Contacts of one configuration: which pads touch the handle, and what else collides."""

    pads_touching: tuple[bool, bool]
    collisions: tuple[tuple[str, str], ...]

    @property
    def valid(self) -> bool:
        """Both pads on the handle and nothing else touching the robot."""
        return all(self.pads_touching) and not self.collisions


def classify_contacts(
    model: Any,
    data: Any,
    *,
    robot: np.ndarray,
    fingers: np.ndarray,
    pads: tuple[int, int],
    handle: int,
    touch_dist: float = 0.0,
) -> ContactReport:
    """Classify ``data``'s current contacts (call ``mj_forward`` or ``mj_collision`` first).

    Args:
        robot: bool mask of robot geoms (:func:`robot_geom_mask`).
        fingers: bool mask of the finger geoms allowed to touch the handle.
        pads: the two finger-pad geom ids.
        handle: the handle geom id.
        touch_dist: a pad touches when its contact distance is below this (0: penetrating).
    """
    n = data.ncon
    if n == 0:
        return ContactReport((False, False), ())
    g = np.asarray(data.contact.geom[:n])
    dist = np.asarray(data.contact.dist[:n])
    g1, g2 = g[:, 0], g[:, 1]
    with_handle = (g1 == handle) | (g2 == handle)
    other = np.where(g1 == handle, g2, g1)
    allowed = with_handle & fingers[other]
    involves_robot = robot[g1] | robot[g2]
    b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
    parent = model.body_parentid
    adjacent = (parent[b1] == b2) | (parent[b2] == b1)  # MuJoCo's own parent-child filter
    bad = involves_robot & ~allowed & ~adjacent
    touching = tuple(bool(np.any(with_handle & (other == p) & (dist < touch_dist))) for p in pads)
    names = tuple((model.geom(int(a)).name, model.geom(int(b)).name) for a, b in g[bad])
    return ContactReport(touching, names)  # type: ignore[arg-type]
