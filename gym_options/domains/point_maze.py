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

import numpy as np
from gymnasium import spaces

from gym_options.domains.medium_maze import EXTENT, MEDIUM_MAZE, MediumMazeEnv
from gym_options.errors import require

__all__ = [
    "PointMediumMazeEnv",
    "point_to_paper_frame",
    "point_from_paper_frame",
    "BALL_RADIUS",
    "SCALE",
]

#: paper units per metre of gymnasium-robotics' point maze (its cells are 1 m, the Ant's 4 m).
SCALE = 4.0
#: the ball (0.1 m) in paper units: a start must keep it clear of the walls (training starts,
#: up to 1 from an open cell's centre in x and y: 1 + BALL_RADIUS < 2, half a cell, so every
#: one does).
BALL_RADIUS = 0.1 * SCALE
#: finite bound for the velocity entries (gymnasium's PointEnv clips at 5 m/s = 20 per second).
VEL_BOUND = 100.0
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


class PointMediumMazeEnv(MediumMazeEnv):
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
    _body, _body_radius, _body_description = "particle", BALL_RADIUS, "the ball"
    _top_view_span, _paper_units_per_metre, _follow_distance = TOP_VIEW_SPAN, SCALE, 2.5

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
        self._init_arguments(eval_mode, horizon, max_episode_steps, render_mode, camera_name)
        point_maze = require("gymnasium_robotics.envs.maze.point_maze", "robotics")
        #: the gymnasium-robotics env (its maze and XML); we drive its point mass directly.
        self.maze_env = point_maze.PointMazeEnv(
            maze_map=[list(r) for r in MEDIUM_MAZE], continuing_task=True
        )
        self.point = self.maze_env.point_env
        self.snapshot_domain = "InitSet-PointMediumMaze"
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        low = np.array([EXTENT[0], EXTENT[0], -VEL_BOUND, -VEL_BOUND], np.float32)
        self.observation_space = spaces.Box(
            low, np.array([EXTENT[1], EXTENT[1], VEL_BOUND, VEL_BOUND], np.float32)
        )
        self.point.set_state(np.zeros(2), np.zeros(2))
        self._init_maze(self.point, horizon, render_mode, camera_name, width, height)

    @property
    def xy(self) -> np.ndarray:
        """The ball's (x, y) in the paper frame (float64)."""
        return point_to_paper_frame(self.point.data.qpos[:2])

    def _qpos_at(self, p: np.ndarray) -> np.ndarray:
        return point_from_paper_frame(p)

    def _simulate(self, action: np.ndarray) -> None:
        self.point.step(action)  # clips the action and the velocity, as PointMaze does

    def _observe(self) -> np.ndarray:
        q, v = self.point.data.qpos, self.point.data.qvel
        return np.array(
            (SCALE * q[0] + 10.0, 10.0 - SCALE * q[1], SCALE * v[0], -SCALE * v[1]), np.float32
        )
