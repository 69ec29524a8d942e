"""The part library: parts to inspect, built from exact primitives with manifold3d.

Every part is in a frame P whose origin is the centre of its bottom face (z = 0 is the face it
stands on, z up), metres, like the demo part (`bestview_drake.demo_scene.make_part`). A part is
either free of symmetry or near-symmetric: a rotation (`Symmetry`) maps it onto itself but for one
small feature, the case where a matcher finds the part turned by 180 degrees (issue 11).

| name | shape | symmetry (about z) |
|---|---|---|
| demo_part | 80 x 60 mm plate, off-centre bored boss, chamfered corner | none |
| angle_bracket | L bracket (70 x 50 mm, 45 mm upright), rib, two holes, cut corner | none |
| valve_body | horizontal bored cylinder (36 x 84 mm) on a foot, boss, cut corner | none |
| keyed_cylinder | 50 mm cylinder, 50 mm high, centre bore, one keyway (6 x 3 mm) | 180 deg but for the keyway |
| chamfered_block | 60 x 40 x 30 mm block, blind centre hole, a chamfered corner (12 mm) | 180 deg but for the chamfer |
| tabbed_bottle | revolved bottle (44 mm body, 90 mm high), one tab (8 x 4 x 20 mm) | 180 deg but for the tab |
| nozzle_bottle | revolved bottle (44 mm body, 86 mm high), nozzle (8 mm) 7 mm off axis | 180 deg but for the nozzle |
| tabbed_oval | open oval container (60 x 36 x 40 mm), one small tab (5 x 6 x 10 mm) | 180 deg but for the tab |
| keyed_flange | 80 mm flange, hub, six bolt holes, one keyed (4 x 3 mm slot) | 60 deg turns but for the key |
| pin_connector | 44 x 22 x 16 mm housing, three 4 mm pins in a row, a fourth off it | 180 deg but for the fourth pin |

`angle_bracket` and `valve_body` are the matching benchmark's parts (bench/matching/parts.py
imports them from here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import manifold3d
import numpy as np
import trimesh

from bestview_drake.demo_scene import make_part as _demo_part

_SEGMENTS = 48  # segments of a full circle (even: a 180-degree turn maps the polygon onto itself)


@dataclass(frozen=True)
class Symmetry:
    """A rotation that maps a part onto itself but for one small feature.

    Fields:
        axis: (3,) unit axis in P through the origin of P.
        angle_deg: the rotation angle.
        feature_volume_m3: the feature's volume (material added or removed), from its nominal
            dimensions. The part and its rotated copy then differ by twice this volume (the
            feature where it is, and its image where it is not) when the two do not overlap.
    """

    axis: tuple[float, float, float]
    angle_deg: float
    feature_volume_m3: float


@dataclass(frozen=True)
class Part:
    """A part of the library.

    Fields:
        name: the key, also the mesh's file stem (part_<name>.obj).
        build: returns the watertight mesh in P, metres.
        description: one line, written as the OBJ's header comment.
        symmetry: the near-symmetry, or None if no rotation maps the part near onto itself.
    """

    name: str
    build: Callable[[], trimesh.Trimesh]
    description: str
    symmetry: Symmetry | None = None


def to_trimesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    """A manifold3d solid as a trimesh (vertices merged)."""
    mesh = solid.to_mesh64()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), process=True)


def to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    """A watertight trimesh as a manifold3d solid."""
    solid = manifold3d.Manifold(manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint64)))
    if solid.status() != manifold3d.Error.NoError:
        raise RuntimeError(f"manifold3d rejected a mesh: {solid.status()}")
    return solid


def _box(lo, hi) -> manifold3d.Manifold:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return manifold3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def _cylinder_z(radius: float, z0: float, z1: float, x: float, y: float) -> manifold3d.Manifold:
    return manifold3d.Manifold.cylinder(z1 - z0, radius, circular_segments=_SEGMENTS).translate((x, y, z0))


def angle_bracket() -> trimesh.Trimesh:
    """An L-shaped bracket: a 70 x 50 x 8 mm base leg and a 45 mm upright leg on its -x edge, an
    off-centre triangular rib, a hole in each leg and a chamfered corner (flat faces, sharp edges)."""
    solid = _box((-0.035, -0.025, 0.0), (0.035, 0.025, 0.008)) + _box((-0.035, -0.025, 0.0), (-0.027, 0.025, 0.045))
    rib = manifold3d.CrossSection([np.array([[0.0, 0.0], [0.030, 0.0], [0.0, 0.032]])])
    # The rib's profile lies in x-z: extrude along z, then turn it up (y -> z) and move it off centre.
    rib = manifold3d.Manifold.extrude(rib, 0.006).rotate((90.0, 0.0, 0.0)).translate((-0.027, 0.012, 0.008))
    solid += rib
    solid -= _cylinder_z(0.004, -0.001, 0.010, 0.015, -0.010)
    hole = manifold3d.Manifold.cylinder(0.012, 0.005, circular_segments=_SEGMENTS).rotate((0.0, 90.0, 0.0))
    solid -= hole.translate((-0.037, -0.010, 0.028))
    corner = manifold3d.Manifold.cube((0.03, 0.03, 0.02)).rotate((0.0, 0.0, 45.0)).translate((0.035, -0.046, -0.005))
    solid -= corner
    return to_trimesh(solid)


def valve_body() -> trimesh.Trimesh:
    """A horizontal cylinder (36 mm diameter, 84 mm long, axis along x at z = 26 mm) with a 20 mm
    axial bore on a 60 x 36 x 10 mm foot, an off-centre vertical bored boss and a cut corner of the
    foot (curved faces)."""
    axis_z, radius = 0.026, 0.018
    body = manifold3d.Manifold.cylinder(0.084, radius, circular_segments=_SEGMENTS).rotate((0.0, 90.0, 0.0))
    solid = body.translate((-0.042, 0.0, axis_z)) + _box((-0.030, -0.018, 0.0), (0.030, 0.018, 0.010))
    solid += _cylinder_z(0.010, axis_z, 0.058, 0.016, 0.0)
    bore = manifold3d.Manifold.cylinder(0.090, 0.010, circular_segments=_SEGMENTS).rotate((0.0, 90.0, 0.0))
    solid -= bore.translate((-0.045, 0.0, axis_z))
    solid -= _cylinder_z(0.005, 0.030, 0.060, 0.016, 0.0)
    solid -= _box((0.020, 0.008, -0.001), (0.031, 0.019, 0.011))
    return to_trimesh(solid)


# ---- keyed cylinder -------------------------------------------------------------------------------
_KEYED_RADIUS, _KEYED_HEIGHT, _KEYED_BORE = 0.025, 0.050, 0.008
_KEYWAY = (0.006, 0.003, 0.035)  # width (y), depth (into the radius, along x), length (z, from the top)


def keyed_cylinder() -> trimesh.Trimesh:
    """A 50 mm diameter cylinder, 50 mm high, axis z, a 16 mm centre bore, and one keyway on its +x
    side: 6 mm wide, 3 mm deep, from the top face 35 mm down. Only the keyway tells a turn of 180
    degrees about z apart."""
    solid = _cylinder_z(_KEYED_RADIUS, 0.0, _KEYED_HEIGHT, 0.0, 0.0)
    solid -= _cylinder_z(_KEYED_BORE, -0.001, _KEYED_HEIGHT + 0.001, 0.0, 0.0)
    width, depth, length = _KEYWAY
    solid -= _box((_KEYED_RADIUS - depth, -width / 2, _KEYED_HEIGHT - length),
                  (_KEYED_RADIUS + 0.002, width / 2, _KEYED_HEIGHT + 0.001))
    return to_trimesh(solid)


# ---- chamfered block ------------------------------------------------------------------------------
_BLOCK = (0.060, 0.040, 0.030)
_BLOCK_CHAMFER = 0.012  # leg of the corner cut at (+x, +y, top), along each of the three edges
_BLOCK_HOLE = (0.008, 0.015)  # radius, depth of the blind hole in the top face's centre


def chamfered_block() -> trimesh.Trimesh:
    """A 60 x 40 x 30 mm block centred on the z axis, a blind 16 mm hole 15 mm deep in the centre of
    its top face, and one corner (+x, +y, top) cut by a plane 12 mm along each of its three edges.
    Only the chamfer tells a turn of 180 degrees about z apart."""
    hx, hy, h = _BLOCK[0] / 2, _BLOCK[1] / 2, _BLOCK[2]
    c = _BLOCK_CHAMFER
    corners = [(sx * hx, sy * hy, z) for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, h) if (sx, sy, z) != (1, 1, h)]
    corners += [(hx - c, hy, h), (hx, hy - c, h), (hx, hy, h - c)]
    block = to_manifold(trimesh.convex.convex_hull(np.array(corners)))
    radius, depth = _BLOCK_HOLE
    block -= _cylinder_z(radius, h - depth, h + 0.001, 0.0, 0.0)
    return to_trimesh(block)


# ---- tabbed bottle ---------------------------------------------------------------------------------
#: (r, z) profile of the bottle, revolved about z: body, shoulder, neck, lip.
_BOTTLE_PROFILE = ((0.0, 0.0), (0.020, 0.0), (0.022, 0.002), (0.022, 0.055), (0.012, 0.072),
                   (0.009, 0.074), (0.009, 0.084), (0.011, 0.085), (0.011, 0.090), (0.0, 0.090))
_TAB = (0.008, 0.004, 0.020, 0.020)  # radial length outside the body, width (y), height, bottom z


def tabbed_bottle() -> trimesh.Trimesh:
    """A bottle revolved about z (44 mm body to z = 55 mm, a shoulder, an 18 mm neck, a 22 mm lip,
    90 mm high) with one tab on its +x side: 8 mm out of the body, 4 mm wide, 20 mm high from
    z = 20 mm. Only the tab tells a turn of 180 degrees about z apart."""
    section = manifold3d.CrossSection([np.array(_BOTTLE_PROFILE)])
    solid = manifold3d.Manifold.revolve(section, circular_segments=_SEGMENTS)
    out, width, height, z0 = _TAB
    body_r = _BOTTLE_PROFILE[3][0]
    solid += _box((body_r - 0.002, -width / 2, z0), (body_r + out, width / 2, z0 + height))
    return to_trimesh(solid)


def _tab_volume() -> float:
    out, width, height, _ = _TAB
    return out * width * height


# ---- issue 23's near-symmetric parts: the difference is one small feature ----------------------
_NOZZLE_PROFILE = ((0.0, 0.0), (0.020, 0.0), (0.022, 0.002), (0.022, 0.060), (0.012, 0.070), (0.0, 0.070))
_NOZZLE = (0.004, 0.007, 0.016)  # radius, offset from the axis along +x, height above the shoulder's top


def nozzle_bottle() -> trimesh.Trimesh:
    """A bottle revolved about z (44 mm body to z = 60 mm, a shoulder to a 24 mm flat top at 70 mm)
    with its nozzle off centre: 8 mm wide, 16 mm high, its axis 7 mm along +x. Only the nozzle
    tells a turn of 180 degrees about z apart."""
    solid = manifold3d.Manifold.revolve(manifold3d.CrossSection([np.array(_NOZZLE_PROFILE)]),
                                        circular_segments=_SEGMENTS)
    radius, offset, height = _NOZZLE
    top = _NOZZLE_PROFILE[-1][1]
    return to_trimesh(solid + _cylinder_z(radius, top - 0.002, top + height, offset, 0.0))


_OVAL = (0.030, 0.018, 0.040, 0.004)  # semi-axes (x, y), height, wall of the open container
_OVAL_TAB = (0.005, 0.006, 0.010, 0.022)  # radial length outside the wall, width (y), height, bottom z


def tabbed_oval() -> trimesh.Trimesh:
    """An open oval container (60 x 36 mm, 40 mm high, 4 mm walls and floor) with one small tab on
    its +x side: 5 mm out, 6 mm wide, 10 mm high from z = 22 mm. Only the tab tells a turn of 180
    degrees about z apart."""
    a, b, h, wall = _OVAL
    outer = manifold3d.Manifold.cylinder(h, 1.0, circular_segments=2 * _SEGMENTS).scale((a, b, 1.0))
    inner = manifold3d.Manifold.cylinder(h, 1.0, circular_segments=2 * _SEGMENTS).scale((a - wall, b - wall, 1.0))
    out, width, height, z0 = _OVAL_TAB
    solid = outer - inner.translate((0.0, 0.0, wall))
    return to_trimesh(solid + _box((a - 0.002, -width / 2, z0), (a + out, width / 2, z0 + height)))


_FLANGE = (0.040, 0.010, 0.016, 0.024, 0.008)  # disc radius, thickness, hub radius, hub top z, bore radius
_FLANGE_HOLES = (0.029, 0.0045, 6)  # pitch radius, hole radius, count
_FLANGE_KEY = (0.004, 0.003)  # the key's width and depth, cut outward from hole 0


def keyed_flange() -> trimesh.Trimesh:
    """A flange: an 80 mm disc 10 mm thick, a 32 mm hub to z = 24 mm with a 16 mm bore, six 9 mm
    bolt holes on a 58 mm pitch circle, one of them (on +x) keyed: a 4 x 3 mm slot cut outward from
    it. Only the key tells the turns of 60 degree multiples about z apart."""
    radius, thickness, hub, hub_top, bore = _FLANGE
    pitch, hole, count = _FLANGE_HOLES
    solid = _cylinder_z(radius, 0.0, thickness, 0.0, 0.0) + _cylinder_z(hub, 0.0, hub_top, 0.0, 0.0)
    solid -= _cylinder_z(bore, -0.001, hub_top + 0.001, 0.0, 0.0)
    for k in range(count):
        angle = 2 * math.pi * k / count
        solid -= _cylinder_z(hole, -0.001, thickness + 0.001, pitch * math.cos(angle), pitch * math.sin(angle))
    width, depth = _FLANGE_KEY
    return to_trimesh(solid - _box((pitch, -width / 2, -0.001), (pitch + hole + depth, width / 2, thickness + 0.001)))


_HOUSING = (0.044, 0.022, 0.016)  # the connector's housing (x, y, z), centred on the z axis
_PINS = ((-0.010, 0.0), (0.0, 0.0), (0.010, 0.0), (0.016, 0.006))  # (x, y) of the pins; the last one off the row
_PIN = (0.002, 0.012)  # radius, height above the housing


def pin_connector() -> trimesh.Trimesh:
    """A connector: a 44 x 22 x 16 mm housing with four 4 mm pins 12 mm high on its top, three in a
    row along x through its centre and the fourth at (16, 6) mm, off the row. Only the fourth pin
    (and where the turn puts it) tells a turn of 180 degrees about z apart."""
    hx, hy, h = _HOUSING[0] / 2, _HOUSING[1] / 2, _HOUSING[2]
    solid = _box((-hx, -hy, 0.0), (hx, hy, h))
    radius, height = _PIN
    for x, y in _PINS:
        solid += _cylinder_z(radius, h - 0.001, h + height, x, y)
    return to_trimesh(solid)


_Z = (0.0, 0.0, 1.0)

#: The library, by name.
PARTS: dict[str, Part] = {part.name: part for part in (
    Part("demo_part", _demo_part, "the demo part: plate with a bored boss and a chamfered corner"),
    Part("angle_bracket", angle_bracket, "L-shaped angle bracket with a rib, two holes and a cut corner"),
    Part("valve_body", valve_body, "valve body: bored horizontal cylinder on a foot, boss, cut corner"),
    Part("keyed_cylinder", keyed_cylinder, "cylinder with a centre bore and one keyway",
         Symmetry(_Z, 180.0, _KEYWAY[0] * _KEYWAY[1] * _KEYWAY[2])),
    Part("chamfered_block", chamfered_block, "block with a blind centre hole and one chamfered corner",
         Symmetry(_Z, 180.0, _BLOCK_CHAMFER ** 3 / 6.0)),
    Part("tabbed_bottle", tabbed_bottle, "revolved bottle with one tab",
         Symmetry(_Z, 180.0, _tab_volume())),
    Part("nozzle_bottle", nozzle_bottle, "revolved bottle with an off-centre nozzle",
         Symmetry(_Z, 180.0, math.pi * _NOZZLE[0] ** 2 * _NOZZLE[2])),
    Part("tabbed_oval", tabbed_oval, "open oval container with one small tab",
         Symmetry(_Z, 180.0, _OVAL_TAB[0] * _OVAL_TAB[1] * _OVAL_TAB[2])),
    Part("keyed_flange", keyed_flange, "flange with six bolt holes, one keyed",
         Symmetry(_Z, 180.0, _FLANGE_KEY[0] * _FLANGE_KEY[1] * _FLANGE[1])),
    Part("pin_connector", pin_connector, "connector housing with four pins, one off the row",
         Symmetry(_Z, 180.0, math.pi * _PIN[0] ** 2 * _PIN[1])),
)}


def symmetric_difference_m3(mesh: trimesh.Trimesh, axis, angle_deg: float) -> float:
    """Volume of the symmetric difference between a watertight mesh and its copy turned by angle_deg
    about `axis` (through the origin), cubic metres."""
    R = trimesh.transformations.rotation_matrix(math.radians(angle_deg), axis)
    a, b = to_manifold(mesh), to_manifold(mesh.copy().apply_transform(R))
    return float((a - b).volume() + (b - a).volume())
