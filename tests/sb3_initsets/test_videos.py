"""Rollout videos: files that play back with the right number of frames, the experiment flag."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

from sb3_initsets.experiments.videos import pick_pairs, record_rollouts

iio = pytest.importorskip("imageio.v3", reason="the video extra")


def _frames(path) -> np.ndarray:
    return np.stack(list(iio.imiter(path)))


def test_record_rollouts_writes_playable_videos_named_by_outcome(tmp_path) -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0", render_mode="rgb_array")
    d = env.unwrapped
    dist = d.distances_to(d.options[0].info["cell"])

    def shortest_path(_batch):
        return d.greedy_actions(dist, np.array([[*d.agent_cell, d.agent_dir]]))

    turn = lambda _batch: np.array([0])  # noqa: E731
    videos = record_rollouts(
        lambda: env, [shortest_path, turn], [(20, 0), (20, "top_left")], tmp_path
    )
    assert [v.success for v in videos] == [True, False]
    assert videos[1].steps == d.options[0].horizon  # turning in place runs to the horizon
    for v in videos:
        assert v.path.name == f"rollout-s20-top_left-{'success' if v.success else 'failure'}.mp4"
        frames = _frames(v.path)
        # the reset frame, then every step; read back through ffmpeg the 51st frame of the
        # 50-step video goes missing (moviepy's encoder), so one frame of slack
        assert frames.shape[1:] == (152, 152, 3)
        assert v.steps <= len(frames) <= v.steps + 1
        assert frames.std() > 10
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(v.path.name for v in videos)


def test_record_rollouts_refuses_an_env_that_does_not_render(tmp_path) -> None:
    with pytest.raises(
        ValueError, match=re.escape("render_mode='rgb_array', got render_mode=None")
    ):
        record_rollouts(
            lambda: gym.make("InitSet-FourRooms-Symbolic-v0"), lambda b: [0], [(0, 0)], tmp_path
        )


def test_pick_pairs_takes_a_success_and_a_failure_per_option() -> None:
    pairs = [(s, o) for s in range(6) for o in range(2)]
    y = [s < 2 for s, o in pairs]  # successes from s0 0 and 1 only
    assert pick_pairs(pairs, y) == [(0, 0), (2, 0), (0, 1), (2, 1)]
    assert pick_pairs(pairs, y, per_option=2) == [
        (0, 0),
        (1, 0),
        (2, 0),
        (5, 0),
        (0, 1),
        (1, 1),
        (2, 1),
        (5, 1),
    ]
    with pytest.raises(ValueError, match="12 pairs but 3 outcomes"):
        pick_pairs(pairs, y[:3])


def test_accuracy_flag_writes_videos_at_the_chosen_episodes(tmp_path) -> None:
    from sb3_initsets.cli import main as cli_main

    args = ["accuracy", "--method", "random", "--episodes", "2"]
    args += ["--horizon", "6", "--videos", "2", "--out", str(tmp_path)]
    assert cli_main(args) == 0
    assert not (tmp_path / "videos" / "episode_001").exists()
    videos = sorted((tmp_path / "videos" / "episode_002").glob("*.mp4"))
    # 4 options: a success and a failure each where the sweep had both outcomes
    assert 4 <= len(videos) <= 8
    for v in videos:
        assert re.fullmatch(r"rollout-s\d+-\w+-(success|failure)\.mp4", v.name)
        n = len(_frames(v))
        assert 1 <= n <= 7  # reset frame + up to H = 6 steps (ffmpeg may drop the last one)
