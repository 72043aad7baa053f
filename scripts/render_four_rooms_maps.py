"""Draw an accuracy run's initiation decisions on FourRooms over the rendered MiniGrid grid.

One panel per option: MiniGrid's own rendering of the layout (tile size 8, scaled up), each start
state's cell tinted by the learned decision X of the run's last episode against the outcome Y
of that episode's rollout: green = admitted and succeeded, red = admitted but failed, blue =
refused but it would have succeeded; untinted = refused and failed, or not rolled out (a run with
a start-state stride scores every k-th start state only). The option's goal cell is
outlined in yellow.

    python scripts/render_four_rooms_maps.py --run runs/w0        # a finished `initsets accuracy`
    python scripts/render_four_rooms_maps.py --episodes 5          # runs a short one first
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parents[1]
TINTS = {
    (True, True): (40, 200, 60),
    (True, False): (230, 40, 40),
    (False, True): (40, 120, 255),
}
SCALE = 3


def load_decisions(run: Path) -> tuple[dict, np.ndarray, np.ndarray]:
    """The run's config and its decisions X and outcomes Y, ``[episode, s0, option]``."""
    from sb3_initsets.common.rundir import RunDir

    cfg = json.loads((run / "config.json").read_text())
    old = run / "checkpoint" / "decisions.npz"
    if old.is_file():  # a run of the previous release: X and Y were a plain-array npz there
        with np.load(old, allow_pickle=False) as z:
            return cfg, z["X"], z["Y"]
    state = RunDir(run, cfg, kind="accuracy").read_checkpoint()["state"]
    return cfg, np.asarray(state["X"]), np.asarray(state["Y"])


def draw_maps(cfg: dict, X: np.ndarray, Y: np.ndarray, *, episode: int = -1) -> Image.Image:
    import gymnasium as gym

    import gym_options  # noqa: F401
    from sb3_initsets.experiments.accuracy import scored_pairs

    env = gym.make(cfg["env_id"], **cfg.get("env_kwargs", {}))
    d = env.unwrapped
    # the pairs the run rolled out and scored (a start-state stride skips the others)
    valid = scored_pairs(d)
    valid[np.arange(len(d.start_states)) % int(cfg.get("start_state_stride", 1)) != 0] = False
    tile = 8
    grid = d.grid.render(tile, agent_pos=(-1, -1), agent_dir=None)  # MiniGrid's own drawing
    base = Image.fromarray(grid).resize(
        (grid.shape[1] * SCALE, grid.shape[0] * SCALE), Image.NEAREST
    )
    t = tile * SCALE
    panels = []
    for o, option in enumerate(d.options):
        img = base.convert("RGBA")
        overlay = Image.new("RGBA", img.size, (0, 0, 0, 0))
        draw = ImageDraw.Draw(overlay)
        for s0, snap in enumerate(d.start_states):
            if not valid[s0, o]:
                continue
            tint = TINTS.get((bool(X[episode, s0, o]), bool(Y[episode, s0, o])))
            if tint is not None:
                x, y = snap.state.agent_pos
                draw.rectangle(
                    [x * t + 1, y * t + 1, (x + 1) * t - 2, (y + 1) * t - 2], fill=(*tint, 170)
                )
        gx, gy = option.info["cell"]
        draw.rectangle(
            [gx * t, gy * t, (gx + 1) * t - 1, (gy + 1) * t - 1],
            outline=(255, 230, 0, 255),
            width=3,
        )
        img = Image.alpha_composite(img, overlay)
        label = ImageDraw.Draw(img)
        scored = valid[:, o]
        acc = float((X[episode, scored, o] == Y[episode, scored, o]).mean())
        label.rectangle([0, 0, img.width, 16], fill=(0, 0, 0, 255))
        label.text((4, 2), f"{option.name}: accuracy {acc:.2f}", fill=(255, 255, 255, 255))
        panels.append(np.asarray(img.convert("RGB")))
    env.close()
    return Image.fromarray(np.concatenate(panels, axis=1))


def main(argv: Sequence[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, default=None, help="an `initsets accuracy` run directory")
    p.add_argument("--episodes", type=int, default=5, help="without --run: episodes of a new run")
    p.add_argument("--method", default="weighted", help="without --run: its method")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "four_rooms_maps.png")
    a = p.parse_args(argv)
    run = a.run
    if run is None:
        from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy

        run = Path(tempfile.mkdtemp(prefix="four-rooms-run-"))
        run_accuracy(AccuracyConfig(method=a.method, episodes=a.episodes), run, progress=False)
    cfg, X, Y = load_decisions(run)
    img = draw_maps(cfg, X, Y)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    img.quantize(colors=64, method=Image.Quantize.MEDIANCUT).save(a.out, optimize=True)
    print(f"{cfg['method']}, episode {len(X)}: wrote {a.out} ({a.out.stat().st_size // 1024} KiB)")
    return a.out


if __name__ == "__main__":
    main()
