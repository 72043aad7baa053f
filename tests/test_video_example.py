"""examples/record_option_videos.py writes a playable success and failure video per domain."""

from __future__ import annotations

import pytest

from tests.test_examples import load

iio = pytest.importorskip("imageio.v3", reason="the video extra")


@pytest.mark.parametrize(
    "domain",
    [
        "four_rooms",
        "montezuma",
        pytest.param("ant_maze", marks=pytest.mark.slow),
        pytest.param("door", marks=pytest.mark.slow),
        pytest.param("lever", marks=pytest.mark.slow),
        pytest.param("slide", marks=pytest.mark.slow),
    ],
)
def test_record_option_videos(domain: str, tmp_path) -> None:
    mod = load("record_option_videos")
    videos = mod.main(mod.Config(domains=[domain], out=str(tmp_path), size=96, ant_horizon=20))[
        domain
    ]
    assert [v.success for v in videos] == [True, False]
    for v in videos:
        frames = list(iio.imiter(v.path))
        assert v.steps <= len(frames) <= v.steps + 1  # reset frame + steps (see test_videos)
        assert frames[0].std() > 10
