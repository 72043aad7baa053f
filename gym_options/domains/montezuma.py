"""InitSet-MontezumaRevenge: the first room of Montezuma's Revenge with five options (paper App. A).

Description:
    ALE Montezuma's Revenge (ROM shipped in ale-py) driven directly through ``ale_py.ALEInterface``
    with the standard preprocessing built in: frame skip 4 (max over the last two frames),
    grayscale, area-resized to 84x84 (exact integer area average), 4-frame stack. Sticky actions are off by default
    (``repeat_action_probability=0.0``) so that a restore followed by the same actions replays
    exactly. Start states S0 are states of the first room where the player stands on a floor,
    away from the skull and without the key (see ``docs/montezuma.md`` and
    ``scripts/generate_montezuma_start_states.py``).

Action Space:
    ``Discrete(18)``: ALE's full legal action set (NOOP, FIRE, UP, RIGHT, LEFT, DOWN, UPRIGHT,
    UPLEFT, DOWNRIGHT, DOWNLEFT, UPFIRE, RIGHTFIRE, LEFTFIRE, DOWNFIRE, UPRIGHTFIRE, UPLEFTFIRE,
    DOWNRIGHTFIRE, DOWNLEFTFIRE).

Observation:
    ``Box(0, 255, (4, 84, 84), uint8)``, channel-first (oldest frame first): SB3's CnnPolicy and
    MultiInputPolicy accept it as an image without a transpose. A reset to a start state fills
    the whole stack with the restored frame.

Goals:
    ``(x / 255, y / 255, has_key)`` from RAM (x = ram[42], y = ram[43], has_key = ram[65] & 2).
    A goal is reached when ``|dx| <= 6.5`` and ``|dy| <= 4.5`` RAM pixels, except that a goal
    with ``has_key = 1`` (the key option) is reached exactly when the key is held.

Options (H = 200 by default):
    ``left_door`` (29, 235), ``right_door`` (128, 235), ``bottom_right`` (130, 148),
    ``bottom_left`` (24, 148), ``get_key`` (14, 201, key). An option succeeds only while the
    player is alive.

Rewards / Termination:
    The game's score change as reward; ``terminated`` on game over. Losing a life makes
    :meth:`failed` true, which ends an option rollout as a failure.

Registered Configurations:
    ``InitSet-MontezumaRevenge-v0``; ``gym.make`` returns the
    :class:`~gym_options.wrappers.OptionExecution` view.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from importlib import resources
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gym_options.domain import OptionsDomain
from gym_options.errors import require
from gym_options.options import Option
from gym_options.snapshots.ale import AleBackend, AleState
from gym_options.snapshots.base import Snapshot

__all__ = [
    "MontezumaRevengeEnv",
    "RAM",
    "KEY_BIT",
    "OPTION_TARGETS",
    "GOAL_TOLERANCE",
    "ram_to_pixel",
    "load_start_states",
    "load_option_demos",
]

#: RAM addresses (indices into ``ale.getRAM()``); docs/montezuma.md says how each was verified.
RAM: dict[str, int] = {
    "room": 3,
    "x": 42,
    "y": 43,
    "skull_x": 47,  # skull's x is ram[47] + SKULL_X_OFFSET in the player's x units
    "lives": 58,
    "inventory": 65,
    "objects": 66,  # bit 0x02 cleared once the skull is gone
    "jump": 86,  # 255 on the ground, 16, 12, 8, 4, 0 during a jump
    "fall": 88,  # 0 unless falling (counts up by 4 per step)
}
KEY_BIT = 0x02
SKULL_X_OFFSET = 33
#: floors of the first room (RAM y of a player standing on them)
FLOOR_Y = (148, 192, 235)
#: the five options' target (x, y, has_key) in RAM units
OPTION_TARGETS: dict[str, tuple[int, int, int]] = {
    "left_door": (29, 235, 0),
    "right_door": (128, 235, 0),
    "bottom_right": (130, 148, 0),
    "bottom_left": (24, 148, 0),
    "get_key": (14, 201, 1),
}
#: half-sizes (x, y) of the goal region around a target, in RAM pixels
GOAL_TOLERANCE = (6.5, 4.5)
GAME = "montezuma_revenge"
FRAME_SKIP = 4
STACK = 4
IMG = 84
SCREEN = (210, 160)
START_STATES_FILE = "montezuma_start_states.npz"
OPTION_DEMOS_FILE = "montezuma_option_demos.json"


def ram_to_pixel(x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """RAM (x, y) -> (column, row) of the player's feet on the 210x160 screen.

    Measured on standing sprites (RAM y grows upwards, rows grow downwards): the 8x20 sprite
    spans columns ``x - 1 .. x + 6`` and rows ``308 - y .. 327 - y``, and the floor it stands on
    starts at row ``328 - y``. Returns the centre column and the bottom (boots) row.
    """
    return np.asarray(x) + 2.5, 327 - np.asarray(y)


def _column_taps() -> tuple[np.ndarray, np.ndarray]:
    """160 -> 84 area weights in integer units: output i covers [40 i, 40 i + 40) and input j
    covers [21 j, 21 j + 21) in 1/21-pixel units; at most 3 inputs overlap an output."""
    idx = np.zeros((IMG, 3), dtype=np.intp)
    w = np.zeros((IMG, 3), dtype=np.uint16)
    for i in range(IMG):
        a, b = 40 * i, 40 * i + 40
        js = [j for j in range(SCREEN[1]) if min(b, 21 * j + 21) > max(a, 21 * j)]
        for k, j in enumerate(js):
            idx[i, k], w[i, k] = j, min(b, 21 * j + 21) - max(a, 21 * j)
        idx[i, len(js) :] = js[-1]
    return idx, w


_COL_IDX, _COL_W = _column_taps()


def _resize(gray: np.ndarray) -> np.ndarray:
    """210x160 -> 84x84 area average (as cv2.INTER_AREA), exact in integers, rounded half up.

    Rows: every 5 input rows give 2 output rows with weights (2, 2, 1) and (1, 2, 2) / 5;
    columns: the integer overlaps of :func:`_column_taps` / 40. No BLAS, no float rounding.
    """
    g = gray.reshape(IMG // 2, 5, SCREEN[1]).astype(np.uint16)
    rows = np.empty((IMG, SCREEN[1]), dtype=np.uint16)
    rows[0::2] = 2 * (g[:, 0] + g[:, 1]) + g[:, 2]
    rows[1::2] = g[:, 2] + 2 * (g[:, 3] + g[:, 4])
    i, w = _COL_IDX, _COL_W
    s = rows[:, i[:, 0]] * w[:, 0] + rows[:, i[:, 1]] * w[:, 1] + rows[:, i[:, 2]] * w[:, 2]
    return ((s + 100) // 200).astype(np.uint8)


def load_start_states(domain: str) -> list[Snapshot]:
    """Load the shipped S0 (serialized ALE states + frames) as snapshots of ``domain``."""
    ale_py = require("ale_py", "atari")
    path = resources.files("gym_options.data").joinpath(START_STATES_FILE)
    with resources.as_file(path) as p, np.load(p) as z:
        blobs, lengths, frames, ram = z["ale_states"], z["ale_lengths"], z["frames"], z["ram"]
        rgb = z["rgb"] if "rgb" in z.files else None
    out = []
    for i in range(len(lengths)):
        state = ale_py.ALEState(blobs[i, : lengths[i]].tobytes())
        stack = np.repeat(frames[i][None], STACK, axis=0)
        x, y = int(ram[i, RAM["x"]]), int(ram[i, RAM["y"]])
        out.append(
            Snapshot(
                domain,
                AleState(state, stack, None if rgb is None else rgb[i]),
                label=f"x={x} y={y}",
            )
        )
    return out


def load_option_demos() -> dict[str, dict[str, Any]]:
    """Scripted action sequences (found by the generator) that make each option succeed."""
    path = resources.files("gym_options.data").joinpath(OPTION_DEMOS_FILE)
    return json.loads(path.read_text())


def _reached_alive(domain: MontezumaRevengeEnv, goal: np.ndarray) -> bool:
    return not domain.failed() and bool(domain.goal_reached(domain.achieved_goal(), goal))


class MontezumaRevengeEnv(gym.Env, OptionsDomain):
    """The first room of Montezuma's Revenge as an options domain (see the module docstring).

    Args:
        repeat_action_probability: ALE sticky actions (0.0: deterministic replays). When > 0,
            :meth:`get_state` snapshots include the ALE's RNG.
        horizon: H of every option.
        start_states: S0; None loads the shipped set, an empty sequence means
            ``reset()`` without a start state starts a new game.
        render_mode: None or ``"rgb_array"`` (the 210x160 RGB screen).

    Examples:
        >>> import gymnasium as gym, gym_options
        >>> env = gym.make("InitSet-MontezumaRevenge-v0")
        >>> obs, info = env.reset(seed=0, options={"option": "get_key", "start_state": 0})
        >>> obs["observation"].shape, env.unwrapped.option_names[4]
        ((4, 84, 84), 'get_key')
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        *,
        repeat_action_probability: float = 0.0,
        horizon: int = 200,
        start_states: Sequence[Snapshot] | None = None,
        render_mode: str | None = None,
    ) -> None:
        ale_py = require("ale_py", "atari")
        if not 0.0 <= float(repeat_action_probability) <= 1.0:
            raise ValueError(
                f"repeat_action_probability must be in [0, 1], got {repeat_action_probability}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.repeat_action_probability = float(repeat_action_probability)
        self.render_mode = render_mode
        self.ale = ale_py.ALEInterface()
        self.ale.setLoggerMode(ale_py.LoggerMode.Error)
        self.ale.setFloat("repeat_action_probability", self.repeat_action_probability)
        self._load_rom(0)
        self._actions = list(self.ale.getLegalActionSet())
        self.n_actions = len(self._actions)
        self.backend = AleBackend(
            include_rng=self.repeat_action_probability > 0, keep_rgb=render_mode == "rgb_array"
        )
        self.snapshot_domain = "InitSet-MontezumaRevenge"
        self.action_space = spaces.Discrete(self.n_actions)
        self.observation_space = spaces.Box(0, 255, (STACK, IMG, IMG), np.uint8)
        self.goal_space = spaces.Box(0.0, 1.0, (3,), np.float32)
        self.options = [
            Option(
                name,
                goal=np.array((x / 255, y / 255, key), dtype=np.float32),
                horizon=horizon,
                termination=_reached_alive,
                info={"target_ram": (x, y), "has_key": bool(key)},
            )
            for name, (x, y, key) in OPTION_TARGETS.items()
        ]
        # buffers of the step path
        self.frame_stack = np.zeros((STACK, IMG, IMG), dtype=np.uint8)
        self._raw = np.zeros((2, *SCREEN), dtype=np.uint8)
        self._ram = np.zeros(self.ale.getRAMSize(), dtype=np.uint8)
        self._restored_rgb: np.ndarray | None = None
        self._start_lives = 0
        self._new_game()
        if start_states is None:
            start_states = load_start_states(self.snapshot_domain)
        self.start_states = [self._check_snapshot(s) for s in start_states]

    # -- emulator helpers ------------------------------------------------------------------
    def _load_rom(self, seed: int) -> None:
        roms = require("ale_py.roms", "atari")
        self.ale.setInt("random_seed", int(seed))
        self.ale.loadROM(roms.get_rom_path(GAME))

    def _new_game(self) -> None:
        """Start a new game and fill the stack with its first frame."""
        self.ale.reset_game()
        self.ale.getScreenGrayscale(self._raw[0])
        self.frame_stack[...] = _resize(self._raw[0])
        self._restored_rgb = None
        self._sync()

    def _sync(self) -> None:
        self.ale.getRAM(self._ram)
        self._start_lives = int(self._ram[RAM["lives"]])

    @property
    def ram(self) -> np.ndarray:
        """The current RAM (read-only view, refreshed after every step and restore)."""
        view = self._ram.view()
        view.flags.writeable = False
        return view

    def screen_rgb(self) -> np.ndarray:
        """The RGB screen of the current state (the saved one right after a restore)."""
        if self._restored_rgb is not None:
            return self._restored_rgb
        return self.ale.getScreenRGB()

    # -- options-domain contract -----------------------------------------------------------
    @property
    def player_xy(self) -> tuple[int, int]:
        return int(self._ram[RAM["x"]]), int(self._ram[RAM["y"]])

    @property
    def has_key(self) -> bool:
        return bool(self._ram[RAM["inventory"]] & KEY_BIT)

    @property
    def lives(self) -> int:
        return int(self._ram[RAM["lives"]])

    def achieved_goal(self) -> np.ndarray:
        r = self._ram
        return np.array(
            (r[RAM["x"]] / 255, r[RAM["y"]] / 255, float(r[RAM["inventory"]] & KEY_BIT != 0)),
            dtype=np.float32,
        )

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        a = np.asarray(achieved, dtype=np.float32)
        d = np.asarray(desired, dtype=np.float32)
        diff = np.abs(a[..., :2] - d[..., :2]) * 255
        in_box = (diff[..., 0] <= GOAL_TOLERANCE[0]) & (diff[..., 1] <= GOAL_TOLERANCE[1])
        return np.where(d[..., 2] > 0.5, a[..., 2] > 0.5, in_box)

    def failed(self) -> bool:
        """A life was lost since the last reset or restore (or the game is over)."""
        return int(self._ram[RAM["lives"]]) < self._start_lives or self.ale.game_over()

    def state_key(self) -> tuple[int, int, int, int]:
        r = self._ram
        return int(r[RAM["room"]]), int(r[RAM["x"]]), int(r[RAM["y"]]), int(self.has_key)

    def _capture(self) -> AleState:
        return self.backend.capture(self)

    def _restore(self, state: AleState) -> None:
        self.backend.restore(self, state)
        self._restored_rgb = state.rgb
        self._sync()

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:  # the ALE's RNG only matters for sticky actions
            self._load_rom(int(self.np_random.integers(2**31 - 1)))
            self._new_game()
        snap, idx = self._parse_reset_options(options, self.np_random)
        if snap is None:
            self._new_game()
        else:
            self._restore(snap.state)
            self.frame_stack[:-1] = self.frame_stack[-1]  # a fresh stack of the restored frame
        return self.frame_stack.copy(), {"start_state": idx}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action {action!r} is outside Discrete({self.n_actions})")
        ale, act, raw = self.ale, self._actions[a], self._raw
        reward = 0
        for i in range(FRAME_SKIP):
            reward += ale.act(act)
            if i >= FRAME_SKIP - 2:
                ale.getScreenGrayscale(raw[i - FRAME_SKIP + 2])
        stack = self.frame_stack
        stack[:-1] = stack[1:]
        stack[-1] = _resize(np.maximum(raw[0], raw[1]))
        ale.getRAM(self._ram)
        self._restored_rgb = None
        return stack.copy(), float(reward), ale.game_over(), False, {}

    def observation(self) -> np.ndarray:
        return self.frame_stack.copy()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.screen_rgb().copy()
