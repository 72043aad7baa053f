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

from typing import Any

import numpy as np
from gymnasium import spaces

from gym_options.domains.medium_maze import (
    CELL,
    EXTENT,
    GOAL_REGION,
    GOAL_TOLERANCE,
    MEDIUM_MAZE,
    OPEN_CELLS,
    START_REGION,
    MediumMazeEnv,
    SquareRegion,
    _check_xy,
    _xy_array,
    cell_centre,
)
from gym_options.errors import require
from gym_options.snapshots.mujoco import MujocoState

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

#: paper = (x + OFFSET, OFFSET - y): cell (1, 1), centred at (-10, 10) in MuJoCo, becomes (0, 0).
OFFSET = 10.0
#: metres the top view shows across its height (the 32 m maze plus a margin).
TOP_VIEW_SPAN = 33.0
#: radius of the Ant's torso sphere; a start must keep it clear of the walls.
TORSO_RADIUS = 0.25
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


_WALLS = np.array(
    [(i, j) for i, row in enumerate(MEDIUM_MAZE) for j, c in enumerate(row) if c == 1]
)
_WALL_LO = np.stack([CELL * (_WALLS[:, 1] - 1.5), CELL * (_WALLS[:, 0] - 1.5)], axis=-1)
_WALL_HI = _WALL_LO + CELL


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


class AntMediumMazeEnv(MediumMazeEnv):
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
    _body, _body_radius, _body_description = "torso", TORSO_RADIUS, "the ant's torso"
    _top_view_span, _follow_distance = TOP_VIEW_SPAN, 9.0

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
        self._init_arguments(
            eval_mode,
            horizon,
            max_episode_steps,
            render_mode,
            camera_name,
            include_cfrc_ext_in_observation=include_cfrc_ext_in_observation,
        )
        ant_maze = require("gymnasium_robotics.envs.maze.ant_maze_v5", "robotics")
        maps = require("gymnasium_robotics.envs.maze.maps", "robotics")
        mujoco = require("mujoco", "robotics")
        self.include_cfrc_ext_in_observation = bool(include_cfrc_ext_in_observation)
        #: the gymnasium-robotics env (its maze, XML and MuJoCo model); we drive its Ant directly.
        self.maze_env = ant_maze.AntMazeEnv(
            maze_map=[list(r) for r in maps.MEDIUM_MAZE],
            continuing_task=True,
            include_cfrc_ext_in_observation=self.include_cfrc_ext_in_observation,
        )
        self.ant = self.maze_env.ant_env
        self.snapshot_domain = "InitSet-AntMediumMaze"
        self.action_space = self.ant.action_space
        n_obs = self.ant.observation_space.shape[0]
        high = np.full(n_obs, OBS_BOUND, dtype=np.float32)
        high[3:7] = 1.0  # the torso's unit quaternion
        high[NQ + NQ - 1 :] = max(abs(r) for r in self.ant._contact_force_range)
        low = -high
        low[:2], high[:2] = EXTENT
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        # the standing pose at rest (what gymnasium's Ant reset gives with zero noise)
        mujoco.mj_resetData(self.ant.model, self.ant.data)
        self.ant.set_state(self.ant.init_qpos, np.zeros(self.ant.model.nv))
        self._init_maze(self.ant, horizon, render_mode, camera_name, width, height)

    @property
    def xy(self) -> np.ndarray:
        """The torso's (x, y) in the paper frame (float64)."""
        return to_paper_frame(self.ant.data.qpos[:2])

    def _restore(self, state: MujocoState) -> None:
        if isinstance(state, MujocoState):  # (the base refuses anything else)
            q = state.qpos
            _check_xy((float(q[0]) + OFFSET, OFFSET - float(q[1])), 0.0, "the ant's torso")
        super()._restore(state)

    def _qpos_at(self, p: np.ndarray) -> np.ndarray:
        qpos = self._rest.qpos.copy()
        qpos[0], qpos[1] = p[0] - OFFSET, OFFSET - p[1]  # from_paper_frame
        return qpos

    def reset_to_xy(self, xy: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """``reset(options={"xy": xy})``: start standing still at paper-frame ``xy``."""
        return self.reset(options={"xy": xy})

    def _show_task_goal(self) -> None:
        # gymnasium-robotics' target sphere
        self.ant.model.site_pos[self.maze_env.target_site_id, :2] = from_paper_frame(self.task_goal)

    def _simulate(self, action: np.ndarray) -> None:
        self.ant.do_simulation(action, self.ant.frame_skip)

    def _observe(self) -> np.ndarray:
        o = self.ant._get_obs()  # qpos, qvel (+ contact forces), MuJoCo frame, float64
        o[0], o[1] = o[0] + OFFSET, OFFSET - o[1]
        o[NQ + 1] = -o[NQ + 1]  # y velocity
        return o.astype(np.float32)
