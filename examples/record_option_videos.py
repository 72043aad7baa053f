"""Record a successful and a failed option rollout per domain as MP4 videos.

Each domain is made with ``render_mode="rgb_array"`` and its rollouts are recorded by
Gymnasium's ``RecordVideo`` (through ``sb3_initsets.experiments.videos.record_rollouts``).
The policies are scripted, so the outcome is known before you watch:

- FourRooms: shortest-path actions to the room centre (success) / turning on the spot (failure);
- Montezuma: the shipped demo that fetches the key (success) / standing still from the same
  start (failure at the horizon);
- Ant maze: a start on the goal (success at the first step: no trained walker ships with the
  library) / random torques far from it (failure at the horizon);
- Door, Lever, Slide: ``scripted_action`` pulls the handle (success) / opening the gripper
  lets go of it (failure: contact lost).

    python examples/record_option_videos.py --out runs/videos
    python examples/record_option_videos.py --domains four_rooms door --out runs/videos

Needs ``initsets[video]`` (in ``all``) and, for the MuJoCo domains, EGL or OSMesa (the README's
commands install OSMesa on Debian as root).

The MuJoCo domains print the same kind of lines as the two measured here.

Expected output (``--domains four_rooms montezuma``, 68 s on 2 loaded shared cores):

    four_rooms: top_left from s0=20: 4 steps -> runs/videos/four_rooms/four_rooms-s20-top_left-success.mp4
    four_rooms: top_left from s0=259: 50 steps -> runs/videos/four_rooms/four_rooms-s259-top_left-failure.mp4
    montezuma: get_key from s0=28: 8 steps -> runs/videos/montezuma/montezuma-s28-get_key-success.mp4
    montezuma: get_key from s0=28: 200 steps -> runs/videos/montezuma/montezuma-s28-get_key-failure.mp4
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

import gym_options  # noqa: F401  (registers InitSet-*)
from sb3_initsets.experiments.videos import RolloutVideo, record_rollouts

DOMAINS = ("four_rooms", "montezuma", "ant_maze", "door", "lever", "slide")


@dataclass
class Config:
    domains: list[str] = field(default_factory=lambda: list(DOMAINS))
    """Which domains to record (any of DOMAINS)."""
    out: str = "runs/videos"
    """Where the MP4s go, one sub-folder per domain."""
    size: int = 256
    """Frame width and height of the MuJoCo domains (FourRooms and Montezuma have fixed sizes)."""
    ant_horizon: int = 100
    """Horizon of the Ant's failed rollout (every frame costs a software-rendered image)."""


def _four_rooms(cfg: Config):
    env = gym.make("InitSet-FourRooms-Symbolic-v0", render_mode="rgb_array")
    d = env.unwrapped
    option = 0  # top_left
    dist = d.distances_to(tuple(d.options[option].info["cell"]))

    def shortest_path(_batch):
        return d.greedy_actions(dist, np.array([[*d.agent_cell, d.agent_dir]]))

    far = max(
        range(len(d.start_states)), key=lambda i: dist[(*d.start_states[i].state.agent_pos, 0)]
    )
    near = 20  # a cell of the top-left room
    return env, [shortest_path, lambda _b: np.array([0])], [(near, option), (far, option)]


def _montezuma(cfg: Config):
    from gym_options.domains.montezuma import load_option_demos

    env = gym.make("InitSet-MontezumaRevenge-v0", render_mode="rgb_array")
    demo = load_option_demos()["get_key"]
    start = int(demo["start_state"])
    return env, [_open_loop(demo["actions"]), _open_loop([])], [(start, "get_key")] * 2


def _open_loop(actions: list[int]):
    it = iter(actions)
    return lambda _batch: np.array([next(it, 0)])


def _ant_maze(cfg: Config):
    env = gym.make(
        "InitSet-AntMediumMaze-v0",
        render_mode="rgb_array",
        width=cfg.size,
        height=cfg.size,
        camera_name="top",
        horizon=cfg.ant_horizon,
    )
    d = env.unwrapped
    rng = np.random.default_rng(0)
    on_goal, far = d.snapshot_at((20.0, 20.0)), d.snapshot_at((0.0, 0.0))
    random_torques = lambda _b: rng.uniform(-1, 1, (1, 8)).astype(np.float32)  # noqa: E731
    return env, [random_torques, random_torques], [(on_goal, 0), (far, 0)]


def _manipulation(task: str):
    def build(cfg: Config):
        from gym_options.domains.manipulation import scripted_action

        env = gym.make(
            f"InitSet-{task.capitalize()}-v0",
            render_mode="rgb_array",
            width=cfg.size,
            height=cfg.size,
        )
        d = env.unwrapped

        def pull(_batch):
            return scripted_action(d)[None]

        def let_go(_batch):
            a = scripted_action(d)
            a[-1] = -1.0  # open the gripper
            return a[None]

        return env, [pull, let_go], [(0, 0), (0, 0)]

    return build


BUILDERS = {
    "four_rooms": _four_rooms,
    "montezuma": _montezuma,
    "ant_maze": _ant_maze,
    **{t: _manipulation(t) for t in ("door", "lever", "slide")},
}


def main(cfg: Config) -> dict[str, list[RolloutVideo]]:
    unknown = [d for d in cfg.domains if d not in BUILDERS]
    if unknown:
        raise ValueError(f"Unknown domains {unknown}; choose from {list(DOMAINS)}")
    out: dict[str, list[RolloutVideo]] = {}
    for name in cfg.domains:
        env, policies, pairs = BUILDERS[name](cfg)
        out[name] = record_rollouts(
            lambda env=env: env, policies, pairs, Path(cfg.out) / name, name_prefix=name
        )
        for v in out[name]:
            print(f"{name}: {v.option} from s0={v.start_state}: {v.steps} steps -> {v.path}")
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--domains", nargs="+", default=list(DOMAINS), choices=DOMAINS)
    p.add_argument("--out", default=Config.out)
    p.add_argument("--size", type=int, default=Config.size)
    a = p.parse_args()
    main(Config(domains=a.domains, out=a.out, size=a.size))
