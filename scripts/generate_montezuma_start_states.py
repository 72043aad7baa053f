"""Generate the Montezuma's Revenge start states S0 and the option demos shipped as package data.

1. Verify the RAM addresses the domain uses, by scripted play (printed, and asserted).
2. Explore the first room from the initial state (a seeded, Go-Explore-style archive: cells are
   (room, x // 4, y // 4, in air, falling, key); each iteration restores a cell, preferring rarely
   chosen ones, and plays random actions repeated a few steps each). Only alive states are kept.
3. S0 = archive states in room 1 with 5 lives, no key, standing on a floor (y in FLOOR_Y, not
   jumping, not falling, still standing after one NOOP) and at least SKULL_MARGIN pixels from the
   skull; one per (floor, x // X_BIN) bin (the one reached first).
4. For each option, search (the same archive method, from S0 states near the target) for an
   action sequence that makes the option succeed, and check it through ``gym.make``.

Writes ``gym_options/data/montezuma_start_states.npz`` (serialized ALE states, the 84x84 frame,
the RGB screen and the RAM of each state) and ``gym_options/data/montezuma_option_demos.json``.

    python scripts/generate_montezuma_start_states.py [--seed 0] [--iterations 3000]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gym_options.domains.montezuma import (
    FLOOR_Y,
    KEY_BIT,
    OPTION_DEMOS_FILE,
    RAM,
    SKULL_X_OFFSET,
    START_STATES_FILE,
    MontezumaRevengeEnv,
)

DATA = Path(__file__).resolve().parents[1] / "gym_options" / "data"
SKULL_MARGIN = 24
X_BIN = 4
DEMO_MIN_DISTANCE = 30
ACTION = {"NOOP": 0, "FIRE": 1, "UP": 2, "RIGHT": 3, "LEFT": 4, "DOWN": 5, "RIGHTFIRE": 11}
PLAYER_RGB = (200, 72, 72)
KEY_RGB = (232, 204, 99)  # the doors share it
FLOOR_RGB = (66, 158, 130)
SCREEN_ROWS = 210
HUD_ROWS = 47  # the lives/score display above the room uses the player's colour too


def ram_of(env: MontezumaRevengeEnv) -> dict[str, int]:
    return {k: int(env.ram[i]) for k, i in RAM.items()}


def player_box(rgb: np.ndarray) -> tuple[int, int, int, int] | None:
    """(left col, right col, top row, bottom row) of the player's sprite on the screen."""
    mask = np.all(rgb[HUD_ROWS:] == PLAYER_RGB, axis=-1)
    rows, cols = np.nonzero(mask)
    if len(cols) == 0:
        return None
    return int(cols.min()), int(cols.max()), int(rows.min()) + HUD_ROWS, int(rows.max()) + HUD_ROWS


def key_colour_pixels(rgb: np.ndarray) -> tuple[int, int]:
    """Pixels of the key's colour (232, 204, 99) in the room and in the inventory display."""
    mask = np.all(rgb == KEY_RGB, axis=-1)
    return int(mask[HUD_ROWS:].sum()), int(mask[:HUD_ROWS].sum())


def play(env: MontezumaRevengeEnv, actions: list[int]) -> list[dict[str, int]]:
    out = []
    for a in actions:
        env.step(a)
        out.append(ram_of(env))
    return out


