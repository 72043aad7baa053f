"""Long checks (``make test-slow``, excluded from CI): the default experiment's headline result."""

from __future__ import annotations

import pytest

from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy


@pytest.mark.slow
def test_weighted_beats_binary_on_fourrooms() -> None:
    """docs/results.md: after 20 episodes the weighted classifier is more accurate (seed 0)."""
    acc = {}
    for method in ("binary", "weighted"):
        res = run_accuracy(AccuracyConfig(method=method, episodes=20, seed=0), None, progress=False)
        acc[method] = float((res.X[-1] == res.Y[-1]).mean())
        assert res.Y[-1].mean() > 0.2  # the option policy has learned to reach some centres
    assert acc["weighted"] > acc["binary"] + 0.02, acc
