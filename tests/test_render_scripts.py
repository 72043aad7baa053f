"""The scripts that render the docs' pictures, each run on a small sample."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

SCRIPTS = Path(__file__).parents[1] / "scripts"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"scripts_{name}", SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow  # a second robosuite build (test_rendering renders Door in the default suite)
def test_manipulation_gallery(tmp_path) -> None:
    mod = load("render_manipulation_gallery")
    out = mod.main(
        ["--tasks", "door", "--per-task", "2", "--size", "64", "--out", str(tmp_path / "g.png")]
    )
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (64, 128, 3)
    left, right = img[16:, :64].astype(int), img[16:, 64:].astype(int)
    assert left.std() > 10 and np.abs(left - right).mean() > 1  # two different grasps rendered


def test_maze_initiation_sets(tmp_path) -> None:
    mod = load("render_maze_initiation")
    img, stats = mod.render_initiation_sets(
        goals=[(0.0, 0.0), (20.0, 20.0)], samples=16, radius=0.8, horizon=2, fits=3, size=96
    )
    assert img.size == (96, 96)
    for goal, s in zip([(0.0, 0.0), (20.0, 20.0)], stats.values()):
        # two random steps barely move the ant: success is being within the 0.5 m tolerance
        dist = np.linalg.norm(s["starts"] - np.array(goal), axis=1)
        assert np.all(s["success"][dist < 0.4]) and not np.any(s["success"][dist > 0.7])
        assert s["samples"] == 16 and s["success"].any() and s["area_m2"] > 0
    with pytest.raises(TypeError, match="is not a maze domain this script can draw"):
        mod.maze_domain("InitSet-FourRooms-Symbolic-v0", 32)
    # a goal inside a wall cell is refused (starts around it would be drawn forever)
    with pytest.raises(ValueError, match=r"goal \(8.0, 0.0\) is not in an open cell"):
        mod.render_initiation_sets(goals=[(8.0, 0.0)], samples=1, horizon=1, fits=1, size=32)


def test_point_maze_straight_line_option_and_a_dsc_map(tmp_path) -> None:
    mod = load("render_maze_initiation")
    # starts in the goal's own open cell (4 x 4, no wall in between) all reach it in a straight line
    img, stats = mod.render_initiation_sets(
        "InitSet-PointMediumMaze-v0",
        goals=[(0.0, 0.0)],
        samples=6,
        radius=1.5,
        horizon=60,
        fits=2,
        size=64,
        policy="straight",
    )
    (s,) = stats.values()
    assert img.size == (64, 64) and s["success"].all()
    with pytest.raises(ValueError, match="drives the point mass only"):
        mod.render_initiation_sets(
            goals=[(0.0, 0.0)], samples=1, horizon=1, fits=1, size=32, policy="straight"
        )
    # a DSC run's map: option 0 holds the states left of x = 10, option 1 everything
    xy = np.array([[0.0, 0.0], [4.0, 0.0], [16.0, 0.0], [20.0, 20.0]], np.float32)
    prob = np.array([[0.9, 0.9, 0.1, 0.1], [0.8, 0.8, 0.8, 0.8]], np.float32)
    npz = tmp_path / "initiation_map.npz"
    np.savez(npz, xy=xy, probabilities=prob, names=np.array(["goal", "dsc_option_1"]))
    img, frac = mod.render_dsc_map("InitSet-PointMediumMaze-v0", npz, size=96)
    assert img.size == (2 * 96, 96) and frac == {"goal": 0.5, "dsc_option_1": 1.0}
    a = np.asarray(img).astype(int)
    d = mod.maze_domain("InitSet-PointMediumMaze-v0", 96)
    (c0, r0), (c2, r2) = d.top_view_pixels(xy[[0, 2]]).round().astype(int)
    d.close()
    red = np.array(mod.COLOURS[0])  # option 0's colour inside its set, grey outside
    assert np.abs(a[r0, c0] - red).sum() < 60 and np.abs(a[r2, c2] - red).sum() > 100
    np.savez(npz, xy=xy, probabilities=prob[:, :2], names=np.array(["goal", "x"]))
    with pytest.raises(ValueError, match="expected \\(options, states\\)"):
        mod.render_dsc_map("InitSet-PointMediumMaze-v0", npz, size=32)


def test_four_rooms_maps(tmp_path) -> None:
    from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy

    mod = load("render_four_rooms_maps")
    cfg = AccuracyConfig(
        method="random", episodes=1, start_state_stride=4, env_kwargs={"horizon": 5}
    )
    run_accuracy(cfg, tmp_path / "run", progress=False)
    config, X, Y = mod.load_decisions(tmp_path / "run")
    img = np.asarray(mod.draw_maps(config, X, Y))
    t = 8 * mod.SCALE
    assert img.shape == (19 * t, 4 * 19 * t, 3)
    # every admitted start state's cell is tinted green or red (about (t - 3)^2 pixels each)
    red_or_green = (np.abs(img[..., 0].astype(int) - img[..., 1]) > 80).sum()
    assert red_or_green > 0.5 * X[-1].sum() * (t - 3) ** 2


def test_four_rooms_maps_read_a_previous_release_run(tmp_path) -> None:
    """Runs of the previous release kept X and Y in a plain-array checkpoint/decisions.npz."""
    import json

    mod = load("render_four_rooms_maps")
    run = tmp_path / "old"
    (run / "checkpoint").mkdir(parents=True)
    cfg = {"env_id": "InitSet-FourRooms-Symbolic-v0", "start_state_stride": 4, "env_kwargs": {}}
    (run / "config.json").write_text(json.dumps(cfg))
    rng = np.random.default_rng(0)
    X, Y = rng.random((2, 260, 4)) < 0.5, rng.random((2, 260, 4)) < 0.5
    np.savez(run / "checkpoint" / "decisions.npz", X=X, Y=Y)
    got_cfg, gx, gy = mod.load_decisions(run)
    assert got_cfg == cfg and np.array_equal(gx, X) and np.array_equal(gy, Y)
    img = np.asarray(mod.draw_maps(got_cfg, gx, gy))
    t = 8 * mod.SCALE
    # only the scored start states (every 4th) are tinted: far fewer than all admitted ones
    tinted = (np.abs(img[..., 0].astype(int) - img[..., 1]) > 80).sum()
    assert 0 < tinted < 0.5 * X[-1].sum() * (t - 3) ** 2


def test_montezuma_start_states_over_a_frame(tmp_path, monkeypatch) -> None:
    mod = load("draw_montezuma")
    monkeypatch.setattr(
        sys, "argv", ["draw_montezuma.py", "--scale", "1", "--out", str(tmp_path / "m.png")]
    )
    mod.main()
    img = np.asarray(Image.open(tmp_path / "m.png").convert("RGB"))
    assert img.shape == (210, 160, 3) and (np.all(img == (0, 255, 0), axis=-1)).sum() > 20