def verify_ram(env: MontezumaRevengeEnv) -> list[str]:
    """Scripted checks of every RAM address; returns the lines of the report."""
    log = []
    env.reset(seed=0)
    start = env.get_state()
    r = ram_of(env)
    assert (r["room"], r["x"], r["y"], r["lives"], r["inventory"]) == (1, 77, 235, 5, 0), r
    log.append(f"initial state: room={r['room']} x={r['x']} y={r['y']} lives={r['lives']}")
    # x: walking right on the start platform; pixel mapping from the sprite
    trace = play(env, [ACTION["RIGHT"]] * 3)
    assert [t["x"] for t in trace] == [81, 85, 89], trace
    box = player_box(env.screen_rgb())
    assert box is not None and box[3] - (323 - trace[-1]["y"]) in (0, 1), box
    assert box[0] - trace[-1]["x"] in (-2, -1), box  # walking animation moves it by a pixel
    env.set_state(start)
    still = player_box(env.screen_rgb())
    assert still == (76, 83, 75, 88), still  # x = 77, y = 235: columns x - 1.., bottom 323 - y
    rgb = env.screen_rgb()
    win = rgb[:, 75:86]  # the columns around the player
    drawn = np.any(win != 0, axis=-1).any(axis=1)
    floor = next(r for r in range(still[3], SCREEN_ROWS) if np.all(win[r] == FLOOR_RGB))
    top = still[2]
    while drawn[top - 1]:
        top -= 1
    feet = floor - 1
    assert (top, feet) == (308 - 235, 327 - 235) and drawn[feet], (top, feet)
    log.append(
        f"RIGHT x3: x {[t['x'] for t in trace]}; red body box {box} while walking, {still} "
        f"standing at x=77 y=235; whole sprite rows {top}..{feet}, floor from row {feet + 1} "
        "(sprite rows 308 - y .. 327 - y, columns x - 1 .. x + 6)"
    )
    play(env, [ACTION["RIGHT"]] * 3)
    # fall: one more step right walks off the platform edge
    trace = play(env, [ACTION["RIGHT"]] * 6)
    falls = [t["fall"] for t in trace]
    assert falls[:5] == [4, 8, 12, 16, 20] and trace[-1]["lives"] == 4, trace
    log.append(f"walk off the edge: fall {falls}, y {[t['y'] for t in trace]}, lives -> 4")
    # jump
    env.set_state(start)
    trace = play(env, [ACTION["FIRE"]] + [ACTION["NOOP"]] * 6)
    jumps = [t["jump"] for t in trace]
    assert jumps[:6] == [16, 12, 8, 4, 0, 255] and trace[-1]["y"] == 235, trace
    log.append(f"FIRE: jump {jumps}, y {[t['y'] for t in trace]}")
    # ladder (y decreases going down; RAM y grows upwards)
    env.set_state(start)
    trace = play(env, [ACTION["DOWN"]] * 4)
    assert [t["y"] for t in trace] == [231, 227, 223, 219] or trace[-1]["y"] < 235, trace
    log.append(f"DOWN on the ladder: y {[t['y'] for t in trace]}")
    # skull: its sprite's left column is ram[47] + 32 (player's x units: + 33)
    env.set_state(start)
    for _ in range(5):
        env.step(ACTION["NOOP"])
        band = env.screen_rgb()[160:182]
        cols = np.nonzero(np.all(band == (236, 236, 236), axis=-1))[1]
        assert cols.min() == env.ram[RAM["skull_x"]] + SKULL_X_OFFSET - 1, (cols.min(), ram_of(env))
    log.append("skull sprite left column == ram[47] + 32 on 5 consecutive frames")
    env.set_state(start)
    return log


