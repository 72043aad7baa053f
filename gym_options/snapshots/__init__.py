"""Snapshot backends for resettable start states.

- :class:`Snapshot`, :class:`SnapshotBackend`: the protocol (``capture``/``restore``/``observe``).
- :class:`MiniGridBackend` (``minigrid`` extra), and per-domain backends for ALE, MuJoCo and
  robosuite in :mod:`gym_options.snapshots.ale`, ``.mujoco`` and ``.robosuite``.
"""

from gym_options.snapshots.base import Snapshot, SnapshotBackend
from gym_options.snapshots.minigrid import MiniGridBackend, MiniGridState

__all__ = ["Snapshot", "SnapshotBackend", "MiniGridBackend", "MiniGridState"]
