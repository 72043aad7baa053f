"""Montezuma checkpoints stay under 400 MB and resume exactly (slow: Montezuma envs are slow)."""

from __future__ import annotations

import pytest

from sb3_initsets.cli import IMAGE_PRESETS
from sb3_initsets.common.rundir import dir_size
from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy

MZ = "InitSet-MontezumaRevenge-v0"


@pytest.mark.slow
def test_montezuma_one_episode_checkpoint_is_small_and_resumes_exactly(tmp_path) -> None:
    preset = {k: v for k, v in IMAGE_PRESETS[MZ].items() if k != "checkpoint_every"}
    kw = dict(env_id=MZ, method="weighted", env_kwargs={"horizon": 10}, **preset)
    run_accuracy(
        AccuracyConfig(episodes=1, checkpoint_every=1, **kw), tmp_path / "a", progress=False
    )
    size = dir_size(tmp_path / "a" / "checkpoint")
    assert size < 400e6, f"{size / 1e6:.0f} MB"
    # resumed for a second episode == two episodes uninterrupted
    run_accuracy(
        AccuracyConfig(episodes=2, checkpoint_every=1, **kw), tmp_path / "a", progress=False
    )
    run_accuracy(
        AccuracyConfig(episodes=2, checkpoint_every=1, **kw), tmp_path / "b", progress=False
    )
    assert (tmp_path / "a" / "metrics.csv").read_text() == (
        tmp_path / "b" / "metrics.csv"
    ).read_text()
