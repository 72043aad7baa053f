"""The medium maze in the paper's frame, and the env that the maze domains built on it share.

The geometry (:data:`MEDIUM_MAZE`, its open cells, the start and goal regions, the wall test)
is that of :mod:`gym_options.domains.ant_maze`, which re-exports it, and of
:mod:`gym_options.domains.point_maze`, which scales its 1 m cells to the same frame.
:class:`MediumMazeEnv` holds what :class:`~gym_options.domains.ant_maze.AntMediumMazeEnv` and
:class:`~gym_options.domains.point_maze.PointMediumMazeEnv` do alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain
from gym_options.errors import reject_unknown
from gym_options.options import Option
from gym_options.rendering import (
    MujocoFrameRenderer,
    View,
    check_camera_name,
    check_render_mode,
    maze_views,
    upright,
)
from gym_options.snapshots.base import Snapshot
from gym_options.snapshots.mujoco import MujocoBackend, MujocoState

__all__ = ["MediumMazeEnv"]

#: gymnasium_robotics.envs.maze.maps.MEDIUM_MAZE (1 = wall), copied so plots need no simulator.
MEDIUM_MAZE: tuple[tuple[int, ...], ...] = (
    (1, 1, 1, 1, 1, 1, 1, 1),
    (1, 0, 0, 1, 1, 0, 0, 1),
    (1, 0, 0, 1, 0, 0, 0, 1),
    (1, 1, 0, 0, 0, 1, 1, 1),
    (1, 0, 0, 1, 0, 0, 0, 1),
    (1, 0, 1, 0, 0, 1, 0, 1),
    (1, 0, 0, 0, 1, 0, 0, 1),
    (1, 1, 1, 1, 1, 1, 1, 1),
)
#: open cells (row i, column j), row-major.
OPEN_CELLS: tuple[tuple[int, int], ...] = tuple(
    (i, j) for i, row in enumerate(MEDIUM_MAZE) for j, c in enumerate(row) if c == 0
)
CELL = 4.0  # a cell's side in the paper frame (gymnasium-robotics' maze_size_scaling for AntMaze)
#: the maze's extent in the paper frame (outer walls included), both axes.
EXTENT = (-CELL * 1.5, CELL * 6.5)
GOAL_TOLERANCE = 0.5
#: training starts: up to this far (x and y) from an open cell's centre.
TRAIN_START_NOISE = 1.0
_RESET_KEYS = ("start_state", "xy")


def _xy_array(xy: Any, who: str) -> np.ndarray:
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise ValueError(
            f"{who} expects points with a last axis of size 2 (x, y), got shape {p.shape}"
        )
    return p


def cell_centre(cell: tuple[int, int]) -> np.ndarray:
    """Paper-frame centre of maze cell ``(row i, column j)``: ``(4 (j - 1), 4 (i - 1))``."""
    i, j = cell
    return np.array([CELL * (j - 1), CELL * (i - 1)], dtype=np.float64)


@dataclass(frozen=True)
class SquareRegion:
    """An axis-aligned square ``centre +- half_width`` in the paper frame."""

    centre: tuple[float, float]
    half_width: float

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return np.asarray(self.centre) + rng.uniform(-self.half_width, self.half_width, 2)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        d = np.abs(np.asarray(xy, dtype=np.float64) - np.asarray(self.centre))
        return np.all(d <= self.half_width, axis=-1)


#: evaluation starts (paper: "a small region around (0, 0)").
START_REGION = SquareRegion((0.0, 0.0), 0.25)
#: the task goal is drawn here at each reset (paper: "a small region around (20, 20)").
GOAL_REGION = SquareRegion((20.0, 20.0), 0.25)


def _wall_hit(x: float, y: float, radius: float) -> tuple[int, int] | None:
    """The wall cell a disc of ``radius`` at paper-frame (x, y) overlaps (None: clear); scalar."""
    ci, cj = math.floor((y + 1.5 * CELL) / CELL), math.floor((x + 1.5 * CELL) / CELL)
    best, best_gap = None, math.inf
    for i in (ci - 1, ci, ci + 1):
        for j in (cj - 1, cj, cj + 1):
            if not (0 <= i < len(MEDIUM_MAZE) and 0 <= j < len(MEDIUM_MAZE[0])):
                continue
            if not MEDIUM_MAZE[i][j]:
                continue
            x0, y0 = CELL * (j - 1.5), CELL * (i - 1.5)
            if radius > 0:
                gx = max(x0 - x, 0.0, x - x0 - CELL)
                gy = max(y0 - y, 0.0, y - y0 - CELL)
                gap = math.hypot(gx, gy)
                hit = gap < radius
            else:
                gap, hit = 0.0, x0 < x < x0 + CELL and y0 < y < y0 + CELL
            if hit and gap < best_gap:
                best, best_gap = (i, j), gap
    return best


def _check_xy(xy: Any, radius: float, body: str) -> np.ndarray:
    """``xy`` as a float pair, refused unless it lies in the maze with ``body`` (of ``radius``,
    paper units; 0: the point itself) clear of the walls."""
    x = y = math.nan
    if isinstance(xy, (tuple, list, np.ndarray)) and np.shape(xy) == (2,):
        try:
            x, y = float(xy[0]), float(xy[1])
        except (TypeError, ValueError):
            pass
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"xy must be a finite (x, y) pair in the paper frame, got {xy!r}")
    lo, hi = EXTENT
    if not (lo <= x <= hi and lo <= y <= hi):
        raise ValueError(
            f"xy=({x:g}, {y:g}) (paper frame) is outside the maze: x and y must lie in "
            f"[{lo:g}, {hi:g}] (open space is within [-2, 22])"
        )
    cell = _wall_hit(x, y, radius)
    if cell is not None:
        i, j = cell
        where = f"{body} (radius {radius:g}) overlaps" if radius > 0 else "in"
        raise ValueError(
            f"xy=({x:g}, {y:g}) (paper frame) is inside a wall: {where} wall cell "
            f"(row {i}, column {j}) of the maze; choose a point in an open cell "
            "(env.unwrapped.cell_centres lists their centres)"
        )
    return np.array([x, y])


class MediumMazeEnv(gym.Env, OptionsDomain):
    """What the medium-maze domains share: the Ant's (:class:`AntMediumMazeEnv`) and the point
    mass's (:class:`~gym_options.domains.point_maze.PointMediumMazeEnv`).

    Both report the same maze in the paper frame, with the same task (``reach_goal``, the goal
    drawn from :data:`GOAL_REGION` at every reset), S0 (the open-cell centres; none in eval
    mode), start sampling, reset options, -1/0 reward and rendering (``"top"``, ``"follow"``).
    A subclass checks its arguments with :meth:`_init_arguments`, builds its gymnasium-robotics
    env and spaces, puts the body at rest, then calls :meth:`_init_maze`; it supplies ``xy``,
    ``_observe``, ``_simulate`` and ``_qpos_at``.
    """

    RENDER_VIEWS = ("top", "follow")
    #: the moving body: its MuJoCo name (the follow camera tracks it), its radius in paper units
    #: (a start must keep it clear of the walls) and what errors call it.
    _body: str
    _body_radius: float
    _body_description: str
    #: metres the top view shows across its height, paper units per metre and the follow
    #: camera's distance (metres).
    _top_view_span: float
    _paper_units_per_metre: float = 1.0
    _follow_distance: float

    snapshot_domain: str
    maze_env: Any

    def _init_arguments(
        self,
        eval_mode: bool,
        horizon: int,
        max_episode_steps: int,
        render_mode: str | None,
        camera_name: str,
        **flags: Any,
    ) -> None:
        """Check the shared arguments and the subclass's other bool ``flags``."""
        check_render_mode(render_mode, self.metadata)
        check_camera_name(camera_name, self.RENDER_VIEWS)
        for name, flag in {"eval_mode": eval_mode, **flags}.items():
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {flag!r}")
        for name, n in (("horizon", horizon), ("max_episode_steps", max_episode_steps)):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise ValueError(f"{name} must be a positive int, got {n!r}")
        self.eval_mode = bool(eval_mode)
        self.max_episode_steps = int(max_episode_steps)

    def _init_maze(
        self,
        sim: Any,
        horizon: int,
        render_mode: str | None,
        camera_name: str,
        width: int,
        height: int,
    ) -> None:
        """The rest of ``__init__``, once ``sim`` (the MuJoCo env moving the body) is built and
        holds the body at rest (captured as ``_rest``, the pose of every start state)."""
        self._sim = sim
        self.backend = MujocoBackend()
        self._rest: MujocoState = self.backend.capture(sim)
        self.goal_space = spaces.Box(EXTENT[0], EXTENT[1], (2,), np.float32)
        self.task_goal = GOAL_REGION.sample(np.random.default_rng(0)).astype(np.float32)
        self.options = [
            Option(
                "reach_goal",
                goal=self._task_goal_sampler,
                horizon=horizon,
                info={"region": GOAL_REGION},
            )
        ]
        self.cell_centres = np.array([cell_centre(c) for c in OPEN_CELLS])
        self.start_states = (
            []
            if self.eval_mode
            else [
                self.snapshot_at(c, label=f"cell {cell} centre ({c[0]:g}, {c[1]:g})")
                for cell, c in zip(OPEN_CELLS, self.cell_centres)
            ]
        )
        self._t = 0
        self.render_mode, self.camera_name = render_mode, camera_name
        self.renderer: MujocoFrameRenderer | None = None
        if render_mode == "rgb_array":  # built only when asked: a plain env never touches GL
            self.renderer = MujocoFrameRenderer(
                sim.model, sim.data, self._views(), width=width, height=height
            )

    # -- options-domain contract -------------------------------------------------------------
    @property
    def xy(self) -> np.ndarray:
        """The body's (x, y) in the paper frame (float64)."""
        raise NotImplementedError

    def achieved_goal(self) -> np.ndarray:
        return self.xy.astype(np.float32)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        d = np.asarray(achieved, dtype=np.float32) - np.asarray(desired, dtype=np.float32)
        return np.linalg.norm(d, axis=-1) < GOAL_TOLERANCE

    def observation(self) -> np.ndarray:
        return self._observe()

    def _task_goal_sampler(self, rng: np.random.Generator) -> np.ndarray:
        """``reach_goal``'s goal: the task goal drawn at the last reset (from GOAL_REGION)."""
        return self.task_goal.copy()

    def _capture(self) -> MujocoState:
        return self.backend.capture(self._sim)

    def _restore(self, state: MujocoState) -> None:
        if not isinstance(state, MujocoState):
            raise TypeError(f"expected a MujocoState, got {type(state).__name__}: {state!r}")
        self.backend.restore(self._sim, state)

    def snapshot_at(self, xy: Any, *, label: str | None = None) -> Snapshot:
        """A start state with the body at rest at paper-frame ``xy`` (the ant in its default pose).

        Raises:
            ValueError: ``xy`` is not a finite pair, lies outside the maze, or the body there
                (the ant's torso, the ball) would overlap a wall.
        """
        p = _check_xy(xy, self._body_radius, self._body_description)
        state = self._rest.replace(qpos=self._qpos_at(p))
        return Snapshot(self.snapshot_domain, state, label=label or f"({p[0]:g}, {p[1]:g})")

    def _qpos_at(self, p: np.ndarray) -> np.ndarray:
        """The rest state's ``qpos`` with the body moved to paper-frame ``p``."""
        raise NotImplementedError

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        reject_unknown(options, _RESET_KEYS, "reset option")
        xy, start = options.get("xy"), options.get("start_state")
        if xy is not None and start is not None:
            raise ValueError("reset options 'xy' and 'start_state' are exclusive; pass one of them")
        rng = self.np_random
        if xy is not None:
            snap, idx = self.snapshot_at(xy), -1
        elif start is not None:
            snap, idx = self._parse_reset_options({"start_state": start}, rng)
        else:
            snap, idx = self.snapshot_at(self._sample_start(rng)), -1
        self.task_goal = GOAL_REGION.sample(rng).astype(np.float32)
        if self.renderer is not None:  # (before the restore, which runs forward())
            self._show_task_goal()
        self._restore(snap.state)
        self._t = 0
        return self._observe(), {"start_state": idx, "task_goal": self.task_goal.copy()}

    def _show_task_goal(self) -> None:
        """Draw ``task_goal`` in the rendered frames (nothing by default)."""

    def _sample_start(self, rng: np.random.Generator) -> np.ndarray:
        if self.eval_mode:
            return START_REGION.sample(rng)
        centre = self.cell_centres[int(rng.integers(len(self.cell_centres)))]
        return centre + rng.uniform(-TRAIN_START_NOISE, TRAIN_START_NOISE, 2)

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        self._simulate(a)
        self._t += 1
        success = bool(self.goal_reached(self.achieved_goal(), self.task_goal))
        truncated = not success and self._t >= self.max_episode_steps
        return (
            self._observe(),
            0.0 if success else -1.0,
            success,
            truncated,
            {"task_success": success},
        )

    def _simulate(self, action: np.ndarray) -> None:
        """Advance the simulation by one control step under ``action``."""
        raise NotImplementedError

    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    # -- rendering -------------------------------------------------------------------------
    def _views(self) -> dict[str, View]:
        return maze_views(
            self._sim.model,
            self._body,
            span=self._top_view_span,
            follow_distance=self._follow_distance,
        )

    def top_view_pixels(self, xy: Any) -> np.ndarray:
        """Paper-frame points -> (column, row) pixel coordinates in the ``"top"`` view's frames.

        The top view is orthographic and centred on the maze, so the map is affine; points on
        the floor land exactly there (walls too: no perspective).
        """
        if self.renderer is None:
            raise ValueError('top_view_pixels needs an env made with render_mode="rgb_array"')
        p = _xy_array(xy, "top_view_pixels")
        w, h = self.renderer.width, self.renderer.height
        # pixels per paper unit (the view's fovy spans the height)
        scale = h / (self._top_view_span * self._paper_units_per_metre)
        centre = (EXTENT[0] + EXTENT[1]) / 2
        col = w / 2 + (p[..., 0] - centre) * scale
        row = h / 2 - (p[..., 1] - centre) * scale
        return np.stack([col, row], axis=-1)

    def render(self) -> np.ndarray | None:
        if self.renderer is None:
            return None
        return self.render_view(self.camera_name)

    def render_view(self, view: str) -> np.ndarray:
        """A frame from ``view`` (one of :data:`RENDER_VIEWS`), whatever ``camera_name`` is."""
        if self.renderer is None:
            raise ValueError('render_view needs an env made with render_mode="rgb_array"')
        return upright(self.renderer.render(view), view)

    def close(self) -> None:
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None
        self.maze_env.close()
