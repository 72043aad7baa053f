"""InitSet-FourRooms: MiniGrid FourRooms with four room-centre options (paper Appendix A).

Description:
    The 19x19 MiniGrid FourRooms grid with a fixed layout (``layout_seed``), no goal object and
    an agent with 4 orientations. Option ``o`` navigates to the centre of one room.

Action Space:
    ``Discrete(3)``: 0 turn left, 1 turn right, 2 forward (MiniGrid's first three actions).
    ``full_action_space=True`` exposes all 7 MiniGrid actions (the rest are no-ops here).

Observation:
    ``obs_type="grayscale"`` (default): (84, 84, 1) uint8 image of the full grid;
    ``"rgb"``: (84, 84, 3) uint8; ``"symbolic"``: (3,) float32 ``(x/18, y/18, dir/3)``.
    Images are MiniGrid's own tile rendering (tile size 8, no highlight) of the full grid,
    subsampled to 84x84 and cached per (x, y, dir), so rendering costs a look-up and a copy.

Goals:
    Cell coordinates scaled to [0, 1]: ``(x/18, y/18)``; reached when the agent is on the cell.

Options (H = 50):
    ``top_left`` (5, 5), ``top_right`` (14, 5), ``bottom_left`` (5, 14), ``bottom_right``
    (14, 14): all four centres are free cells in every layout (walls are on x = 9 and y = 9).

Start states S0:
    Every empty cell (the room interiors and the four doorways: 260 cells) with the agent
    facing east (dir 0). Orientation is fixed so |S0| counts positions, as in the paper.

Rewards / Termination:
    By default the domain has no task reward and never terminates; the option views add
    success. With ``task_cell=(x, y)`` it has a task: reward 1.0 and ``terminated`` when the
    agent steps onto that cell (what a policy over options, e.g. MaskablePPO on the
    :class:`~gym_options.wrappers.OptionsMDP` view, learns to reach); 0.0 otherwise.

Registered Configurations:
    ``InitSet-FourRooms-v0`` (grayscale), ``InitSet-FourRooms-Symbolic-v0``, and
    ``InitSet-FourRooms-Task-v0`` (symbolic, ``task_cell=(14, 14)``: the task is to reach the
    bottom-right room's centre); all return the
    :class:`~gym_options.wrappers.OptionExecution` view from ``gym.make``.
"""

from __future__ import annotations

import functools
from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain
from gym_options.errors import require, suggest
from gym_options.options import Option
from gym_options.snapshots.base import Snapshot
from gym_options.snapshots.minigrid import MiniGridBackend, MiniGridState

__all__ = ["FourRoomsEnv", "ROOM_CENTRES", "DIR_VEC"]

SIZE = 19
ROOM_CENTRES: dict[str, tuple[int, int]] = {
    "top_left": (5, 5),
    "top_right": (14, 5),
    "bottom_left": (5, 14),
    "bottom_right": (14, 14),
}
#: MiniGrid direction -> (dx, dy): 0 east, 1 south, 2 west, 3 north.
DIR_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)
OBS_TYPES = ("grayscale", "rgb", "symbolic")
TILE = 8
IMG = 84
_GRAY = np.array([0.299, 0.587, 0.114], dtype=np.float32)
_DIRS = [tuple(int(v) for v in d) for d in DIR_VEC]
# rendered frames are shared by every env of a layout: (layout_seed, obs_type) -> {(x, y, dir): img}
_FRAMES: dict[tuple[int, str], dict[tuple[int, int, int], np.ndarray]] = {}
_BACKGROUNDS: dict[int, np.ndarray] = {}


@functools.lru_cache(maxsize=8)
def _layout(layout_seed: int) -> tuple[Any, np.ndarray]:
    """MiniGrid's FourRooms grid for ``layout_seed`` with its goal removed, and the free-cell map.

    The grid is shared, read-only, by every env with this layout: nothing in FourRooms can change
    it (no objects to pick up, drop or toggle).
    """
    minigrid = require("minigrid.envs", "minigrid")
    sim = minigrid.FourRoomsEnv(max_steps=2**62)
    sim.reset(seed=layout_seed)
    free = np.zeros((SIZE, SIZE), dtype=bool)
    for x in range(SIZE):
        for y in range(SIZE):
            cell = sim.grid.get(x, y)
            if cell is not None and cell.type == "goal":
                sim.grid.set(x, y, None)
                cell = None
            free[x, y] = cell is None
    free.flags.writeable = False
    return sim.grid, free


