"""InitSet-AntMediumMaze: gymnasium-robotics' medium AntMaze in the paper's (D4RL's) frame.

Description:
    The Ant quadruped in gymnasium-robotics' ``AntMaze_Medium-v5`` maze (the same MuJoCo model,
    maze and physics: 8x8 cells of 4 m, 26 of them open, 20 Hz control). Positions are reported
    in the paper's frame, the one D4RL used (paper Appendix A, Fig. 7): the start region is a
    small square around (0, 0) (bottom left, cell row 1, column 1) and the goal a small square
    around (20, 20) (top right, cell row 6, column 6). :func:`to_paper_frame` /
    :func:`from_paper_frame` map gymnasium-robotics' centred frame to and from it:
    ``x_paper = x + 10``, ``y_paper = 10 - y`` (a mirror image: MuJoCo's y axis points the other
    way). In the paper frame an open cell ``(row i, column j)`` of ``MEDIUM_MAZE`` is centred
    at ``(4 (j - 1), 4 (i - 1))``.

Action Space:
    ``Box(-1, 1, (8,), float32)``: the Ant's hip and ankle torques (gymnasium's Ant-v5).

Observation:
    ``Box(low, high, (29,), float32)``: the full ant state, ``qpos`` (15) then ``qvel`` (14),
    with the torso's x, y position (entries 0-1) and x, y velocity (entries 15-16) in the paper
    frame; orientation, joint angles and angular velocities are MuJoCo's. So
    ``observation[:2] == achieved_goal``. ``include_cfrc_ext_in_observation=True`` appends
    gymnasium's 78 clipped contact forces (107 entries). Bounds: x, y within the maze extent
    [-6, 26], the quaternion within [-1, 1], contact forces within their clip range (1) and
    every other entry within +-1e4 (a finite stand-in for "unbounded").

Goals:
    The torso's (x, y) in the paper frame; ``goal_space`` = ``Box(-6, 26, (2,))``, the maze's
    extent. A state satisfies goal g when ``||xy(s) - g||_2 < 0.5`` (:data:`GOAL_TOLERANCE`).

Options:
    ``reach_goal`` (the task, H = ``horizon`` = 1000): its goal is the episode's task goal, drawn
    uniformly from :data:`GOAL_REGION` (half-width 0.25 around (20, 20)) at every reset, so the
    option-execution view's success and the task reward below agree. Options added at run time
    with ``add_option`` bring their own goal sampler and termination.

Start states:
    Training (default): a uniformly drawn open cell, then a uniform offset of up to 1 m in x and
    y from its centre (gymnasium-robotics' own reset noise, 0.25 cell), the ant standing still in
    its default pose. Evaluation (``eval_mode=True``): uniform in :data:`START_REGION`
    (half-width 0.25 around (0, 0)). ``reset(options={"xy": (x, y)})``, :meth:`reset_to_xy`
    or :meth:`snapshot_at` start at any open point; points where the torso (radius 0.25) would
    overlap a wall are refused.

    S0 (``start_states``) = the 26 open-cell centres in training mode; empty in eval mode, so
    the option views leave the start to the domain (the start region).

Rewards:
    The paper's task reward: -1.0 for every transition that does not reach the task goal, 0.0
    on the one that does. ``gym.make`` returns the option-execution view, which reports it as
    ``info["task_reward"]``; build the view with ``reward_type="negative"`` to train on -1/0
    with HER (its ``compute_reward`` then relabels with the same convention).

Termination:
    ``terminated`` on reaching the task goal; ``truncated`` after ``max_episode_steps`` (1000).
    The Ant's own "unhealthy" termination is not used (as in gymnasium-robotics and D4RL).

Registered Configurations:
    ``InitSet-AntMediumMaze-v0`` (training starts), ``InitSet-AntMediumMaze-Eval-v0``
    (``eval_mode=True``); both return the :class:`~gym_options.wrappers.OptionExecution` view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain
from gym_options.errors import require, suggest
from gym_options.options import Option
from gym_options.rendering import (
    MujocoFrameRenderer,
    View,
    check_render_mode,
    maze_views,
    upright,
)
from gym_options.snapshots.base import Snapshot
from gym_options.snapshots.mujoco import MujocoBackend, MujocoState

__all__ = [
    "AntMediumMazeEnv",
    "SquareRegion",
    "to_paper_frame",
    "from_paper_frame",
    "MEDIUM_MAZE",
    "OPEN_CELLS",
    "START_REGION",
    "GOAL_REGION",
    "GOAL_TOLERANCE",
    "TORSO_RADIUS",
    "cell_centre",
    "wall_overlap",
]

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
CELL = 4.0  # gymnasium-robotics' maze_size_scaling for AntMaze
#: paper = (x + OFFSET, OFFSET - y): cell (1, 1), centred at (-10, 10) in MuJoCo, becomes (0, 0).
OFFSET = 10.0
#: the maze's extent in the paper frame (outer walls included), both axes.
EXTENT = (-CELL * 1.5, CELL * 6.5)
GOAL_TOLERANCE = 0.5
#: metres the top view shows across its height (the 32 m maze plus a margin).
TOP_VIEW_SPAN = 33.0
#: radius of the Ant's torso sphere; a start must keep it clear of the walls.
TORSO_RADIUS = 0.25
#: training starts: up to this far (x and y) from an open cell's centre.
TRAIN_START_NOISE = 1.0
NQ = 15  # qpos entries of the Ant (free joint 7 + 8 hinges); qvel has NQ - 1
#: finite stand-in bound for the unbounded observation entries (height, joint angles and speeds:
#: a physical Ant state stays far inside; Gymnasium's checker refuses infinite bounds).
OBS_BOUND = 1e4


def to_paper_frame(xy: np.ndarray) -> np.ndarray:
    """Map gymnasium-robotics (MuJoCo) x, y to the paper's frame; vectorised over leading axes.

    Examples:
        >>> to_paper_frame([[-10.0, 10.0], [10.0, -10.0]])  # the start and goal cell centres
        array([[ 0.,  0.],
               [20., 20.]])
    """
    p = _xy_array(xy, "to_paper_frame")
    return np.stack([p[..., 0] + OFFSET, OFFSET - p[..., 1]], axis=-1)


def from_paper_frame(xy: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_paper_frame`: paper-frame x, y to gymnasium-robotics' frame."""
    p = _xy_array(xy, "from_paper_frame")
    return np.stack([p[..., 0] - OFFSET, OFFSET - p[..., 1]], axis=-1)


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

