"""Draw the manipulation objects and the 250 end-effector start poses around each handle.

MuJoCo cannot render headless on this machine (neither EGL nor OSMesa is available), so the
pictures are matplotlib 3-D drawings of the MuJoCo collision geometry (boxes, capsules,
cylinders) at the closed position, the arm of one start state as a chain of joint positions,
and, per start state, the grip site (dot, coloured by grasp) with its approach axis (line).

    .venv/bin/python scripts/draw_manipulation.py   # -> docs/img/manipulation_<task>.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from gym_options.domains.manipulation import TASKS, DoorEnv, LeverEnv, SlideEnv  # noqa: E402

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"
ENVS = {"door": DoorEnv, "lever": LeverEnv, "slide": SlideEnv}
PREFIX = {"door": "Door_", "lever": "Lever_", "slide": "Slide_"}


def _box_faces(pos: np.ndarray, mat: np.ndarray, size: np.ndarray) -> list[np.ndarray]:
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
    v = pos + c @ mat.T
    idx = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [v[list(f)] for f in idx]


def _tube_faces(pos: np.ndarray, mat: np.ndarray, r: float, h: float, n: int = 16) -> list:
    th = np.linspace(0, 2 * np.pi, n + 1)
    ring = np.stack((r * np.cos(th), r * np.sin(th)), 1)
    faces = []
    for k in range(n):
        quad = np.array([[*ring[k], -h], [*ring[k + 1], -h], [*ring[k + 1], h], [*ring[k], h]])
        faces.append(pos + quad @ mat.T)
    for z in (-h, h):
        faces.append(pos + np.column_stack((ring, np.full(n + 1, z))) @ mat.T)
    return faces


def _geom_faces(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> list:
    pos, mat, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
    t = m.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return _box_faces(pos, mat, size)
    if t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        return _tube_faces(pos, mat, size[0], size[1])
    return []


def draw(name: str, out: Path) -> None:
    env = ENVS[name]()
    rs = env.sim_env
    m, d = rs.sim.model._model, rs.sim.data._data
    data = env.start_state_data
    eef_pos, eef_z, chains = [], [], []
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"robot0_link{i}") for i in range(8)]
    for i, snap in enumerate(env.start_states):
        env.set_state(snap)
        eef_pos.append(d.site_xpos[env._eef_site].copy())
        eef_z.append(d.site_xmat[env._eef_site].reshape(3, 3)[:, 2].copy())
        if i in (0, 125):
            chains.append(np.vstack([d.xpos[b] for b in bodies] + [eef_pos[-1]]))
    eef_pos, eef_z = np.array(eef_pos), np.array(eef_z)
    handle_id = rs.handle_geom_id
    geoms = [g for g in range(m.ngeom) if m.geom(g).name.startswith(PREFIX[name])]
    hc = d.geom_xpos[handle_id]
    near = [g for g in geoms if np.linalg.norm(d.geom_xpos[g] - hc) < 0.12 or g == handle_id]
    fig = plt.figure(figsize=(12, 5.5))
    colours = plt.cm.tab20(data["grasp_index"] % 20 / 19.0)
    for k, (title, zoom) in enumerate(
        (
            ("scene: object and two start states", False),
            ("250 start poses: hand origin (dot) to grip site (line end)", True),
        )
    ):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        for g in geoms if not zoom else [g for g in geoms if g in near]:
            faces = _geom_faces(m, d, g)
            col = (0.85, 0.6, 0.2, 0.55) if g == handle_id else (0.45, 0.5, 0.6, 0.25)
            ax.add_collection3d(Poly3DCollection(faces, facecolor=col, edgecolor=(0, 0, 0, 0.1)))
        if zoom:
            wrist = eef_pos - 0.1 * eef_z  # the hand's origin, 10 cm behind the grip site
            ax.scatter(*wrist.T, c=colours, s=8, depthshade=False)
            for p, q, c in zip(wrist, eef_pos, colours):
                ax.plot(*np.stack((p, q)).T, color=c, lw=0.6)
            centre = hc
            half = 0.13
        else:
            for c, chain in zip(("tab:blue", "tab:red"), chains):
                ax.plot(*chain.T, "-o", color=c, ms=3, lw=2)
            ax.scatter(*eef_pos.T, c=colours, s=3, depthshade=False)
            centre = np.array([-0.2, -0.1 if name != "door" else -0.15, 1.0])
            half = 0.45
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.view_init(elev=25, azim=-150 if name == "door" else -135)
        ax.set_title(title, fontsize=10)
    spec = TASKS[name]
    fig.suptitle(
        f"InitSet-{name.capitalize()}: option '{spec.option}', goal {env.joint_goal} {spec.unit}; "
        f"{len(env.start_states)} start states = {len(data['grasp_pos'])} grasps x 5 IK solutions "
        "(colour = grasp)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    env.close()
    print(f"wrote {out}")


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", choices=[*TASKS, "all"], default="all")
    p.add_argument("--out-dir", type=Path, default=IMG)
    args = p.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for name in TASKS if args.task == "all" else [args.task]:
        draw(name, args.out_dir / f"manipulation_{name}.png")


if __name__ == "__main__":
    main()