class FourRoomsEnv(gym.Env, OptionsDomain):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        obs_type: str = "grayscale",
        layout_seed: int = 0,
        horizon: int = 50,
        full_action_space: bool = False,
        task_cell: tuple[int, int] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if obs_type not in OBS_TYPES:
            raise ValueError(
                f"Unknown obs_type {obs_type!r}; choose from {list(OBS_TYPES)}.{suggest(obs_type, OBS_TYPES)}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if isinstance(layout_seed, bool) or not isinstance(layout_seed, (int, np.integer)):
            raise TypeError(f"layout_seed must be an int, got {layout_seed!r}")
        self.obs_type = obs_type
        self.layout_seed = int(layout_seed)
        self.render_mode = render_mode
        self.grid, self.free = _layout(self.layout_seed)
        if task_cell is not None:
            tx, ty = (int(v) for v in task_cell)
            if not (0 <= tx < SIZE and 0 <= ty < SIZE and self.free[tx, ty]):
                raise ValueError(
                    f"task_cell {tuple(task_cell)!r} is not a free cell of the grid; room "
                    f"interiors are x, y in 1..8 and 10..17 (room centres: {ROOM_CENTRES})"
                )
            task_cell = (tx, ty)
        self.task_cell = task_cell
        # MiniGrid's agent state, under MiniGrid's attribute names (MiniGridBackend reads them)
        self.agent_pos: tuple[int, int] = (1, 1)
        self.agent_dir = 0
        self.step_count = 0
        self.carrying = None
        self.backend = MiniGridBackend(static_grid=True)
        self.snapshot_domain = f"InitSet-FourRooms(layout_seed={self.layout_seed})"
        self.action_space = spaces.Discrete(7 if full_action_space else 3)
        if obs_type == "symbolic":
            self.observation_space = spaces.Box(0.0, 1.0, (3,), np.float32)
        else:
            c = 1 if obs_type == "grayscale" else 3
            self.observation_space = spaces.Box(0, 255, (IMG, IMG, c), np.uint8)
        self.goal_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.options = [
            Option(
                name, goal=np.array(c, np.float32) / (SIZE - 1), horizon=horizon, info={"cell": c}
            )
            for name, c in ROOM_CENTRES.items()
        ]
        cells = [(x, y) for y in range(SIZE) for x in range(SIZE) if self.free[x, y]]
        self.start_states = [
            Snapshot(
                self.snapshot_domain, MiniGridState((x, y), 0), label=f"({x}, {y}) facing east"
            )
            for x, y in cells
        ]
        self._frames = _FRAMES.setdefault((self.layout_seed, obs_type), {})
        self._rows = (np.arange(IMG) * (SIZE * TILE) // IMG).astype(np.intp)

    # -- options-domain contract -------------------------------------------------------------
    @property
    def agent_cell(self) -> tuple[int, int]:
        p = self.agent_pos
        return int(p[0]), int(p[1])

    def achieved_goal(self) -> np.ndarray:
        x, y = self.agent_pos
        return np.array((x / (SIZE - 1), y / (SIZE - 1)), dtype=np.float32)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        diff = np.abs(np.asarray(achieved) - np.asarray(desired))
        return np.all(diff < 0.5 / (SIZE - 1), axis=-1)

    def termination(self, option: int | Option, goal: np.ndarray) -> bool:
        opt = option if isinstance(option, Option) else self.options[option]
        if opt.termination is not None:
            return bool(opt.termination(self, goal))
        # scalar fast path of goal_reached (this runs on every step of every rollout)
        x, y = self.agent_pos
        gx, gy = goal.tolist()
        return abs(x - gx * (SIZE - 1)) < 0.5 and abs(y - gy * (SIZE - 1)) < 0.5

    def goal_image(self, goals: np.ndarray) -> np.ndarray:
        """Goals as an image channel: ``[N, 84, 84, 1]`` uint8, 255 on the goal cell's pixels.

        The paper's FourRooms agent sees its goal this way (stacked onto the grayscale frame);
        the layout matches :meth:`_observe`'s subsampling of the full grid.
        """
        g = np.rint(np.asarray(goals, np.float32).reshape(-1, 2) * (SIZE - 1)).astype(np.intp)
        cell = self._rows // TILE  # grid cell under each image row (and column)
        on_y = cell[None, :] == g[:, 1:2]
        on_x = cell[None, :] == g[:, 0:1]
        img = (on_y[:, :, None] & on_x[:, None, :]).astype(np.uint8) * 255
        return img[..., None]

    def state_key(self) -> tuple[int, int, int]:
        x, y = self.agent_pos
        return int(x), int(y), int(self.agent_dir)

    def _capture(self) -> MiniGridState:
        return self.backend.capture(self)

    def _restore(self, state: MiniGridState) -> None:
        x, y = state.agent_pos
        if not (0 <= x < SIZE and 0 <= y < SIZE and self.free[x, y]):
            raise ValueError(f"cannot restore the agent into non-empty cell {state.agent_pos}")
        self.backend.restore(self, state)
        self.agent_pos = (int(x), int(y))

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        idx = self._reset_to_start_state(options)
        return self._observe(), {"start_state": idx}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        # MiniGrid's own dynamics for this grid (a test checks them step for step against
        # MiniGridEnv.step): turn, or move forward into a free cell; pickup/drop/toggle/done
        # have nothing to act on in FourRooms. Done here because MiniGridEnv.step costs ~3x.
        a = int(action)
        self.step_count += 1
        if a == 0:
            self.agent_dir = (self.agent_dir - 1) % 4
        elif a == 1:
            self.agent_dir = (self.agent_dir + 1) % 4
        elif a == 2:
            dx, dy = _DIRS[self.agent_dir]
            x, y = self.agent_pos[0] + dx, self.agent_pos[1] + dy
            if self.free[x, y]:
                self.agent_pos = (x, y)
        at_task = self.task_cell is not None and self.agent_pos == self.task_cell
        return self._observe(), float(at_task), at_task, False, {}

    def observation(self) -> np.ndarray:
        return self._observe()

    def _observe(self) -> np.ndarray:
        x, y = self.agent_pos
        if self.obs_type == "symbolic":
            return np.array((x / (SIZE - 1), y / (SIZE - 1), self.agent_dir / 3), dtype=np.float32)
        key = (x, y, self.agent_dir)
        frame = self._frames.get(key)
        if frame is None:
            frame = self._frames[key] = self._draw(*key)
        return frame.copy()  # callers keep observations; the cache must not leak

    def _full_frame(self, x: int, y: int, d: int) -> np.ndarray:
        """MiniGrid's full-grid rendering (tile size 8, no highlight) with the agent at (x, y, d)."""
        grid_mod = require("minigrid.core.grid", "minigrid")
        background = _BACKGROUNDS.get(self.layout_seed)
        if background is None:
            background = _BACKGROUNDS[self.layout_seed] = self.grid.render(
                TILE, agent_pos=(-1, -1), agent_dir=None
            )
        img = background.copy()
        img[y * TILE : (y + 1) * TILE, x * TILE : (x + 1) * TILE] = grid_mod.Grid.render_tile(
            None, agent_dir=d, highlight=False, tile_size=TILE
        )
        return img

    def _draw(self, x: int, y: int, d: int) -> np.ndarray:
        img = self._full_frame(x, y, d)[np.ix_(self._rows, self._rows)]
        if self.obs_type == "grayscale":
            img = (img.astype(np.float32) @ _GRAY).round().astype(np.uint8)[..., None]
        img.flags.writeable = False
        return img

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self._full_frame(*self.state_key())

    # -- planning helpers (ground truth, demos, tests) -------------------------------------
    def distances_to(self, cell: tuple[int, int]) -> np.ndarray:
        """Shortest number of primitive steps from every (x, y, dir) to standing on ``cell``.

        Returns an int array [x, y, dir] with -1 where the cell is unreachable (walls).
        """
        cx, cy = cell
        if not self.free[cx, cy]:
            raise ValueError(f"cell {cell} is a wall")
        dist = np.full((SIZE, SIZE, 4), -1, dtype=np.int64)
        q: deque[tuple[int, int, int]] = deque()
        for d in range(4):
            dist[cx, cy, d] = 0
            q.append((cx, cy, d))
        while q:  # reverse BFS: predecessors of (x, y, d)
            x, y, d = q.popleft()
            nd = dist[x, y, d] + 1
            preds = [(x, y, (d + 1) % 4), (x, y, (d - 1) % 4)]  # undo left / right turn
            px, py = x - DIR_VEC[d][0], y - DIR_VEC[d][1]
            if self.free[px, py]:
                preds.append((px, py, d))  # undo a forward step
            for p in preds:
                if dist[p] < 0:
                    dist[p] = nd
                    q.append(p)
        return dist

    def greedy_actions(self, dist: np.ndarray, xyd: np.ndarray) -> np.ndarray:
        """Actions that follow ``dist`` (from :meth:`distances_to`) down from states ``xyd`` [N, 3]."""
        x, y, d = xyd[:, 0], xyd[:, 1], xyd[:, 2]
        fx, fy = x + DIR_VEC[d, 0], y + DIR_VEC[d, 1]
        fwd_ok = self.free[fx, fy]
        cur = dist[x, y, d]
        fwd = np.where(fwd_ok, dist[fx, fy, d], np.iinfo(np.int64).max)
        left = dist[x, y, (d - 1) % 4]
        return np.where(fwd == cur - 1, 2, np.where(left == cur - 1, 0, 1)).astype(np.int64)
