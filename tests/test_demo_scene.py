"""The procedural demo scene: clean meshes, a part that fits its mount, and the intended occlusion."""

from __future__ import annotations

import math
from pathlib import Path

import manifold3d
import numpy as np
import pytest
import trimesh
from pydrake.geometry import CalcVolume, Mesh
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake import demo_scene as ds
from bestview_drake.paths import SCENES_DIR

COMMITTED = SCENES_DIR / "meshes"


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    return ds.write_demo_scene(tmp_path_factory.mktemp("scene"))


@pytest.fixture(scope="module")
def meshes(written) -> dict[str, trimesh.Trimesh]:
    return {key: trimesh.load(path, force="mesh") for key, path in written.items()}


@pytest.fixture(scope="module")
def part_in_A(meshes) -> trimesh.Trimesh:
    part = meshes["part"].copy()
    part.apply_transform(ds.X_AP_NOMINAL.as_matrix())
    return part


def _solid(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    solid = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint64),
        )
    )
    assert solid.status() == manifold3d.Error.NoError
    return solid


def test_generator_is_deterministic(written, tmp_path):
    again = ds.write_demo_scene(tmp_path)
    assert set(again) == set(written) == set(ds.FILE_NAMES)
    for key in written:
        assert again[key].read_bytes() == written[key].read_bytes(), key


def test_committed_meshes_are_current(meshes):
    for key, name in ds.FILE_NAMES.items():
        committed = trimesh.load(COMMITTED / name, force="mesh")
        assert len(committed.faces) == len(meshes[key].faces), name
        np.testing.assert_allclose(committed.bounds, meshes[key].bounds, atol=1e-6)
        assert committed.volume == pytest.approx(meshes[key].volume, rel=1e-6)


def test_meshes_are_small_and_readable_by_drake(written):
    for key, path in written.items():
        assert path.stat().st_size < 300_000, key
        mesh = trimesh.load(path, force="mesh")
        assert 0 < len(mesh.faces) < 5000, key
        assert CalcVolume(Mesh(str(path))) == pytest.approx(mesh.volume, rel=1e-6), key


