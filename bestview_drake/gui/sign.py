"""The page's messages as a sign in the 3D scene: Meshcat has no text element (and its control
panel starts closed), so the lines are drawn into a texture (Pillow) on a quad mesh (OBJ + MTL +
PNG) that Meshcat shows like any textured mesh, parallel to the page camera's image.

The sign is white, and light red while a message starts with `ERROR_PREFIXES` (a bad setting,
a failed run), so a bad setting shows at a glance.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from pydrake.math import RigidTransform, RotationMatrix

#: Characters per line, the font's size and the line height in texture pixels.
LINE_CHARS, FONT_PX, LINE_PX, MARGIN_PX, WIDTH_PX, HEIGHT_PX = 54, 30, 36, 14, 1024, 1024
#: The sign's width in the scene, metres.
WIDTH_M = 1.4
WHITE, ERROR_RED = (255, 255, 255, 235), (255, 205, 205, 235)
ERROR_PREFIXES = ("bad setting", "error", "plan failed", "inspection failed", "not saved")


def wrap(lines: list[str], width: int = LINE_CHARS) -> list[str]:
    """The lines wrapped at `width` characters (continuations indented)."""
    wrapped = []
    for line in lines:
        wrapped += textwrap.wrap(line, width, subsequent_indent="   ") or [""]
    return wrapped


def is_error(lines: list[str]) -> bool:
    return any(line.startswith(ERROR_PREFIXES) for line in lines)


def sign_image(lines: list[str]) -> tuple[Image.Image, int]:
    """The texture, WIDTH_PX x HEIGHT_PX (powers of two: WebGL 1 renders other sizes black), the
    wrapped lines in black on white (light red with an error) from the top; and the height in
    pixels they use (at most HEIGHT_PX: lines beyond are left out)."""
    rows = wrap(lines)[: (HEIGHT_PX - 2 * MARGIN_PX) // LINE_PX]
    image = Image.new("RGBA", (WIDTH_PX, HEIGHT_PX), ERROR_RED if is_error(lines) else WHITE)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=FONT_PX)
    for i, row in enumerate(rows):
        draw.text((MARGIN_PX, MARGIN_PX + i * LINE_PX), row, fill=(0, 0, 0, 255), font=font)
    return image, 2 * MARGIN_PX + LINE_PX * max(1, len(rows))


def write_sign(folder: Path, stem: str, lines: list[str]) -> Path:
    """Writes STEM.obj (a quad WIDTH_M wide in the sign frame's y-z plane, facing +x, showing the
    texture's used top part), STEM.mtl and STEM.png into folder; returns the OBJ's path."""
    image, used_px = sign_image(lines)
    w = WIDTH_M
    h = w * used_px / WIDTH_PX
    v0 = 1.0 - used_px / HEIGHT_PX
    folder.mkdir(parents=True, exist_ok=True)
    image.save(folder / f"{stem}.png")
    (folder / f"{stem}.mtl").write_text(f"newmtl sign\nKa 1 1 1\nKd 1 1 1\nmap_Kd {stem}.png\n")
    obj = folder / f"{stem}.obj"
    obj.write_text(
        f"mtllib {stem}.mtl\n"
        f"v 0 {-w / 2} {-h / 2}\nv 0 {w / 2} {-h / 2}\nv 0 {w / 2} {h / 2}\nv 0 {-w / 2} {h / 2}\n"
        f"vt 0 {v0}\nvt 1 {v0}\nvt 1 1\nvt 0 1\nvn 1 0 0\nusemtl sign\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    return obj


def sign_pose(p_WG: np.ndarray, facing_W: np.ndarray) -> RigidTransform:
    """X_WG of a sign at p_WG whose +x (its face) points along facing_W (from the point the page's
    camera looks at to its eye: the sign then lies parallel to the image, a rectangle wherever it
    is in the picture) and whose +z is as near the world's up as that allows: the text reads
    upright."""
    x = np.asarray(facing_W, dtype=float)
    x = x / np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0]) - x[2] * x
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), np.asarray(p_WG, dtype=float))
