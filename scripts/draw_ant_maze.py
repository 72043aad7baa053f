"""Draw InitSet-AntMediumMaze in the paper's frame: walls, S0, start and goal regions, starts.

Writes ``docs/img/ant_maze.png``. The training starts are the positions of real (seeded) resets
of the domain, so the picture shows what the env does, not what it is meant to do.

    .venv/bin/python scripts/draw_ant_maze.py [--n-starts 600] [--seed 0] [--out PATH]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches as mpatches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gym_options.domains.ant_maze import (  # noqa: E402
    CELL,
    GOAL_REGION,
    GOAL_TOLERANCE,
    MEDIUM_MAZE,
    START_REGION,
    AntMediumMazeEnv,
    cell_centre,
    to_paper_frame,
)

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-starts", type=int, default=600, help="training resets to plot")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=ROOT / "docs/img/ant_maze.png")
    args = p.parse_args()

    train, ev = AntMediumMazeEnv(), AntMediumMazeEnv(eval_mode=True)
    train.reset(seed=args.seed)
    ev.reset(seed=args.seed)
    starts = np.array([train.reset()[0][:2] for _ in range(args.n_starts)])
    eval_starts = np.array([ev.reset()[0][:2] for _ in range(100)])
    goals = np.array([ev.reset()[1]["task_goal"] for _ in range(100)])
    s0 = to_paper_frame(np.array([s.state.qpos[:2] for s in train.start_states]))

    fig, ax = plt.subplots(figsize=(7.2, 7.2))
    for i, row in enumerate(MEDIUM_MAZE):
        for j, wall in enumerate(row):
            x0, y0 = cell_centre((i, j)) - CELL / 2
            ax.add_patch(
                mpatches.Rectangle(
                    (x0, y0),
                    CELL,
                    CELL,
                    facecolor="#555555" if wall else "#f4f1ea",
                    edgecolor="#999999",
                    linewidth=0.5,
                )
            )
            ax.text(
                x0 + 0.15, y0 + 0.15, f"{i},{j}", fontsize=6, color="#bbbbbb" if wall else "#999999"
            )
    ax.scatter(
        *starts.T, s=4, c="tab:blue", alpha=0.6, label=f"training starts ({args.n_starts} resets)"
    )
    ax.scatter(*s0.T, s=40, marker="x", c="black", label=f"S0: open-cell centres ({len(s0)})")
    ax.scatter(*eval_starts.T, s=4, c="tab:green", label="evaluation starts (100 resets)")
    ax.scatter(*goals.T, s=4, c="tab:red", label="task goals (100 resets)")
    for region, colour, name in [
        (START_REGION, "tab:green", "start"),
        (GOAL_REGION, "tab:red", "goal"),
    ]:
        c, h = np.asarray(region.centre), region.half_width
        ax.add_patch(
            mpatches.Rectangle(c - h, 2 * h, 2 * h, fill=False, edgecolor=colour, linewidth=1.5)
        )
        ax.annotate(
            f"{name} region\n{tuple(float(v) for v in c)} +- {h:g}",
            c,
            xytext=c + ((3.0, -4.6) if name == "start" else (-9.0, 3.2)),
            fontsize=8,
            color=colour,
            bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": colour},
            arrowprops={"arrowstyle": "->", "color": colour},
        )
    ax.add_patch(
        mpatches.Circle(
            GOAL_REGION.centre,
            GOAL_TOLERANCE,
            fill=False,
            edgecolor="tab:red",
            linestyle="--",
            label="||xy - g|| < 0.5 around (20, 20)",
        )
    )
    ax.set_xlim(-6, 26)
    ax.set_ylim(-6, 26)
    ax.set_aspect("equal")
    ax.set_xticks(range(-4, 25, 4))
    ax.set_yticks(range(-4, 25, 4))
    ax.set_xlabel("x (paper frame) = x_mujoco + 10")
    ax.set_ylabel("y (paper frame) = 10 - y_mujoco")
    ax.set_title("InitSet-AntMediumMaze in the paper's frame (cells labelled row,column)")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.09), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