class Archive:
    """A Go-Explore-style archive of states reached from one snapshot."""

    def __init__(self, env: MontezumaRevengeEnv, rng: np.random.Generator) -> None:
        self.env, self.rng = env, rng
        self.cells: dict[tuple, dict] = {}

    @staticmethod
    def cell(ram: np.ndarray) -> tuple:
        return (
            int(ram[RAM["room"]]),
            int(ram[RAM["x"]]) // 4,
            int(ram[RAM["y"]]) // 4,
            int(ram[RAM["jump"]]) != 255,
            int(ram[RAM["fall"]]) > 0,
            bool(ram[RAM["inventory"]] & KEY_BIT),
        )

    def add(self, traj: list[int]) -> None:
        c = self.cell(self.env.ram)
        old = self.cells.get(c)
        if old is None or len(old["traj"]) > len(traj):
            self.cells[c] = {
                "snap": self.env.get_state(),
                "traj": list(traj),
                "ram": self.env.ram.copy(),
                "visits": 0 if old is None else old["visits"],
            }

    def explore(self, iterations: int, steps: int = 40, stop=None) -> list[int] | None:
        """Run the archive; return the first trajectory for which ``stop(env)`` holds."""
        env, rng = self.env, self.rng
        lives = env.lives
        for _ in range(iterations):
            keys = list(self.cells)
            w = np.array([1.0 / np.sqrt(1.0 + self.cells[k]["visits"]) for k in keys])
            c = self.cells[keys[rng.choice(len(keys), p=w / w.sum())]]
            c["visits"] += 1
            env.set_state(c["snap"])
            traj = list(c["traj"])
            a = int(rng.integers(env.n_actions))
            for _ in range(steps):
                if rng.random() < 0.125:
                    a = int(rng.integers(env.n_actions))
                env.step(a)
                traj.append(a)
                if env.lives < lives or env.ale.game_over():
                    break
                if stop is not None and stop(env):
                    return traj
                self.add(traj)
        return None


def on_ground(ram: np.ndarray) -> bool:
    return (
        int(ram[RAM["y"]]) in FLOOR_Y
        and int(ram[RAM["jump"]]) == 255
        and int(ram[RAM["fall"]]) == 0
    )


def skull_distance(ram: np.ndarray) -> int:
    return abs(int(ram[RAM["x"]]) - (int(ram[RAM["skull_x"]]) + SKULL_X_OFFSET))


def is_start_state(env: MontezumaRevengeEnv, cell: dict) -> bool:
    ram = cell["ram"]
    if int(ram[RAM["room"]]) != 1 or int(ram[RAM["lives"]]) != 5:
        return False
    if ram[RAM["inventory"]] & KEY_BIT or not on_ground(ram):
        return False
    if int(ram[RAM["y"]]) == FLOOR_Y[0] and skull_distance(ram) < SKULL_MARGIN:
        return False
    env.set_state(cell["snap"])
    env.step(0)  # still standing, alive, after a NOOP (not the first frame of a fall)
    return on_ground(env.ram) and env.lives == 5


def find_demo(env, option: int, s0: list[dict], rng, iterations: int) -> tuple[int, list[int]]:
    """An action sequence from some S0 state that makes ``option`` succeed."""
    opt = env.options[option]
    goal = opt.sample_goal(rng)
    tx, ty = opt.info["target_ram"]

    def dist(c):
        return abs(int(c["ram"][RAM["x"]]) - tx) + 2 * abs(int(c["ram"][RAM["y"]]) - ty)

    order = sorted(range(len(s0)), key=lambda i: dist(s0[i]))
    for i in order:
        if dist(s0[i]) < DEMO_MIN_DISTANCE:  # not from inside or next to the region
            continue
        env.set_state(s0[i]["snap"])
        archive = Archive(env, rng)
        archive.add([])
        traj = archive.explore(iterations, stop=lambda e: e.termination(option, goal))
        if traj is not None:
            return i, traj
    raise RuntimeError(f"no demo found for option {opt.name!r}")