def test_part_shape(meshes):
    part = meshes["part"]
    assert part.is_watertight and part.is_winding_consistent and part.is_volume
    assert part.volume > 0  # outward normals
    assert len(part.split(only_watertight=False)) == 1
    assert part.euler_number == 2 - 2 * 5  # four holes and the bore go through
    np.testing.assert_allclose(part.extents, [0.080, 0.060, 0.050], atol=1e-6)
    np.testing.assert_allclose(part.bounds[0], [-0.040, -0.030, 0.0], atol=1e-6)  # P at the bottom centre
    # One chamfered corner: the part has no symmetry about z.
    corners = np.array([[sx * 0.037, sy * 0.027, 0.005] for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    assert part.contains(corners).tolist() == [False, True, True, True]


@pytest.mark.parametrize("key", ["assembly", "assembly_occluded"])
def test_assembly_is_one_watertight_solid_on_the_table(meshes, key):
    mesh = meshes[key]
    assert mesh.is_watertight and mesh.is_volume
    assert len(mesh.split(only_watertight=False)) == 1
    np.testing.assert_allclose(mesh.bounds[0][:2], -mesh.bounds[1][:2], atol=1e-9)  # A at the bottom centre
    assert mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(mesh.extents[:2], [0.36, 0.30], atol=1e-6)


@pytest.mark.parametrize(
    ("key", "solid_key", "count"),
    [("assembly_collision", "assembly", 6), ("assembly_occluded_collision", "assembly_occluded", 7)],
)
def test_collision_file_is_convex_pieces_of_the_assembly(meshes, key, solid_key, count):
    components = meshes[key].split(only_watertight=False)
    assert len(components) == count
    for piece in components:
        assert piece.is_watertight
        assert piece.volume == pytest.approx(piece.convex_hull.volume, rel=1e-6)
    assert ds.union(components).volume == pytest.approx(meshes[solid_key].volume, rel=1e-6)


def test_occluder_box(meshes):
    occluder = meshes["occluder"]
    np.testing.assert_allclose(sorted(occluder.extents), [0.04, 0.12, 0.151], atol=1e-6)
    assert meshes["assembly_occluded"].volume > meshes["assembly"].volume + 0.9 * occluder.volume


@pytest.mark.parametrize("key", ["assembly", "assembly_occluded"])
def test_part_clears_the_assembly_at_the_nominal_pose(meshes, part_in_A, key):
    part, assembly = _solid(part_in_A), _solid(meshes[key])
    assert (part ^ assembly).volume() == 0.0
    gap = part.min_gap(assembly, 0.01)
    assert gap == pytest.approx(ds.MOUNT_CLEARANCE, abs=1e-6)  # the plate below is the closest
    assert gap > 0.0


def test_nominal_pose_uses_drakes_roll_pitch_yaw():
    pose = ds.PoseRpy(translation=(0.1, -0.2, 0.3), rpy_deg=(10.0, -20.0, 30.0))
    X = RigidTransform(RollPitchYaw(np.radians(pose.rpy_deg)), pose.translation)
    np.testing.assert_allclose(pose.as_matrix(), X.GetAsMatrix4(), atol=1e-12)


# ---- Occlusion design: how much of the part a camera 0.4 m away sees -----------------------------


def _visible_fraction(
    part: trimesh.Trimesh, assembly: trimesh.Trimesh, azimuth_deg: float, elevation_deg: float
) -> float:
    """Fraction of the part's camera-facing surface samples that the assembly does not hide.

    The camera is 0.4 m from the part's centre, in the direction (azimuth from +x towards +y,
    elevation from the plate) in A. Self-occlusion of the part is not counted.
    """
    import open3d as o3d

    points, faces = trimesh.sample.sample_surface_even(part, 1500, seed=0)
    normals = part.face_normals[faces]
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    centre = ds.X_AP_NOMINAL.as_matrix()[:3, 3] + [0.0, 0.0, 0.025]
    direction = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    camera = centre + 0.4 * direction
    rays = points - camera
    distance = np.linalg.norm(rays, axis=1)
    rays /= distance[:, None]
    facing = np.einsum("ij,ij->i", normals, rays) < -0.05

    def unhidden(meshes) -> np.ndarray:
        scene = o3d.t.geometry.RaycastingScene()
        for mesh in meshes:
            vertices = o3d.core.Tensor(mesh.vertices.astype(np.float32))
            scene.add_triangles(vertices, o3d.core.Tensor(mesh.faces.astype(np.uint32)))
        origins_directions = np.hstack([np.tile(camera, (len(rays), 1)), rays]).astype(np.float32)
        hits = scene.cast_rays(o3d.core.Tensor(origins_directions))
        return facing & (hits["geometry_ids"].numpy() == 0) & (hits["t_hit"].numpy() > distance - 2e-4)

    seen_alone = unhidden([part]).sum()
    return float(unhidden([part, assembly]).sum() / max(seen_alone, 1))


@pytest.mark.parametrize(
    ("azimuth", "elevation", "low", "high"),
    [
        (262, 45, 0.95, 1.0),  # through the opening: clearly visible
        (262, 70, 0.95, 1.0),
        (240, 70, 0.9, 1.0),
        (90, 45, 0.0, 0.05),  # from behind the back wall
        (0, 30, 0.0, 0.05),  # the +x arm
        (180, 30, 0.0, 0.05),  # the -x arm (robot side)
        (315, 30, 0.0, 0.05),  # the pillar and the +x arm
        (0, 90, 0.0, 0.4),  # from the top: mostly under the roof
    ],
)
def test_part_is_visible_from_few_directions(meshes, part_in_A, azimuth, elevation, low, high):
    assert low <= _visible_fraction(part_in_A, meshes["assembly"], azimuth, elevation) <= high


def test_part_is_hidden_from_most_of_the_hemisphere(meshes, part_in_A):
    directions = [(az, el) for el in (15, 45, 75) for az in range(0, 360, 30)]
    weights = np.array([math.cos(math.radians(el)) for _, el in directions])
    seen = np.array([_visible_fraction(part_in_A, meshes["assembly"], az, el) > 0.5 for az, el in directions])
    share = float(weights @ seen / weights.sum())
    assert 0.05 < share < 0.35


def test_occluder_blocks_the_best_views(meshes, part_in_A):
    occluded = meshes["assembly_occluded"]
    assert _visible_fraction(part_in_A, occluded, 262, 45) < 0.6  # was ~1 without the box
    assert _visible_fraction(part_in_A, occluded, 270, 30) < 0.6
    assert _visible_fraction(part_in_A, occluded, 240, 70) > 0.85  # the best view moves here


def test_cli_writes_the_files(tmp_path):
    assert ds.main([str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(ds.FILE_NAMES.values())
