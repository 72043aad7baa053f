"""Rollout videos: record chosen option rollouts with Gymnasium's ``RecordVideo``.

- :func:`record_rollouts`: one MP4 per ``(start_state, option)`` pair, run with a given policy
  on a domain built with ``render_mode="rgb_array"``; the file name says the outcome.
- :func:`pick_pairs`: a few pairs worth watching from an Algorithm-1 sweep's outcomes (per
  option, a start state where it succeeded and one where it failed).
- :func:`record_episode_videos`: the accuracy experiment's hook (``AccuracyConfig.video_episodes``).

Needs the ``video`` extra (moviepy + imageio-ffmpeg, which ships an ffmpeg binary).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from gym_options.domain import find_domain
from gym_options.errors import require
from gym_options.snapshots.base import Snapshot
from gym_options.wrappers import FixedSampler, OptionExecution

__all__ = ["RolloutVideo", "record_rollouts", "pick_pairs", "record_episode_videos"]

#: a batch policy ``{key: [N, ...]} -> [N] actions`` (what BatchRollouts and GoalPolicy use).
ActFn = Callable[[dict[str, np.ndarray]], np.ndarray]


@dataclass(frozen=True)
class RolloutVideo:
    """One recorded rollout: where the file is and what happened."""

    path: Path
    start_state: int
    option: str
    success: bool
    steps: int


def record_rollouts(
    make_domain: Callable[[], gym.Env],
    act: ActFn | Sequence[ActFn],
    pairs: Sequence[tuple[int | Snapshot, int | str]],
    video_dir: str | os.PathLike,
    *,
    name_prefix: str = "rollout",
    fps: int | None = None,
) -> list[RolloutVideo]:
    """Roll out each ``(start_state, option)`` pair once with ``act`` and save it as an MP4.

    Args:
        make_domain: builds the env (an options domain or a view of one) with
            ``render_mode="rgb_array"``, e.g. ``lambda: gym.make(id, render_mode="rgb_array")``.
        act: the policy, called on a batch of one HER-style observation; or one policy per
            pair (e.g. a scripted controller that succeeds and one that fails). A policy may
            read the domain's state: build the env first and pass ``lambda: env``. The env is
            closed at the end.
        pairs: start state (index into S0, or a Snapshot) and option (index or name).
        video_dir: where the videos go (created).
        name_prefix: file names are ``{prefix}-s{start}-{option}-{success|failure}.mp4``
            (``s-1`` for a Snapshot off S0).
        fps: frames per second (default: the env's ``metadata["render_fps"]``).

    Raises:
        ValueError: the env does not render ``rgb_array`` frames.
    """
    require("moviepy", "video")
    from gymnasium.wrappers import RecordVideo

    acts = list(act) if isinstance(act, Sequence) else [act] * len(pairs)
    if len(acts) != len(pairs):
        raise ValueError(f"{len(acts)} policies for {len(pairs)} pairs: pass one, or one per pair")

    domain = find_domain(make_domain())
    if domain.render_mode != "rgb_array":
        raise ValueError(
            f"record_rollouts needs an env made with render_mode='rgb_array', got "
            f"render_mode={domain.render_mode!r}; pass e.g. "
            "lambda: gym.make(env_id, render_mode='rgb_array')"
        )
    out = Path(video_dir)
    out.mkdir(parents=True, exist_ok=True)
    # RecordVideo warns about any existing folder: it records into a fresh one, moved from
    tmp_root = Path(tempfile.mkdtemp(prefix=".recording-", dir=out))
    tmp_dir = tmp_root / "videos"  # not created yet
    view = OptionExecution(domain, sampler=FixedSampler())
    env = RecordVideo(
        view,
        str(tmp_dir),
        episode_trigger=lambda _: True,
        name_prefix=f"{name_prefix}-tmp",
        fps=fps,
        disable_logger=True,
    )
    videos = []
    try:
        for episode, (start, option) in enumerate(pairs):
            o = domain.option_index(option)
            obs, info = env.reset(options={"option": o, "start_state": start})
            steps, done, success = 0, False, False
            while not done:
                batch = {k: np.asarray(v)[None] for k, v in obs.items()}
                action = np.asarray(acts[episode](batch))[0]
                obs, _, term, trunc, info = env.step(action)
                steps, done = steps + 1, term or trunc
                success = bool(info.get("is_success", False))
            env.stop_recording()  # writes the file now (RecordVideo waits for the next reset)
            tmp = tmp_dir / f"{name_prefix}-tmp-episode-{episode}.mp4"
            s0 = int(info.get("start_state", start if isinstance(start, int) else -1))
            name = domain.options[o].name
            path = out / f"{name_prefix}-s{s0}-{name}-{'success' if success else 'failure'}.mp4"
            tmp.replace(path)
            videos.append(RolloutVideo(path, s0, name, success, steps))
    finally:
        env.close()
        shutil.rmtree(tmp_root, ignore_errors=True)
    return videos


def pick_pairs(
    pairs: Sequence[tuple[int, int]], success: Sequence[bool], *, per_option: int = 1
) -> list[tuple[int, int]]:
    """Up to ``per_option`` successful and as many failed pairs per option, spread over S0.

    ``success[i]`` is the outcome of ``pairs[i]`` (e.g. one Algorithm-1 sweep's Y).
    """
    if len(pairs) != len(success):
        raise ValueError(f"{len(pairs)} pairs but {len(success)} outcomes")
    chosen: list[tuple[int, int]] = []
    for option in sorted({o for _, o in pairs}):
        for outcome in (True, False):
            mine = [p for p, y in zip(pairs, success) if p[1] == option and bool(y) == outcome]
            if mine:  # evenly spaced over the option's start states with this outcome
                idx = np.linspace(0, len(mine) - 1, min(per_option, len(mine))).round()
                chosen.extend(mine[int(i)] for i in dict.fromkeys(idx.astype(int)))
    return chosen


def record_episode_videos(
    env_id: str,
    env_kwargs: dict[str, Any],
    act: ActFn,
    pairs: Sequence[tuple[int, int]],
    success: Sequence[bool],
    video_dir: str | os.PathLike,
) -> list[RolloutVideo]:
    """The accuracy experiment's videos after an episode: :func:`pick_pairs` then record them."""
    make = lambda: gym.make(env_id, render_mode="rgb_array", **env_kwargs)  # noqa: E731
    return record_rollouts(make, act, pick_pairs(pairs, success), video_dir, name_prefix="rollout")
