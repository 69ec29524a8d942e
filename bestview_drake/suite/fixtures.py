"""Fixture kinds and occluders: the assembly around a part, as convex pieces in the frame A.

Frame A (metres, z up): origin at the centre of the fixture's bottom face; the part stands on the
mounting spot at the origin of the xy plane, on the face at z = `Fixture.spot_z`. The fixture's
open side, the side a camera sees the part from, faces -y (as in the demo cell). Every piece is a
box or a cylinder; pieces that stand on the base reach `EMBED` into it so that their union is one
solid (the render mesh), and the pieces themselves are the collision file's convex pieces.

Each kind is a function `kind(size, params, rng) -> Fixture`, sized by the part (`PartSize`: the
radius of its footprint about the z axis of P, whatever its yaw, and its height). `params` are
the kind's parameters; a parameter that is not given is drawn from its range (`RANGES`) by `rng`,
so a seed makes a fixture and other seeds make others of the same kind. Each kind, what hides the
part and its parameters (ranges):

- u_bracket: a back wall (+y), two arms (+-x), a roof over the back, a pillar in front;
  parameters clearance, wall_height, roof_depth, pillar_side.
- shelf: two side panels, a back panel, a board above the part and a second one higher;
  parameters clearance, board_gap, second_board.
- tote: a bin: a floor and four walls, the front (-y) one lower;
  parameters clearance, wall_height, front_wall.
- clamp: two jaws at +-x, a clamp bar across above the part, pillars;
  parameters clearance, jaw_height, bar_gap, bar_width, pillars.
- bolted_plate: upright plates behind (+y) and at one side, a cover plate on them over the back,
  bolt heads; parameters clearance, upright_height, side, bolts, cover_depth.

Occluders (`occluder`) are boxes or posts standing on the base in front of the open side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import trimesh

EMBED = 0.001  # how far a piece reaches into the piece it stands on (m)
BASE_THICKNESS = 0.020
MOUNT_CLEARANCE = 0.0005  # gap between the part's bottom face and the mounting face (m)
_ROUND = 32  # segments of a pillar
_HEX = 6  # a bolt head is a hexagonal prism


@dataclass(frozen=True)
class PartSize:
    """The part's size as a fixture sees it: footprint radius about P's z axis and height (m)."""

    radius: float
    height: float

    @staticmethod
    def of(mesh: trimesh.Trimesh) -> "PartSize":
        vertices = np.asarray(mesh.vertices)
        return PartSize(float(np.max(np.linalg.norm(vertices[:, :2], axis=1))), float(vertices[:, 2].max()))


@dataclass(frozen=True)
class Fixture:
    """A fixture: its convex pieces in A, the height of the mounting face, the parameters used."""

    pieces: list[trimesh.Trimesh]
    spot_z: float
    params: dict[str, float]


def box(lo, hi) -> trimesh.Trimesh:
    """An axis-aligned box between two (3,) corners (m)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def cylinder(x: float, y: float, radius: float, z0: float, z1: float, sections: int = _ROUND) -> trimesh.Trimesh:
    """A vertical cylinder (a prism of `sections` sides) with its axis at (x, y), from z0 to z1."""
    return trimesh.creation.cylinder(radius=radius, height=z1 - z0, sections=sections,
                                     transform=trimesh.transformations.translation_matrix((x, y, (z0 + z1) / 2)))


#: kind -> parameter -> (low, high), the range a missing parameter is drawn from. Lengths in m; an
#: integer parameter (a count, a side) is drawn from the integers low..high.
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "u_bracket": {"clearance": (0.012, 0.022), "wall_height": (1.8, 2.6), "roof_depth": (0.45, 0.7),
                  "pillar_side": (-1, 1)},
    "shelf": {"clearance": (0.015, 0.030), "board_gap": (0.03, 0.06), "second_board": (0, 1)},
    "tote": {"clearance": (0.012, 0.025), "wall_height": (1.7, 2.4), "front_wall": (0.6, 1.0)},
    "clamp": {"clearance": (0.008, 0.015), "jaw_height": (0.8, 1.2), "bar_gap": (0.015, 0.04), "bar_width": (1.3, 1.8),
              "pillars": (1, 2)},
    "bolted_plate": {"clearance": (0.015, 0.030), "upright_height": (1.6, 2.4), "side": (-1, 1), "bolts": (4, 6),
                     "cover_depth": (0.5, 0.8)},
}
_INTEGER = {"pillar_side", "second_board", "pillars", "side", "bolts"}


