"""Draw the first room of Montezuma's Revenge with the start states S0 and the five goal regions.

Each S0 state is drawn where the player's feet are (``ram_to_pixel``: column x + 2.5, row
327 - y) with its index; each goal region is the box of feet positions within
``GOAL_TOLERANCE`` of the option's target, drawn with the sprite's height above it so the box
covers the player. The key option's region is the key sprite. Writes docs/img/montezuma_s0.png.

    python scripts/draw_montezuma.py [--scale 4] [--out docs/img/montezuma_s0.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from gym_options.domains.montezuma import (
    GOAL_TOLERANCE,
    OPTION_TARGETS,
    RAM,
    START_STATES_FILE,
    MontezumaRevengeEnv,
    ram_to_pixel,
)

ROOT = Path(__file__).resolve().parents[1]
SPRITE_HEIGHT = 20
COLOURS = {
    "left_door": (255, 80, 80),
    "right_door": (80, 160, 255),
    "bottom_right": (255, 160, 0),
    "bottom_left": (200, 80, 255),
    "get_key": (255, 255, 0),
}
KEY_RGB = (232, 204, 99)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scale", type=int, default=4)
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "montezuma_s0.png")
    args = p.parse_args()
    s = args.scale

    env = MontezumaRevengeEnv(start_states=(), render_mode="rgb_array")
    env.reset(seed=0)
    rgb = env.render()
    # the new game's player (x=77, y=235) would hide S0 markers: paint its 8x20 sprite black
    rgb = rgb.copy()
    x, y = env.player_xy
    rgb[308 - y : 328 - y, x - 2 : x + 8] = 0
    img = Image.fromarray(rgb).resize((rgb.shape[1] * s, rgb.shape[0] * s), Image.NEAREST)
    draw = ImageDraw.Draw(img)

    with np.load(ROOT / "gym_options" / "data" / START_STATES_FILE) as z:
        ram = z["ram"]
    tx, ty = GOAL_TOLERANCE
    for name, (x, y, key) in OPTION_TARGETS.items():
        c = COLOURS[name]
        if key:  # the key sprite (key-coloured pixels left of x = 30, rows 90..125)
            mask = np.all(rgb == KEY_RGB, axis=-1)
            mask[:90], mask[125:], mask[:, 30:] = False, False, False
            rows, cols = np.nonzero(mask)
            box = (cols.min() - 1, rows.min() - 1, cols.max() + 2, rows.max() + 2)
        else:
            (c0, c1), (r0, r1) = ram_to_pixel(
                np.array([x - tx, x + tx]), np.array([y + ty, y - ty])
            )
            box = (c0 - 4, r0 - SPRITE_HEIGHT, c1 + 4, r1)
        draw.rectangle([v * s for v in box], outline=c, width=max(2, s // 2))
        draw.text((box[0] * s + 2, box[1] * s - 12), name, fill=c)
    cols, rows = ram_to_pixel(ram[:, RAM["x"]].astype(float), ram[:, RAM["y"]].astype(float))
    for i, (cx, cy) in enumerate(zip(cols, rows)):
        r = 1.5 * s / 2
        draw.ellipse([cx * s - r, cy * s - r, cx * s + r, cy * s + r], fill=(0, 255, 0))
        if i % 2 == 0:  # label every other state to keep it readable
            draw.text((cx * s - 4, cy * s + 3 + (i // 2 % 2) * 9), str(i), fill=(255, 255, 255))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    img.save(args.out)
    print(f"wrote {args.out} ({len(ram)} start states)")


if __name__ == "__main__":
    main()