def check_demo(option: str, start_state: int, actions: list[int]) -> None:
    import gymnasium as gym

    import gym_options  # noqa: F401

    env = gym.make("InitSet-MontezumaRevenge-v0")
    env.reset(seed=0, options={"option": option, "start_state": start_state})
    for t, a in enumerate(actions):
        _, _, term, trunc, info = env.step(a)
        last = t == len(actions) - 1
        assert info["is_success"] == last and term == last and not trunc, (option, t, info)
    env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=3000, help="archive iterations, per phase")
    p.add_argument("--demo-iterations", type=int, default=400, help="per start state tried")
    p.add_argument("--out", type=Path, default=DATA)
    args = p.parse_args()
    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    env = MontezumaRevengeEnv(start_states=(), render_mode="rgb_array")
    for line in verify_ram(env):
        print("[ram]", line)

    archive = Archive(env, rng)
    archive.add([])
    key_traj = archive.explore(args.iterations, stop=lambda e: e.has_key)
    assert key_traj is not None, "exploration did not reach the key; raise --iterations"
    # the key: ram[65] gets bit 0x02 on the step the score goes up by 100 and the sprite vanishes
    env.reset(seed=args.seed)  # a new game: the archive's root state
    key_pixels = key_colour_pixels(env.screen_rgb())
    for a in key_traj[:-1]:
        env.step(a)
    assert env.ram[RAM["inventory"]] == 0
    _, reward, *_ = env.step(key_traj[-1])
    inv = int(env.ram[RAM["inventory"]])
    at = env.player_xy
    for _ in range(8):  # let the sprites settle (the player may still be in the air)
        env.step(ACTION["NOOP"])
    room, hud = key_colour_pixels(env.screen_rgb())
    assert inv & KEY_BIT and reward == 100 and room < key_pixels[0] and hud > key_pixels[1]
    log = (
        f"key picked up after {len(key_traj)} steps at x={at[0]} y={at[1]}: ram[65] 0 -> {inv:#04x}, reward {reward:.0f}, key-coloured "
        f"pixels in the room {key_pixels[0]} -> {room}, in the inventory {key_pixels[1]} -> {hud}"
    )
    print("[ram]", log)
    archive.explore(args.iterations)
    print(f"[explore] {len(archive.cells)} cells in {time.perf_counter() - t0:.1f}s")

    bins: dict[tuple[int, int], dict] = {}
    for c in sorted(archive.cells.values(), key=lambda c: len(c["traj"])):
        b = (int(c["ram"][RAM["y"]]), int(c["ram"][RAM["x"]]) // X_BIN)
        if b not in bins and is_start_state(env, c):
            bins[b] = c
    s0 = [bins[b] for b in sorted(bins, key=lambda b: (-b[0], b[1]))]
    print(f"[S0] {len(s0)} start states")

    demos = {}
    for o, opt in enumerate(env.options):
        i, traj = find_demo(env, o, s0, rng, args.demo_iterations)
        demos[opt.name] = {"start_state": i, "actions": traj}
        xy = (int(s0[i]["ram"][RAM["x"]]), int(s0[i]["ram"][RAM["y"]]))
        print(f"[demo] {opt.name}: from S0[{i}] at x, y = {xy} in {len(traj)} steps")

    blobs = [c["snap"].state.ale_state.serialize() for c in s0]
    n = max(len(b) for b in blobs)
    states = np.zeros((len(s0), n), dtype=np.uint8)
    for i, b in enumerate(blobs):
        states[i, : len(b)] = np.frombuffer(b, dtype=np.uint8)
    args.out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out / START_STATES_FILE,
        ale_states=states,
        ale_lengths=np.array([len(b) for b in blobs], dtype=np.int64),
        frames=np.stack([c["snap"].state.frames[-1] for c in s0]),
        rgb=np.stack([c["snap"].state.rgb for c in s0]),
        ram=np.stack([c["ram"] for c in s0]),
        trajectory_lengths=np.array([len(c["traj"]) for c in s0], dtype=np.int64),
        trajectories=np.concatenate([np.array(c["traj"], dtype=np.uint8) for c in s0]),
        seed=np.array(args.seed),
    )
    (args.out / OPTION_DEMOS_FILE).write_text(json.dumps(demos, indent=1) + "\n")
    for name, d in demos.items():
        check_demo(name, d["start_state"], d["actions"])
    print(
        f"[done] wrote {args.out / START_STATES_FILE} and {OPTION_DEMOS_FILE}; demos replay "
        f"through gym.make ({time.perf_counter() - t0:.1f}s)"
    )


if __name__ == "__main__":
    main()