_WALLS = np.array(
    [(i, j) for i, row in enumerate(MEDIUM_MAZE) for j, c in enumerate(row) if c == 1]
)
_WALL_LO = np.stack([CELL * (_WALLS[:, 1] - 1.5), CELL * (_WALLS[:, 0] - 1.5)], axis=-1)
_WALL_HI = _WALL_LO + CELL
_RESET_KEYS = ("start_state", "xy")


def wall_overlap(xy: np.ndarray, radius: float = TORSO_RADIUS) -> np.ndarray:
    """True where a disc of ``radius`` around paper-frame ``xy`` touches a wall or leaves the maze.

    ``radius=0`` tests the point itself (strictly inside a wall block). Vectorised.
    """
    p = _xy_array(xy, "wall_overlap")[..., None, :]
    if radius > 0:
        gap = np.maximum(np.maximum(_WALL_LO - p, p - _WALL_HI), 0.0)
        hit = np.hypot(gap[..., 0], gap[..., 1]) < radius
    else:
        hit = np.all((p > _WALL_LO) & (p < _WALL_HI), axis=-1)
    outside = np.any((p[..., 0, :] < EXTENT[0]) | (p[..., 0, :] > EXTENT[1]), axis=-1)
    return np.any(hit, axis=-1) | outside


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


def _check_xy(xy: Any, radius: float) -> np.ndarray:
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
        torso = f"the ant's torso (radius {radius:g}) overlaps" if radius > 0 else "in"
        raise ValueError(
            f"xy=({x:g}, {y:g}) (paper frame) is inside a wall: {torso} wall cell "
            f"(row {i}, column {j}) of the maze; choose a point in an open cell "
            "(env.unwrapped.cell_centres lists their centres)"
        )
    return np.array([x, y])