def draw_params(kind: str, given: dict[str, float], rng: np.random.Generator) -> dict[str, float]:
    """The kind's parameters: those given, the others drawn from RANGES in a fixed order."""
    if kind not in RANGES:
        raise ValueError(f"unknown fixture kind {kind!r}: expected one of {sorted(RANGES)}")
    unknown = set(given) - set(RANGES[kind])
    if unknown:
        raise ValueError(f"fixture {kind}: unknown parameters {sorted(unknown)}: expected {sorted(RANGES[kind])}")
    params = {}
    for name, (low, high) in RANGES[kind].items():
        drawn = int(rng.integers(low, high + 1)) if name in _INTEGER else float(rng.uniform(low, high))
        if name == "pillar_side" or name == "side":
            drawn = -1 if drawn <= 0 else 1
        params[name] = given.get(name, drawn)
    return params


def _base(half_x: float, half_y: float) -> trimesh.Trimesh:
    return box((-half_x, -half_y, 0.0), (half_x, half_y, BASE_THICKNESS))


def u_bracket(size: PartSize, p: dict, rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """The demo cell's kind: a U open to -y, a roof over its back half, a pillar in front."""
    w, t, z0 = size.radius + p["clearance"], 0.02, BASE_THICKNESS - EMBED
    top = BASE_THICKNESS + p["wall_height"] * size.height
    roof_y = w - p["roof_depth"] * 2 * w
    pillar_x = p["pillar_side"] * 0.7 * w
    return [
        _base(w + 0.09, w + 0.07),
        box((-w - t, w, z0), (w + t, w + t, top)),
        box((-w - t, -w - 0.01, z0), (-w, w + EMBED, top)),
        box((w, -w - 0.01, z0), (w + t, w + EMBED, top)),
        box((-w - t - 0.005, roof_y, top - EMBED), (w + t + 0.005, w + t + 0.005, top + 0.02)),
        cylinder(pillar_x, -w - 0.035, 0.016, z0, top + 0.05),
    ]


def shelf(size: PartSize, p: dict, rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """A shelf unit: side panels at +-x, a back panel, a board above the part, maybe a second."""
    w, t, z0 = size.radius + p["clearance"], 0.015, BASE_THICKNESS - EMBED
    board_z = BASE_THICKNESS + size.height + p["board_gap"]
    depth = w + 0.03
    top = board_z + (0.12 if p["second_board"] else 0.02)
    pieces = [
        _base(w + t + 0.01, depth + 0.01),
        box((-w - t, -depth, z0), (-w, depth, top)),
        box((w, -depth, z0), (w + t, depth, top)),
        box((-w - EMBED, depth - t, z0), (w + EMBED, depth, top)),
        box((-w - EMBED, -depth, board_z), (w + EMBED, depth - t + EMBED, board_z + 0.015)),
    ]
    if p["second_board"]:
        pieces.append(box((-w - EMBED, -depth, top - 0.015), (w + EMBED, depth - t + EMBED, top)))
    return pieces


def tote(size: PartSize, p: dict, rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """An open bin: a floor and four walls, the front (-y) wall lower."""
    w, t, z0 = size.radius + p["clearance"], 0.008, BASE_THICKNESS - EMBED
    top = BASE_THICKNESS + p["wall_height"] * size.height
    front = BASE_THICKNESS + p["front_wall"] * size.height
    return [
        _base(w + t, w + t),
        box((-w - t, w, z0), (w + t, w + t, top)),
        box((-w - t, -w - t, z0), (w + t, -w, front)),
        box((-w - t, -w + EMBED, z0), (-w, w - EMBED, top)),
        box((w, -w + EMBED, z0), (w + t, w - EMBED, top)),
    ]


def clamp(size: PartSize, p: dict, rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Two jaws at +-x, a bar across above the part resting on two posts, one or two pillars."""
    w, z0 = size.radius + p["clearance"], BASE_THICKNESS - EMBED
    jaw_top = BASE_THICKNESS + p["jaw_height"] * size.height
    bar_z = BASE_THICKNESS + size.height + p["bar_gap"]
    half = w + 0.05
    jaw = 0.9 * size.radius  # half-depth of a jaw (y)
    bar = 0.5 * p["bar_width"] * size.radius  # half-width of the clamp bar (y), relative to the part
    pieces = [
        _base(half + 0.04, half),
        box((-w - 0.025, -jaw, z0), (-w, jaw, jaw_top)),
        box((w, -jaw, z0), (w + 0.025, jaw, jaw_top)),
        box((-w - 0.045, -0.012, z0), (-w - 0.025 + EMBED, 0.012, bar_z + EMBED)),
        box((w + 0.025 - EMBED, -0.012, z0), (w + 0.045, 0.012, bar_z + EMBED)),
        box((-w - 0.05, -bar, bar_z), (w + 0.05, bar, bar_z + 0.015)),
    ]
    for k in range(int(p["pillars"])):
        angle = math.radians(rng.uniform(30.0, 150.0)) if k == 0 else math.radians(rng.uniform(200.0, 340.0))
        r = half - 0.015
        pieces.append(cylinder(r * math.cos(angle), r * math.sin(angle), 0.014, z0, bar_z + rng.uniform(0.03, 0.10)))
    return pieces


def bolted_plate(size: PartSize, p: dict, rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """A base plate with an upright plate behind (+y) and one at a side (`side` -1: -x, 1: +x), a
    cover plate on them over the back `cover_depth` of the spot, bolt heads (hexagonal) on the base
    in front of the part, on the back plate's face and on the cover."""
    w, t, z0 = size.radius + p["clearance"], 0.012, BASE_THICKNESS - EMBED
    top = BASE_THICKNESS + p["upright_height"] * size.height
    s = p["side"]
    side_x = (w, w + t) if s > 0 else (-w - t, -w)
    pieces = [
        _base(w + 0.05, w + 0.05),
        box((-w - t, w, z0), (w + t, w + t, top)),
        box((side_x[0], -w - 0.02, z0), (side_x[1], w + EMBED, top)),
        box((-w - t, w - p["cover_depth"] * 2 * w, top - EMBED), (w + t, w + t, top + t)),
    ]
    for x in (-0.6 * w, 0.6 * w):  # heads on the cover
        pieces.append(cylinder(x, w - 0.012, 0.007, top + t - EMBED, top + t + 0.007, sections=_HEX))
    head_z = (BASE_THICKNESS - EMBED, BASE_THICKNESS + 0.007)
    n = int(p["bolts"])
    for k in range(n):
        angle = math.radians(200.0 + 140.0 * k / max(n - 1, 1))  # in front, under the open side
        r = w + 0.025
        pieces.append(cylinder(r * math.cos(angle), r * math.sin(angle), 0.007, *head_z, sections=_HEX))
    for z in (BASE_THICKNESS + 0.35 * (top - BASE_THICKNESS), BASE_THICKNESS + 0.75 * (top - BASE_THICKNESS)):
        for x in (-0.5 * w, 0.5 * w):  # heads on the back plate's front face
            head = trimesh.creation.cylinder(radius=0.007, height=0.008, sections=_HEX)
            head.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, (1, 0, 0)))
            head.apply_translation((x, w - 0.004 + EMBED, z))
            pieces.append(head)
    return pieces


#: The fixture kinds, by name.
KINDS: dict[str, Callable[[PartSize, dict, np.random.Generator], list[trimesh.Trimesh]]] = {
    "u_bracket": u_bracket, "shelf": shelf, "tote": tote, "clamp": clamp, "bolted_plate": bolted_plate,
}


def make_fixture(kind: str, size: PartSize, given: dict[str, float], rng: np.random.Generator) -> Fixture:
    """A fixture of `kind` sized for the part; missing parameters drawn by rng (see the docstring)."""
    params = draw_params(kind, given, rng)
    return Fixture(KINDS[kind](size, params, rng), BASE_THICKNESS, params)


def pedestal(height: float) -> trimesh.Trimesh:
    """A column under the fixture's base, from z = -height to the base (a fixture up on a stand)."""
    return box((-0.05, -0.05, -height), (0.05, 0.05, EMBED))


def occluder(size: PartSize, fixture: Fixture, rng: np.random.Generator) -> trimesh.Trimesh:
    """A box (a fin) or a post on the base in front of the open side (-y), off to one side, drawn by
    rng; its nearest point is 10 to 40 mm outside the part's footprint circle."""
    angle = math.radians(rng.uniform(235.0, 305.0))  # in front: -y, +-35 degrees
    gap = rng.uniform(0.010, 0.040)
    z0, z1 = fixture.spot_z - EMBED, fixture.spot_z + size.height * rng.uniform(1.0, 2.5)
    if rng.uniform() < 0.5:
        radius = rng.uniform(0.010, 0.018)
        r = size.radius + gap + radius
        return cylinder(r * math.cos(angle), r * math.sin(angle), radius, z0, z1)
    hx, hy = rng.uniform(0.010, 0.022), rng.uniform(0.025, 0.05)
    r = size.radius + gap + math.hypot(hx, hy)
    x, y = r * math.cos(angle), r * math.sin(angle)
    return box((x - hx, y - hy, z0), (x + hx, y + hy, z1))
