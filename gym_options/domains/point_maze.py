"""InitSet-PointMediumMaze: the Ant maze's task with gymnasium-robotics' point mass (a CPU twin).

Description:
    gymnasium-robotics' ``PointMaze_Medium`` point mass (a force-actuated ball of radius 0.1 m
    in 1 m cells) in the same medium maze as :mod:`gym_options.domains.ant_maze`, reported in
    the *same* paper frame: the maze is scaled by 4 so that every open cell ``(row i, column
    j)`` is centred at ``(4 (j - 1), 4 (i - 1))`` exactly as for the Ant, the start region is
    around (0, 0) and the goal region around (20, 20). ``x_paper = 4 x + 10``,
    ``y_paper = 10 - 4 y`` (:func:`point_to_paper_frame`). The point steps about six times
    faster than the Ant, so a skill-chaining experiment fits a CPU budget.

Action Space:
    ``Box(-1, 1, (2,), float32)``: the force on the ball in MuJoCo's x and y (gymnasium's
    PointMaze; note that MuJoCo's y axis is the paper frame's -y).

Observation:
    ``Box(low, high, (4,), float32)``: the ball's x, y (paper frame) and its x, y velocity in
    paper units per second; ``observation[:2] == achieved_goal``.

Goals:
    The ball's (x, y) in the paper frame; ``goal_space`` = ``Box(-6, 26, (2,))``; a state
    satisfies goal g when ``||xy(s) - g||_2 < 0.5`` (:data:`GOAL_TOLERANCE`, the paper's).

Options:
    ``reach_goal`` (the task, H = ``horizon``): its goal is the episode's task goal, drawn
    uniformly from :data:`~gym_options.domains.ant_maze.GOAL_REGION` at every reset.

Start states:
    Training (default): a uniformly drawn open cell plus a uniform offset of up to 1 (paper
    units) in x and y, at rest. Evaluation (``eval_mode=True``): uniform in
    :data:`~gym_options.domains.ant_maze.START_REGION`. ``reset(options={"xy": (x, y)})`` or
    :meth:`PointMediumMazeEnv.snapshot_at` start at any point where the ball (radius
    :data:`BALL_RADIUS` = 0.4 paper units) clears the walls. S0 = the 26 open-cell centres in
    training mode, empty in eval mode.

Rewards:
    -1.0 for every transition that does not reach the task goal, 0.0 on the one that does.

Termination:
    ``terminated`` on reaching the task goal; ``truncated`` after ``max_episode_steps`` (1000).

Registered Configurations:
    ``InitSet-PointMediumMaze-v0`` (training starts), ``InitSet-PointMediumMaze-Eval-v0``
    (``eval_mode=True``); ``gym.make`` returns the option-execution view with the -1/0 reward.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain
from gym_options.domains.ant_maze import (
    EXTENT,
    GOAL_REGION,
    GOAL_TOLERANCE,
    MEDIUM_MAZE,
    OPEN_CELLS,
    START_REGION,
    _wall_hit,
    cell_centre,
)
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
    "PointMediumMazeEnv",
    "point_to_paper_frame",
    "point_from_paper_frame",
    "BALL_RADIUS",
    "SCALE",
]

#: paper units per metre of gymnasium-robotics' point maze (its cells are 1 m, the Ant's 4 m).
SCALE = 4.0
#: the ball (0.1 m) in paper units: a start must keep it clear of the walls.
BALL_RADIUS = 0.1 * SCALE
#: training starts: up to this far (x and y, paper units) from an open cell's centre.
TRAIN_START_NOISE = 1.0
#: finite bound for the velocity entries (gymnasium's PointEnv clips at 5 m/s = 20 per second).
VEL_BOUND = 100.0
_RESET_KEYS = ("start_state", "xy")
#: metres the top view spans: the Ant maze's 33 paper units at this maze's scale.
TOP_VIEW_SPAN = 33.0 / SCALE


def point_to_paper_frame(xy: np.ndarray) -> np.ndarray:
    """gymnasium-robotics PointMaze (x, y) in metres to the paper frame; vectorised.

    Example:
        >>> point_to_paper_frame([[-2.5, 2.5], [2.5, -2.5]])  # start and goal cell centres
        array([[ 0.,  0.],
               [20., 20.]])
    """
    p = np.asarray(xy, dtype=np.float64)
    return np.stack([SCALE * p[..., 0] + 10.0, 10.0 - SCALE * p[..., 1]], axis=-1)


def point_from_paper_frame(xy: np.ndarray) -> np.ndarray:
    """Inverse of :func:`point_to_paper_frame`."""
    p = np.asarray(xy, dtype=np.float64)
    return np.stack([(p[..., 0] - 10.0) / SCALE, (10.0 - p[..., 1]) / SCALE], axis=-1)


def _check_xy(xy: Any) -> np.ndarray:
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
    cell = _wall_hit(x, y, BALL_RADIUS)
    if cell is not None:
        raise ValueError(
            f"xy=({x:g}, {y:g}) (paper frame) is inside a wall: the ball (radius "
            f"{BALL_RADIUS:g}) overlaps wall cell (row {cell[0]}, column {cell[1]}) of the maze; "
            "choose a point in an open cell (env.unwrapped.cell_centres lists their centres)"
        )
    return np.array([x, y])


class PointMediumMazeEnv(gym.Env, OptionsDomain):
    """gymnasium-robotics' medium PointMaze in the Ant maze's paper frame (see the module).

    Args:
        eval_mode: start every episode in the start region around (0, 0); S0 is then empty.
        horizon: H of the ``reach_goal`` option.
        max_episode_steps: the domain truncates its own episodes after this many steps.
        render_mode: None or ``"rgb_array"`` (offscreen MuJoCo; see :mod:`gym_options.rendering`).
        width, height: frame size of ``render()``.
        camera_name: the view ``render()`` draws: ``"top"`` (the whole maze, orthographic) or
            ``"follow"`` (a close camera tracking the ball).

    Example:
        >>> import gymnasium as gym, gym_options
        >>> env = gym.make("InitSet-PointMediumMaze-v0")
        >>> obs, info = env.reset(seed=0, options={"option": "reach_goal"})
        >>> obs["observation"].shape, len(env.unwrapped.start_states)
        ((4,), 26)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}
    RENDER_VIEWS = ("top", "follow")

    def __init__(
        self,
        *,
        eval_mode: bool = False,
        horizon: int = 1000,
        max_episode_steps: int = 1000,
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
        if not isinstance(eval_mode, (bool, np.bool_)):
            raise TypeError(f"eval_mode must be a bool, got {eval_mode!r}")
        for name, n in (("horizon", horizon), ("max_episode_steps", max_episode_steps)):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise ValueError(f"{name} must be a positive int, got {n!r}")
        point_maze = require("gymnasium_robotics.envs.maze.point_maze", "robotics")
        self.eval_mode = bool(eval_mode)
        self.max_episode_steps = int(max_episode_steps)
        #: the gymnasium-robotics env (its maze and XML); we drive its point mass directly.
        self.maze_env = point_maze.PointMazeEnv(
            maze_map=[list(r) for r in MEDIUM_MAZE], continuing_task=True
        )
        self.point = self.maze_env.point_env
        self.backend = MujocoBackend()
        self.snapshot_domain = "InitSet-PointMediumMaze"
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        low = np.array([EXTENT[0], EXTENT[0], -VEL_BOUND, -VEL_BOUND], np.float32)
        self.observation_space = spaces.Box(
            low, np.array([EXTENT[1], EXTENT[1], VEL_BOUND, VEL_BOUND], np.float32)
        )
        self.goal_space = spaces.Box(EXTENT[0], EXTENT[1], (2,), np.float32)
        self.point.set_state(np.zeros(2), np.zeros(2))
        self._rest: MujocoState = self.backend.capture(self.point)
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
                self.point.model, self.point.data, self._views(), width=width, height=height
            )

    # -- options-domain contract -------------------------------------------------------------
    @property
    def xy(self) -> np.ndarray:
        """The ball's (x, y) in the paper frame (float64)."""
        return point_to_paper_frame(self.point.data.qpos[:2])

    def achieved_goal(self) -> np.ndarray:
        return self.xy.astype(np.float32)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        d = np.asarray(achieved, dtype=np.float32) - np.asarray(desired, dtype=np.float32)
        return np.linalg.norm(d, axis=-1) < GOAL_TOLERANCE

    def observation(self) -> np.ndarray:
        return self._observe()

    def _task_goal_sampler(self, rng: np.random.Generator) -> np.ndarray:
        return self.task_goal.copy()

    def _capture(self) -> MujocoState:
        return self.backend.capture(self.point)

    def _restore(self, state: MujocoState) -> None:
        if not isinstance(state, MujocoState):
            raise TypeError(f"expected a MujocoState, got {type(state).__name__}: {state!r}")
        self.backend.restore(self.point, state)

    def snapshot_at(self, xy: Any, *, label: str | None = None) -> Snapshot:
        """A start state with the ball at rest at paper-frame ``xy``.

        Raises:
            ValueError: ``xy`` is not a finite pair, lies outside the maze, or the ball there
                would overlap a wall.
        """
        p = _check_xy(xy)
        state = self._rest.replace(qpos=point_from_paper_frame(p))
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
        self._restore(snap.state)
        self._t = 0
        return self._observe(), {"start_state": idx, "task_goal": self.task_goal.copy()}

    def _sample_start(self, rng: np.random.Generator) -> np.ndarray:
        if self.eval_mode:
            return START_REGION.sample(rng)
        # 1 + BALL_RADIUS < 2 (half a cell): every such offset keeps the ball clear of the walls
        centre = self.cell_centres[int(rng.integers(len(self.cell_centres)))]
        return centre + rng.uniform(-TRAIN_START_NOISE, TRAIN_START_NOISE, 2)

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {a.shape}")
        self.point.step(a)  # clips the action and the velocity, as PointMaze does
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

    def _observe(self) -> np.ndarray:
        q, v = self.point.data.qpos, self.point.data.qvel
        return np.array(
            (SCALE * q[0] + 10.0, 10.0 - SCALE * q[1], SCALE * v[0], -SCALE * v[1]), np.float32
        )

    # -- rendering -------------------------------------------------------------------------
    def _views(self) -> dict[str, View]:
        return maze_views(self.point.model, "particle", span=TOP_VIEW_SPAN, follow_distance=2.5)

    def top_view_pixels(self, xy: Any) -> np.ndarray:
        """Paper-frame points -> (column, row) pixel coordinates in the ``"top"`` view's frames.

        The same affine map as the Ant maze's: the view is orthographic, centred on the maze
        and spans ``TOP_VIEW_SPAN * SCALE`` paper units vertically.
        """
        if self.renderer is None:
            raise ValueError('top_view_pixels needs an env made with render_mode="rgb_array"')
        p = np.asarray(xy, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"top_view_pixels needs (x, y) points, shape (..., 2); got {p.shape}")
        w, h = self.renderer.width, self.renderer.height
        scale = h / (TOP_VIEW_SPAN * SCALE)  # pixels per paper unit
        centre = (EXTENT[0] + EXTENT[1]) / 2
        return np.stack(
            [w / 2 + (p[..., 0] - centre) * scale, h / 2 - (p[..., 1] - centre) * scale], -1
        )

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
