"""Render a gallery of manipulation start states: one row per task, a sample of its 250 grasps.

Each tile is the simulator's own frame (robosuite's ``frontview`` camera through the domain's
``render_mode="rgb_array"``) of a start state, evenly spaced over S0 (50 grasps x 5 IK
solutions), labelled with its grasp and IK solution. Writes docs/img/manipulation_start_states.png.

    python scripts/render_manipulation_gallery.py [--per-task 6] [--size 200] [--out PATH]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("door", "lever", "slide")
#: per task, the camera and the crop (fractions of the frame: left, top, right, bottom) that
#: frame the arm and the object.
CAMERA = {
    "door": ("frontview", (0.1, 0.1, 0.8, 0.8)),
    "lever": ("frontview", (0.15, 0.15, 0.75, 0.75)),
    "slide": ("frontview", (0.15, 0.15, 0.75, 0.75)),
}


def render_gallery(
    tasks: Sequence[str] = TASKS, *, per_task: int = 6, size: int = 200
) -> Image.Image:
    """The gallery image: ``len(tasks)`` rows of ``per_task`` labelled tiles of ``size`` pixels."""
    from gym_options.domains.manipulation import DoorEnv, LeverEnv, SlideEnv

    classes = {"door": DoorEnv, "lever": LeverEnv, "slide": SlideEnv}
    rows = []
    for task in tasks:
        camera, (x0, t, r, b) = CAMERA[task]
        render = int(round(size / (r - x0)))  # render larger, crop to the interesting part
        env = classes[task](
            render_mode="rgb_array", width=render, height=render, camera_name=camera
        )
        idx = np.linspace(0, len(env.start_states) - 1, per_task).round().astype(int)
        tiles = []
        for i in idx:
            env.reset(options={"start_state": int(i)})
            frame = env.render()
            crop = frame[int(t * render) : int(b * render), int(x0 * render) : int(r * render)]
            tile = Image.fromarray(crop).resize((size, size), Image.LANCZOS)
            draw = ImageDraw.Draw(tile)
            draw.rectangle([0, 0, size, 14], fill=(0, 0, 0))
            draw.text((3, 1), f"{task} #{i}: {env.start_states[i].label}", fill=(255, 255, 255))
            tiles.append(np.asarray(tile))
        env.close()
        rows.append(np.concatenate(tiles, axis=1))
    return Image.fromarray(np.concatenate(rows, axis=0))


def save_small(img: Image.Image, out: Path) -> Path:
    """Save as an optimised 8-bit palette PNG (renders quantise well; docs stay small)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    img.quantize(colors=192, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    return out


def main(argv: Sequence[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    p.add_argument("--per-task", type=int, default=6)
    p.add_argument("--size", type=int, default=200)
    p.add_argument(
        "--out", type=Path, default=ROOT / "docs" / "img" / "manipulation_start_states.png"
    )
    a = p.parse_args(argv)
    out = save_small(render_gallery(a.tasks, per_task=a.per_task, size=a.size), a.out)
    print(f"wrote {out} ({out.stat().st_size // 1024} KiB)")
    return out


if __name__ == "__main__":
    main()
