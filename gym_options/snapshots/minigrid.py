"""Snapshot backend for MiniGrid: agent pose, grid contents, carried object and step count."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from gym_options.errors import require
from gym_options.snapshots.base import SnapshotBackend

__all__ = ["MiniGridState", "MiniGridBackend"]


@dataclass(frozen=True)
class MiniGridState:
    """A MiniGrid state. ``grid`` is ``Grid.encode()`` output, or None for a static layout."""

    agent_pos: tuple[int, int]
    agent_dir: int
    step_count: int = 0
    carrying: Any = None
    grid: np.ndarray | None = None


class MiniGridBackend(SnapshotBackend):
    """Save/restore any ``minigrid.core.MiniGridEnv``.

    Args:
        static_grid: the domain never changes its grid (no doors, keys or boxes are moved), so
            the grid is neither captured nor restored. FourRooms uses this; it makes a restore
            a few attribute writes.
    """

    name = "minigrid"

    def __init__(self, *, static_grid: bool = False) -> None:
        self.static_grid = static_grid

    def capture(self, env: gym.Env) -> MiniGridState:
        e = env.unwrapped
        return MiniGridState(
            agent_pos=(int(e.agent_pos[0]), int(e.agent_pos[1])),
            agent_dir=int(e.agent_dir),
            step_count=int(e.step_count),
            carrying=copy.deepcopy(e.carrying),
            grid=None if self.static_grid else e.grid.encode(),
        )

    def restore(self, env: gym.Env, state: MiniGridState) -> None:
        e = env.unwrapped
        if state.grid is not None and not np.array_equal(e.grid.encode(), state.grid):
            grid_mod = require("minigrid.core.grid", "minigrid")
            e.grid, _ = grid_mod.Grid.decode(state.grid)
        e.agent_pos = state.agent_pos
        e.agent_dir = state.agent_dir
        e.step_count = state.step_count
        e.carrying = copy.deepcopy(state.carrying)

    def observe(self, env: gym.Env) -> Any:
        return env.unwrapped.gen_obs()
