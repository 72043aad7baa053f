"""The FourRooms ground-truth demo (BFS vs random controllers) and its CLI."""

from __future__ import annotations

import numpy as np

from sb3_initsets.cli import main
from sb3_initsets.experiments.controllers import four_rooms_controller_success


def test_bfs_succeeds_everywhere_random_rarely() -> None:
    res = four_rooms_controller_success(seed=0)  # also cross-checks 40 pairs against the env
    assert res.success["bfs"].shape == (260, 4)
    assert res.success["bfs"].all()  # every centre is within 50 steps of every cell
    rand = res.success["random"].mean()
    assert 0.0 < rand < 0.2
    # a random walk succeeds mostly from inside or next to the target room
    assert res.success["random"][:, 0].sum() > 0


def test_seed_reproducible() -> None:
    a = four_rooms_controller_success(seed=1, check_with_env=False)
    b = four_rooms_controller_success(seed=1, check_with_env=False)
    np.testing.assert_array_equal(a.success["random"], b.success["random"])


def test_cli_demo(capsys) -> None:
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "top_left" in out and "bfs" in out and "random" in out
