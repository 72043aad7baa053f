"""Snapshot backend for the Arcade Learning Environment: emulator state plus the frame stack.

ALE's ``cloneState()``/``restoreState()`` put back the emulator (RAM, CPU, TIA) exactly, but the
screen buffer is not part of that state: it refreshes only when the next frame is emulated. A
reset to a snapshot must still return the right observation without stepping, so
:class:`AleState` carries the preprocessed frame stack (and, optionally, the RGB screen) taken
when the snapshot was made, and :class:`AleBackend` puts both back.

Sticky actions (``repeat_action_probability > 0``) draw from the ALE's RNG; a replay after a
restore is then exact only if the RNG is restored too, so ``AleBackend(include_rng=True)`` clones
with ``cloneState(include_rng=True)`` (ale-py >= 0.9; in 0.12 the keyword is the only form).

Snapshots serialize to bytes (:meth:`AleState.to_bytes`) that restore in a fresh process; that is
how the Montezuma's Revenge start states ship as package data.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from gym_options.errors import require
from gym_options.snapshots.base import SnapshotBackend

__all__ = ["AleState", "AleBackend"]


@dataclass(frozen=True, eq=False)
class AleState:
    """An ALE state with the observation that goes with it.

    Args:
        ale_state: an ``ale_py.ALEState`` (from ``cloneState``).
        frames: the preprocessed frame stack at that state, oldest first, e.g. (4, 84, 84) uint8.
        rgb: the (210, 160, 3) RGB screen at that state, kept only for ``render()``; may be None.
    """

    ale_state: Any
    frames: np.ndarray
    rgb: np.ndarray | None = None

    def to_bytes(self) -> bytes:
        """Serialize (emulator state via ``ALEState.serialize()``, arrays via ``np.savez``)."""
        buf = io.BytesIO()
        arrays = {
            "ale": np.frombuffer(self.ale_state.serialize(), dtype=np.uint8),
            "frames": self.frames,
        }
        if self.rgb is not None:
            arrays["rgb"] = self.rgb
        np.savez(buf, **arrays)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> AleState:
        """Inverse of :meth:`to_bytes`; works in a fresh process."""
        ale_py = require("ale_py", "atari")
        with np.load(io.BytesIO(data)) as z:
            return cls(
                ale_py.ALEState(z["ale"].tobytes()),
                z["frames"].copy(),
                z["rgb"].copy() if "rgb" in z.files else None,
            )


class AleBackend(SnapshotBackend):
    """Save/restore an ALE-based env that keeps its own frame stack.

    The env (``env.unwrapped``) must have ``ale`` (an ``ale_py.ALEInterface``) and
    ``frame_stack`` (a writable uint8 array, the observation); if it has ``screen_rgb()`` the RGB
    screen is saved too, so ``render()`` right after a restore shows the restored frame.

    Args:
        include_rng: clone the ALE's RNG with the state (needed for exact replays with sticky
            actions; a state without RNG leaves the running RNG untouched when restored).
        keep_rgb: also save the RGB screen (about 100 kB per snapshot).
    """

    name = "ale"

    def __init__(self, *, include_rng: bool = False, keep_rgb: bool = False) -> None:
        self.include_rng = bool(include_rng)
        self.keep_rgb = bool(keep_rgb)

    @staticmethod
    def _unwrap(env: gym.Env) -> Any:
        e = env.unwrapped
        if not hasattr(e, "ale") or not hasattr(e, "frame_stack"):
            raise TypeError(
                f"AleBackend needs an env with `ale` and `frame_stack` attributes, got "
                f"{type(e).__name__}"
            )
        return e

    def capture(self, env: gym.Env) -> AleState:
        e = self._unwrap(env)
        rgb = None
        if self.keep_rgb and hasattr(e, "screen_rgb"):
            rgb = e.screen_rgb().copy()
        return AleState(e.ale.cloneState(include_rng=self.include_rng), e.frame_stack.copy(), rgb)

    def restore(self, env: gym.Env, state: AleState) -> None:
        e = self._unwrap(env)
        if not isinstance(state, AleState):
            raise TypeError(f"AleBackend restores an AleState, got {type(state).__name__}")
        if state.frames.shape != e.frame_stack.shape:
            raise ValueError(
                f"snapshot frame stack has shape {state.frames.shape}, this env's is "
                f"{e.frame_stack.shape}"
            )
        e.ale.restoreState(state.ale_state)
        e.frame_stack[...] = state.frames

    def observe(self, env: gym.Env) -> np.ndarray:
        return self._unwrap(env).frame_stack.copy()
