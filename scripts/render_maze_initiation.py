"""Draw a maze from above with each option's learned initiation set over the scene (Fig. 7 style).

For each option (a goal at an open cell's centre, ``--goals``), start positions are drawn
uniformly within ``--radius`` m of the goal (clear of the walls) and rolled out for
``--horizon`` steps with random actions (no trained walker ships with the library); a start is
positive when the rollout reaches the goal (``goal_reached``). The library's
``InitiationClassifier`` (binary, balanced) is fitted on (x, y) -> outcome, and its predicted
set (probability > 0.5) is painted over the simulator's top view, with the samples as dots
(filled: success) and the goal as a ring. With random actions the learned sets are what such a
policy can reach in H steps: little more than the goal tolerance.

Works for any registered maze id whose domain has ``render_view("top")``,
``top_view_pixels(xy)``, ``snapshot_at(xy)`` and ``cell_centres`` (InitSet-AntMediumMaze-v0;
a point-mass maze with the same methods works unchanged).

    python scripts/render_maze_initiation.py [--env InitSet-AntMediumMaze-v0] [--samples 48]

With ``--dsc-run DIR`` it draws instead the initiation sets a robust-DSC run learned
(``initsets dsc ... --out DIR`` writes ``DIR/initiation_map.npz``: replay states' xy and every
option's initiation probability there): one panel per option, the states inside its
optimistic set (probability > 0.5) painted over the rendered maze, the rest as grey dots.

    python scripts/render_maze_initiation.py --env InitSet-PointMediumMaze-v0 --dsc-run DIR
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from PIL import Image, ImageDraw

import gym_options  # noqa: F401  (registers InitSet-*)

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = ("render_view", "top_view_pixels", "snapshot_at", "cell_centres")
COLOURS = ((230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180))
#: default option goals: open-cell centres (paper frame) along the maze's corridors.
GOALS = ((4.0, 4.0), (12.0, 8.0), (0.0, 16.0), (20.0, 20.0))
LATTICE = 0.25  # metres between the points the classifier is evaluated on


def maze_domain(env_id: str, size: int) -> Any:
    try:
        env = gym.make(env_id, render_mode="rgb_array", width=size, height=size)
    except TypeError as e:  # a domain without a sized camera is no maze this script knows
        raise TypeError(f"{env_id} is not a maze domain this script can draw: {e}") from e
    d = env.unwrapped
    missing = [m for m in REQUIRED if not hasattr(d, m)]
    if missing:
        raise TypeError(f"{env_id} is not a maze domain this script can draw: it lacks {missing}")
    return d


def straight_line(d: Any, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The point mass's scripted option policy: a PD force straight at the goal, walls ignored.

    Only for InitSet-PointMediumMaze (observation: paper-frame x, y, vx, vy; action: the force
    in MuJoCo's x and y, and MuJoCo's y is the paper frame's -y).
    """
    f = 2.0 * (goal - obs[:2]) - 0.5 * obs[2:4]
    return np.clip(np.array([f[0], -f[1]], np.float32), -1.0, 1.0)


POLICIES = ("random", "straight")