class AntMediumMazeEnv(gym.Env, OptionsDomain):
    """gymnasium-robotics' medium AntMaze in the paper's frame (see the module docstring).

    Args:
        eval_mode: start every episode in :data:`START_REGION` (around (0, 0)) instead of a
            uniformly drawn open location; S0 is then empty.
        horizon: H of the ``reach_goal`` option (the option-execution view truncates there).
        max_episode_steps: the domain truncates its own episodes after this many steps.
        include_cfrc_ext_in_observation: append gymnasium's Ant contact forces (78 entries).
        render_mode: None or ``"rgb_array"`` (offscreen MuJoCo; see :mod:`gym_options.rendering`).
        width, height: rendered frame size.
        camera_name: ``"top"`` (the whole maze from above) or ``"follow"`` (tracks the torso).

    Examples:
        >>> import gymnasium as gym, gym_options
        >>> env = gym.make("InitSet-AntMediumMaze-v0")
        >>> obs, info = env.reset(seed=0, options={"option": "reach_goal"})
        >>> obs["observation"].shape, env.unwrapped.option_names, len(env.unwrapped.start_states)
        ((29,), ['reach_goal'], 26)
        >>> bool(env.unwrapped.options[0].info["region"].contains(obs["desired_goal"]))
        True
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    #: ``camera_name`` choices: the whole maze from above (orthographic, paper frame upright:
    #: x to the right, y up) and a perspective camera following the torso.
    RENDER_VIEWS = ("top", "follow")

    def __init__(
        self,
        *,
        eval_mode: bool = False,
        horizon: int = 1000,
        max_episode_steps: int = 1000,
        include_cfrc_ext_in_observation: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str = "top",
    ) -> None:
        check_render_mode(render_mode, self.metadata)
        if camera_name not in self.RENDER_VIEWS:
            raise ValueError(
                f"Unknown camera_name {camera_name!r}; choose from {list(self.RENDER_VIEWS)}."
                f"{suggest(camera_name, self.RENDER_VIEWS)}"
            )
        for name, flag in (
            ("eval_mode", eval_mode),
            ("include_cfrc_ext_in_observation", include_cfrc_ext_in_observation),
        ):
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {flag!r}")
        for name, n in (("horizon", horizon), ("max_episode_steps", max_episode_steps)):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise ValueError(f"{name} must be a positive int, got {n!r}")
        ant_maze = require("gymnasium_robotics.envs.maze.ant_maze_v5", "robotics")
        maps = require("gymnasium_robotics.envs.maze.maps", "robotics")
        mujoco = require("mujoco", "robotics")
        self.eval_mode = bool(eval_mode)
        self.max_episode_steps = int(max_episode_steps)
        self.include_cfrc_ext_in_observation = bool(include_cfrc_ext_in_observation)
        #: the gymnasium-robotics env (its maze, XML and MuJoCo model); we drive its Ant directly.
        self.maze_env = ant_maze.AntMazeEnv(
            maze_map=[list(r) for r in maps.MEDIUM_MAZE],
            continuing_task=True,
            include_cfrc_ext_in_observation=self.include_cfrc_ext_in_observation,
        )
        self.ant = self.maze_env.ant_env
        self.backend = MujocoBackend()
        self.snapshot_domain = "InitSet-AntMediumMaze"
        self.action_space = self.ant.action_space
        n_obs = self.ant.observation_space.shape[0]
        high = np.full(n_obs, OBS_BOUND, dtype=np.float32)
        high[3:7] = 1.0  # the torso's unit quaternion
        high[NQ + NQ - 1 :] = max(abs(r) for r in self.ant._contact_force_range)
        low = -high
        low[:2], high[:2] = EXTENT
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.goal_space = spaces.Box(EXTENT[0], EXTENT[1], (2,), np.float32)
        # the standing pose at rest (what gymnasium's Ant reset gives with zero noise)
        mujoco.mj_resetData(self.ant.model, self.ant.data)
        self.ant.set_state(self.ant.init_qpos, np.zeros(self.ant.model.nv))
        self._rest: MujocoState = self.backend.capture(self.ant)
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
                self.ant.model, self.ant.data, self._views(), width=width, height=height
            )

    # -- options-domain contract -------------------------------------------------------------
    @property
    def xy(self) -> np.ndarray:
        """The torso's (x, y) in the paper frame (float64)."""
        return to_paper_frame(self.ant.data.qpos[:2])

    def achieved_goal(self) -> np.ndarray:
        q = self.ant.data.qpos
        return np.array((q[0] + OFFSET, OFFSET - q[1]), dtype=np.float32)  # == xy, as float32

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        d = np.asarray(achieved, dtype=np.float32) - np.asarray(desired, dtype=np.float32)
        return np.linalg.norm(d, axis=-1) < GOAL_TOLERANCE

    def _task_goal_sampler(self, rng: np.random.Generator) -> np.ndarray:
        """``reach_goal``'s goal: the task goal drawn at the last reset (from GOAL_REGION)."""
        return self.task_goal.copy()

    def _capture(self) -> MujocoState:
        return self.backend.capture(self.ant)

    def _restore(self, state: MujocoState) -> None:
        if not isinstance(state, MujocoState):
            raise TypeError(f"expected a MujocoState, got {type(state).__name__}: {state!r}")
        q = state.qpos
        _check_xy((float(q[0]) + OFFSET, OFFSET - float(q[1])), radius=0.0)
        self.backend.restore(self.ant, state)

    def snapshot_at(self, xy: Any, *, label: str | None = None) -> Snapshot:
        """A start state with the ant standing still at paper-frame ``xy`` (default pose).

        Raises:
            ValueError: ``xy`` is not a finite pair, lies outside the maze, or the torso there
                would overlap a wall.
        """
        p = _check_xy(xy, radius=TORSO_RADIUS)
        qpos = self._rest.qpos.copy()
        qpos[0], qpos[1] = p[0] - OFFSET, OFFSET - p[1]  # from_paper_frame
        state = self._rest.replace(qpos=qpos)
        return Snapshot(self.snapshot_domain, state, label=label or f"({p[0]:g}, {p[1]:g})")

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = [k for k in options if k not in _RESET_KEYS]
        if unknown:
            raise ValueError(
                f"Unknown reset option {unknown[0]!r}; supported: {list(_RESET_KEYS)}."
                f"{suggest(unknown[0], _RESET_KEYS)}"
            )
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
        if self.renderer is not None:  # show the task goal: gymnasium-robotics' target sphere
            site = self.maze_env.target_site_id  # (before the restore, which runs forward())
            self.ant.model.site_pos[site, :2] = from_paper_frame(self.task_goal)
        self._restore(snap.state)
        self._t = 0
        return self._observe(), {"start_state": idx, "task_goal": self.task_goal.copy()}

    def reset_to_xy(self, xy: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """``reset(options={"xy": xy})``: start standing still at paper-frame ``xy``."""
        return self.reset(options={"xy": xy})

    def _sample_start(self, rng: np.random.Generator) -> np.ndarray:
        if self.eval_mode:
            return START_REGION.sample(rng)
        centre = self.cell_centres[int(rng.integers(len(self.cell_centres)))]
        return centre + rng.uniform(-TRAIN_START_NOISE, TRAIN_START_NOISE, 2)

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        self.ant.do_simulation(a, self.ant.frame_skip)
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

    def observation(self) -> np.ndarray:
        return self._observe()

    def _observe(self) -> np.ndarray:
        o = self.ant._get_obs()  # qpos, qvel (+ contact forces), MuJoCo frame, float64
        o[0], o[1] = o[0] + OFFSET, OFFSET - o[1]
        o[NQ + 1] = -o[NQ + 1]  # y velocity
        return o.astype(np.float32)

    # -- rendering -------------------------------------------------------------------------
    def _views(self) -> dict[str, View]:
        return maze_views(self.ant.model, "torso", span=TOP_VIEW_SPAN, follow_distance=9.0)

    def top_view_pixels(self, xy: Any) -> np.ndarray:
        """Paper-frame points -> (column, row) pixel coordinates in the ``"top"`` view's frames.

        The top view is orthographic and centred on the maze, so the map is affine; points on
        the floor land exactly there (walls, 1 m tall here, too: no perspective).
        """
        if self.renderer is None:
            raise ValueError('top_view_pixels needs an env made with render_mode="rgb_array"')
        p = _xy_array(xy, "top_view_pixels")
        w, h = self.renderer.width, self.renderer.height
        scale = h / TOP_VIEW_SPAN  # pixels per metre (the view's fovy spans the height)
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