def outcomes(
    d: Any,
    goal: np.ndarray,
    *,
    samples: int,
    radius: float,
    horizon: int,
    rng: np.random.Generator,
    policy: str = "random",
) -> tuple[np.ndarray, np.ndarray]:
    """Rollouts of ``policy`` from starts near ``goal``: (starts [N, 2], success [N])."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; choose from {list(POLICIES)}")
    if policy == "straight" and type(d).__name__ != "PointMediumMazeEnv":
        raise ValueError(
            f"policy 'straight' drives the point mass only, not {type(d).__name__}: "
            "use --policy random"
        )
    if not _open(d, goal):  # starts would be drawn around a wall forever
        raise ValueError(
            f"goal {tuple(float(v) for v in goal)} is not in an open cell; "
            f"choose one of env.unwrapped.cell_centres, e.g. {tuple(d.cell_centres[0])}"
        )
    starts, success = [], []
    while len(starts) < samples:
        xy = goal + rng.uniform(-radius, radius, 2)
        if not _open(d, xy):  # inside or touching a wall: draw again
            continue
        snap = d.snapshot_at(xy)
        obs, _ = d.reset(options={"start_state": snap})
        ok = bool(d.goal_reached(d.achieved_goal(), goal))
        for _ in range(horizon):
            if ok:
                break
            a = d.action_space.sample() if policy == "random" else straight_line(d, obs, goal)
            obs, *_ = d.step(a)
            ok = bool(d.goal_reached(d.achieved_goal(), goal))
        starts.append(xy)
        success.append(ok)
    return np.array(starts, np.float32), np.array(success)


def _open(d: Any, xy: np.ndarray) -> bool:
    try:
        d.snapshot_at(xy)
    except ValueError:
        return False
    return True


def fit_initiation_set(starts: np.ndarray, success: np.ndarray, *, seed: int, fits: int):
    from gymnasium import spaces

    from sb3_initsets.learners.classifiers import InitiationClassifier

    box = spaces.Box(-10.0, 30.0, (2,), np.float32)
    clf = InitiationClassifier(box, box, seed=seed, epochs=3, batch_size=64)
    clf.add(starts, np.zeros_like(starts), success)
    for _ in range(fits):
        clf.fit()
    return clf


def render_initiation_sets(
    env_id: str = "InitSet-AntMediumMaze-v0",
    goals: Sequence[Sequence[float]] = GOALS,
    *,
    samples: int = 48,
    radius: float = 2.0,
    horizon: int = 25,
    fits: int = 40,
    size: int = 480,
    seed: int = 0,
    policy: str = "random",
    panels: bool = False,
) -> tuple[Image.Image, dict[str, Any]]:
    """The picture and, per option, the sampled starts, outcomes and the predicted set's area.

    The predicted set is drawn (and its area counted) only within ``radius`` of the goal, where
    the starts were sampled: the classifier knows nothing of the maze beyond. ``panels``: one
    copy of the scene per option, side by side (for sets that overlap), else all on one.
    """
    d = maze_domain(env_id, size)
    d.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    d.reset(seed=seed, options={"start_state": d.snapshot_at(d.cell_centres[0])})
    img = Image.fromarray(d.render_view("top")).convert("RGBA")
    overlays = [Image.new("RGBA", img.size, (0, 0, 0, 0))]
    lo, hi = d.cell_centres.min(0) - 2.0, d.cell_centres.max(0) + 2.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], LATTICE), np.arange(lo[1], hi[1], LATTICE))
    lattice = np.stack([gx.ravel(), gy.ravel()], -1).astype(np.float32)
    lattice = lattice[[_open(d, xy) for xy in lattice]]
    px_per_m = float((d.top_view_pixels([[1.0, 0.0]]) - d.top_view_pixels([[0.0, 0.0]]))[0, 0])
    half = LATTICE / 2 * px_per_m  # half a lattice step, in pixels
    stats: dict[str, Any] = {}
    for k, goal in enumerate(np.asarray(goals, np.float32)):
        if panels and k > 0:
            overlays.append(Image.new("RGBA", img.size, (0, 0, 0, 0)))
        draw = ImageDraw.Draw(overlays[-1])
        c = COLOURS[k % len(COLOURS)]
        starts, ok = outcomes(
            d, goal, samples=samples, radius=radius, horizon=horizon, rng=rng, policy=policy
        )
        clf = fit_initiation_set(starts, ok, seed=seed + k, fits=fits)
        near = lattice[np.abs(lattice - goal).max(1) <= radius]  # the sampled square
        inside = near[clf.predict(near)]
        for col, row in d.top_view_pixels(inside):
            draw.rectangle([col - half, row - half, col + half, row + half], fill=(*c, 110))
        for (col, row), s in zip(d.top_view_pixels(starts), ok):
            draw.ellipse(
                [col - 2.5, row - 2.5, col + 2.5, row + 2.5],
                outline=(*c, 255),
                fill=(*c, 255) if s else None,
            )
        (col, row) = d.top_view_pixels(goal[None])[0]
        r = 0.5 * px_per_m  # the goal tolerance, 0.5 m
        draw.ellipse([col - r, row - r, col + r, row + r], outline=(255, 255, 255, 255), width=2)
        name = f"({goal[0]:g}, {goal[1]:g})"
        stats[name] = {
            "successes": int(ok.sum()),
            "samples": len(ok),
            "area_m2": float(len(inside) * LATTICE**2),
            "starts": starts,
            "success": ok,
        }
    d.close()
    out = Image.new("RGB", (img.width * len(overlays), img.height))
    for k, overlay in enumerate(overlays):
        out.paste(Image.alpha_composite(img, overlay).convert("RGB"), (k * img.width, 0))
    return out, stats


def render_dsc_map(
    env_id: str, npz: str | Path, *, size: int = 320, threshold: float = 0.5
) -> tuple[Image.Image, dict[str, float]]:
    """A DSC run's ``initiation_map.npz`` over the rendered maze: one panel per option.

    Returns the picture and, per option name, the fraction of the sampled states inside its set.
    """
    data = np.load(npz, allow_pickle=False)
    xy, prob, names = data["xy"], data["probabilities"], [str(n) for n in data["names"]]
    if prob.shape != (len(names), len(xy)):
        raise ValueError(
            f"{npz}: probabilities have shape {prob.shape}, expected (options, states) = "
            f"({len(names)}, {len(xy)}); is this an initiation_map.npz written by `initsets dsc`?"
        )
    d = maze_domain(env_id, size)
    d.reset(seed=0, options={"start_state": d.snapshot_at(d.cell_centres[0])})
    scene = Image.fromarray(d.render_view("top")).convert("RGBA")
    pts = d.top_view_pixels(xy) if len(xy) else np.zeros((0, 2))
    d.close()
    panels, frac = [], {}
    for i, name in enumerate(names):
        overlay = Image.new("RGBA", scene.size, (0, 0, 0, 0))
        draw = ImageDraw.Draw(overlay)
        c = COLOURS[i % len(COLOURS)]
        inside = prob[i] > threshold
        for (col, row), k in zip(pts, inside):
            r = 2.0 if k else 1.0
            fill = (*c, 230) if k else (200, 200, 200, 160)
            draw.ellipse([col - r, row - r, col + r, row + r], fill=fill)
        draw.text((4, 4), name, fill=(255, 255, 255, 255))
        panels.append(Image.alpha_composite(scene, overlay).convert("RGB"))
        frac[name] = float(inside.mean()) if len(inside) else 0.0
    out = Image.new("RGB", (size * len(panels), size))
    for i, im in enumerate(panels):
        out.paste(im, (i * size, 0))
    return out, frac


def main(argv: Sequence[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="InitSet-AntMediumMaze-v0")
    p.add_argument("--samples", type=int, default=48, help="start positions per option")
    p.add_argument("--horizon", type=int, default=25)
    p.add_argument("--fits", type=int, default=40, help="classifier refits (3 epochs each)")
    p.add_argument("--size", type=int, default=480)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--goals",
        nargs="+",
        type=lambda v: tuple(float(x) for x in v.split(",")),
        default=GOALS,
        help="option goals as x,y (paper frame), e.g. 20,12 8,16",
    )
    p.add_argument("--radius", type=float, default=2.0, help="starts within this of each goal")
    p.add_argument(
        "--policy",
        choices=POLICIES,
        default="random",
        help="option policy: random actions, or (point maze only) a force straight at the goal",
    )
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "ant_maze_initiation.png")
    p.add_argument("--panels", action="store_true", help="one panel per option")
    p.add_argument("--dsc-run", type=Path, help="draw this `initsets dsc` run's learned sets")
    a = p.parse_args(argv)
    if a.dsc_run is not None:
        img, frac = render_dsc_map(a.env, a.dsc_run / "initiation_map.npz", size=a.size)
        a.out.parent.mkdir(parents=True, exist_ok=True)
        img.quantize(colors=192, method=Image.Quantize.MEDIANCUT).save(a.out, optimize=True)
        for name, f in frac.items():
            print(f"{name}: {100 * f:.0f}% of the run's sampled states inside its set")
        print(f"wrote {a.out} ({a.out.stat().st_size // 1024} KiB)")
        return a.out
    img, stats = render_initiation_sets(
        a.env,
        a.goals,
        samples=a.samples,
        radius=a.radius,
        horizon=a.horizon,
        fits=a.fits,
        size=a.size,
        seed=a.seed,
        policy=a.policy,
        panels=a.panels,
    )
    out = a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    img.quantize(colors=192, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    for name, s in stats.items():
        print(
            f"option to {name}: {s['successes']}/{s['samples']} starts succeed, set {s['area_m2']:.1f} m^2"
        )
    print(f"wrote {out} ({out.stat().st_size // 1024} KiB)")
    return out


if __name__ == "__main__":
    main()
