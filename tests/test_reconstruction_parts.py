"""Scene reconstruction: the pure parts (merging, path, files, config, meshing) on small synthetic input."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.cli import main
from bestview_drake.errors import MeshError, ReconstructionError, ScenarioError
from bestview_drake.geometry.normals import estimate_normals, orient_normals
from bestview_drake.io.pointclouds import is_point_cloud_file, load_cloud, save_ply
from bestview_drake.reconstruction.acquisition import path_slots, spherical_path
from bestview_drake.reconstruction.merging import (
    SensorScan,
    check_scan,
    merge_scans,
    statistical_inliers,
    voxel_average,
)
from bestview_drake.reconstruction.scans_io import load_scans, save_scans
from bestview_drake.scenario import dump_scenario, load_scenario
from bestview_drake.scenario.reconstruction import PathConfig, ReconstructionConfig, check_reconstruction_config
from bestview_drake.station.cloud_meshes import collision_boxes, poisson_mesh


def plane_scan(name: str, X_BE: RigidTransform, X_ES: RigidTransform, seed: int = 0, n: int = 4000) -> SensorScan:
    """A scan of the plane z = 0 of B (0.2 x 0.2 m around the origin) from the sensor at X_BE X_ES, in S."""
    rng = np.random.default_rng(seed)
    p_BQ = np.column_stack([rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n), np.zeros(n)])
    X_SB = (X_BE @ X_ES).inverse().GetAsMatrix4()
    return SensorScan(name, p_BQ @ X_SB[:3, :3].T + X_SB[:3, 3], X_BE)


def looking_down(x: float, y: float, z: float = 0.5) -> RigidTransform:
    """An end-effector pose whose sensor (X_ES = identity) looks straight down from (x, y, z)."""
    return RigidTransform(RotationMatrix.MakeXRotation(math.pi), [x, y, z])


# Merging: equation 5.5, voxels, outliers, normals.


def test_merge_maps_scans_with_the_reported_pose_and_the_mounting():
    X_ES = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.01, -0.02, 0.05])
    scans = [plane_scan(f"s{i}.ply", looking_down(0.05 * i, 0.0), X_ES, seed=i) for i in range(3)]
    config = ReconstructionConfig(voxel_size_m=0.004)
    cloud = merge_scans(scans, X_ES, config)
    assert np.abs(cloud.p_BQ[:, 2]).max() < 1e-9  # back on the plane
    assert np.all(cloud.n_BQ[:, 2] > 0.99)  # facing the sensors above
    assert cloud.points_per_scan == [4000, 4000, 4000]
    wrong = merge_scans(scans, X_ES @ RigidTransform([0.0, 0.0, 0.005]), config)
    assert np.median(np.abs(wrong.p_BQ[:, 2])) == pytest.approx(0.005, abs=1e-6)


def test_voxel_average_is_the_mean_per_voxel():
    p = np.array([[0.0001, 0.0001, 0.0], [0.0009, 0.0003, 0.0], [0.0025, 0.0, 0.0]])
    u = np.array([[1.0, 0, 0], [0.0, 1, 0], [0.0, 0, 1]])
    p_avg, u_avg = voxel_average(p, 0.001, u)
    assert np.allclose(p_avg, [[0.0005, 0.0002, 0.0], [0.0025, 0.0, 0.0]])
    assert np.allclose(u_avg, [[0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])


def test_outliers_and_normals():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(0, 0.1, 2000), rng.uniform(0, 0.1, 2000), np.zeros(2000)])
    p = np.vstack([p, [[0.05, 0.05, 0.05]]])
    keep = statistical_inliers(p, 20, 2.0)
    assert not keep[-1] and keep[:-1].mean() > 0.95
    n = orient_normals(estimate_normals(p[:-1], 20), np.tile([0.0, 0.0, -1.0], (2000, 1)))
    assert np.all(n[:, 2] < -0.999)


def test_empty_scan_is_a_clear_error():
    with pytest.raises(ReconstructionError, match=r"scan s7\.ply: no points"):
        merge_scans([SensorScan("s7.ply", np.zeros((0, 3)), RigidTransform())], RigidTransform(), ReconstructionConfig())
    with pytest.raises(ReconstructionError, match="no points within max_depth_m"):
        merge_scans([SensorScan("far.ply", np.array([[0.0, 0.0, 3.0]]), RigidTransform())], RigidTransform(),
                    ReconstructionConfig())


def test_scan_in_millimetres_is_a_clear_error():
    scan = plane_scan("mm.ply", looking_down(0, 0), RigidTransform())
    with pytest.raises(ReconstructionError, match="looks like millimetres; expected metres"):
        check_scan(1000 * scan.p_SQ, "mm.ply")


# Recorded scans: folder + poses CSV.


def test_recorded_scans_round_trip_and_their_errors(tmp_path: Path):
    scans = [plane_scan(f"scan_{i:02d}.ply", looking_down(0.02 * i, 0.0), RigidTransform(), seed=i, n=500) for i in range(3)]
    csv = save_scans(tmp_path / "scans", scans)
    loaded = load_scans(tmp_path / "scans", csv)
    assert [s.name for s in loaded] == [s.name for s in scans]
    for a, b in zip(loaded, scans):
        assert np.allclose(a.p_SQ, b.p_SQ) and a.X_BE.IsNearlyEqualTo(b.X_BE, 1e-12)

    # A pose file with a missing row.
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(lines[:2] + lines[3:]) + "\n")
    with pytest.raises(ReconstructionError, match=r"no row for scan 'scan_01\.ply'"):
        load_scans(tmp_path / "scans", csv)

    # Clouds in millimetres: an error that says so, and --scan-units mm reads them.
    mm = tmp_path / "mm"
    save_scans(mm / "scans", [SensorScan(s.name, 1000 * s.p_SQ, s.X_BE) for s in scans])
    with pytest.raises(ReconstructionError, match=r"looks like millimetres; expected metres \(pass --scan-units mm\)"):
        load_scans(mm / "scans", mm / "poses.csv")
    assert np.allclose(load_scans(mm / "scans", mm / "poses.csv", units="mm")[0].p_SQ, scans[0].p_SQ)

    # A scan with no points (a header-only PLY, as a driver writes when it saw nothing).
    empty = tmp_path / "empty"
    save_scans(empty / "scans", scans[:1])
    (empty / "scans" / "scan_00.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    with pytest.raises(ReconstructionError, match=r"scan 'scan_00\.ply' \(line 2 of .*poses\.csv\) has no points"):
        load_scans(empty / "scans", empty / "poses.csv")


def test_cli_recorded_scans(tmp_path: Path, capsys):
    scans = [plane_scan(f"scan_{i:02d}.ply", looking_down(0.02 * i, 0.0), RigidTransform(), seed=i, n=1500) for i in range(2)]
    csv = save_scans(tmp_path / "rec" / "scans", scans)
    calibration = tmp_path / "calibration.yaml"
    calibration.write_text("X_ES: {translation: [0.0, 0.0, 0.0], quaternion_xyzw: [0.0, 0.0, 0.0, 1.0]}\n")
    out = tmp_path / "out"
    code = main(["reconstruct", "--scans-dir", str(tmp_path / "rec" / "scans"), "--poses", str(csv),
                 "--calibration", str(calibration), "--voxel", "0.004", "--no-mesh", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert (out / "scene.ply").is_file() and (out / "summary.json").is_file()
    csv.write_text(csv.read_text().splitlines()[0] + "\n" + csv.read_text().splitlines()[1] + "\n")
    code = main(["reconstruct", "--scans-dir", str(tmp_path / "rec" / "scans"), "--poses", str(csv),
                 "--calibration", str(calibration), "--no-mesh", "--out", str(out)])
    assert code == 2 and "no row for scan 'scan_01.ply'" in capsys.readouterr().err


# The spherical path.


class _Reach:
    def __init__(self, ok):
        self.reachable, self.q, self.reason = ok, np.zeros(7) if ok else None, "reachable" if ok else "joint limits"


def test_spherical_path_replaces_an_unreachable_view_by_the_nearest_reachable_one():
    config = PathConfig(phi_deg=45.0, theta_deg=[-90.0, 90.0], scans=3, radius=0.5, search_step_deg=5.0)
    assert [round(math.degrees(t)) for t, _, _ in path_slots(config)] == [-90, 0, 90]
    p_WC = np.array([0.5, 0.0, 0.0])

    def check(X_WS):  # the front (x > 0.75) is out of reach below 35 deg elevation... from the top
        p = X_WS.translation() - p_WC
        phi = math.degrees(math.acos(p[2] / np.linalg.norm(p)))
        theta = math.degrees(math.atan2(p[1], p[0]))
        return _Reach(not (abs(theta) < 20 and phi > 30))

    poses = spherical_path(check, p_WC, config)
    assert [p.name for p in poses] == ["scan_00", "scan_01", "scan_02"]
    assert (poses[0].phi_deg, round(poses[0].theta_deg)) == (45.0, -90)
    # The front view moves to the nearest reachable one of its slot: same phi, 20 deg aside.
    assert poses[1].phi_deg == pytest.approx(45.0) and abs(poses[1].theta_deg) == pytest.approx(20.0)
    with pytest.raises(ReconstructionError, match="none of the 3 views"):
        spherical_path(lambda X: _Reach(False), p_WC, config)


# The configuration in a scenario.


def test_reconstruction_config_in_a_scenario(box_scenario):
    path = box_scenario("reconstruction: {voxel_size_m: 0.003, path: {scans: 4, phi_deg: 30.0}}\n")
    scenario = load_scenario(path)
    assert scenario.reconstruction.voxel_size_m == 0.003 and scenario.reconstruction.path.scans == 4
    again = path.with_name("again.yaml")
    again.write_text(dump_scenario(scenario))
    assert load_scenario(again).reconstruction == scenario.reconstruction
    with pytest.raises(ScenarioError, match="unknown key 'reconstruction.voxel'"):
        load_scenario(box_scenario("reconstruction: {voxel: 0.003}\n", name="bad.yaml"))
    with pytest.raises(ReconstructionError, match=r"reconstruction\.voxel_size_m: expected a voxel between"):
        check_reconstruction_config(ReconstructionConfig(voxel_size_m=3.0))
    with pytest.raises(ReconstructionError, match=r"reconstruction\.path\.scans: expected at least 1 scan"):
        check_reconstruction_config(ReconstructionConfig(path=PathConfig(scans=0)))


# A cloud as a scene: mesh to render, boxes to collide with.


def _box_cloud(spacing=0.003):
    """Points and outward normals on the surface of a 0.1 x 0.1 x 0.05 m box on z = 0."""
    import trimesh

    box = trimesh.creation.box(extents=(0.1, 0.1, 0.05))
    box.apply_translation((0.0, 0.0, 0.025))
    p, faces = trimesh.sample.sample_surface_even(box, int(box.area / spacing**2), seed=0)
    return np.asarray(p), box.face_normals[faces]


def test_cloud_files_become_a_mesh_and_boxes(tmp_path: Path):
    p, n = _box_cloud()
    mesh = poisson_mesh(p, n)
    assert len(mesh.faces) > 100
    assert np.allclose(mesh.bounds, [[-0.05, -0.05, 0.0], [0.05, 0.05, 0.05]], atol=0.004)
    boxes = collision_boxes(p, 0.01)
    assert len(boxes.faces) % 12 == 0 and len(boxes.faces) >= 12 * 6  # separate boxes, 12 triangles each
    assert np.allclose(boxes.bounds, [[-0.05, -0.05, 0.0], [0.05, 0.05, 0.05]], atol=0.0101)
    ply = save_ply(tmp_path / "cloud.ply", p, n)
    assert is_point_cloud_file(ply)
    mm = save_ply(tmp_path / "cloud_mm.ply", 1000 * p, n)
    with pytest.raises(MeshError, match="looks like millimetres; set scene.units: mm"):
        load_cloud(mm, units="m", field="scene.file", source=Path("s.yaml"))


def test_a_scenario_whose_scene_is_a_cloud(tmp_path: Path):
    import trimesh

    from bestview_drake.sensing.scan import take_scan
    from bestview_drake.station.builder import make_station

    p, n = _box_cloud()
    save_ply(tmp_path / "scene.ply", p, n)
    trimesh.creation.box(extents=(0.03, 0.03, 0.03)).export(tmp_path / "part.obj")
    (tmp_path / "cloud.yaml").write_text(textwrap.dedent("""\
        scene: {file: scene.ply, collision_file: scene.ply, X_WA: {translation: [0.5, 0.0, 0.0]}}
        part: {file: part.obj, X_WP: {translation: [0.5, 0.0, 0.065]}}
        sensor: {noise: {enabled: false}}
        """))
    scenario = load_scenario(tmp_path / "cloud.yaml")
    station = make_station(scenario)
    plant = station.GetSubsystemByName("plant")
    scene_body = plant.GetBodyByName("scene")
    assert len(plant.GetCollisionGeometriesForBody(scene_body)) >= 1
    assert len(plant.GetVisualGeometriesForBody(scene_body)) == 1
    # Looking down at the box from 0.4 m: its top (z = 0.05) is rendered beside the part.
    from bestview_drake.geometry.viewpoints import sensor_pose
    from bestview_drake.planning.reachability import reachability_checker

    reach = reachability_checker(scenario).check(
        sensor_pose(0.3, math.pi, np.array([0.5, 0.0, 0.05]), 0.4))
    assert reach.reachable
    scan = take_scan(station, station.CreateDefaultContext(), reach.q)
    top = scan.p_WQ[(np.abs(scan.p_WQ[:, 0] - 0.5) < 0.045) & (np.abs(scan.p_WQ[:, 1]) < 0.045)
                    & (np.abs(scan.p_WQ[:, 1]) > 0.02)]
    assert len(top) > 1000 and np.median(np.abs(top[:, 2] - 0.05)) < 0.001
    # A cloud in millimetres names the field and the fix.
    save_ply(tmp_path / "scene_mm.ply", 1000 * p, n)
    (tmp_path / "mm.yaml").write_text((tmp_path / "cloud.yaml").read_text().replace("scene.ply", "scene_mm.ply"))
    with pytest.raises(MeshError, match=r"mm\.yaml: scene\.(collision_)?file .* set scene\.units: mm"):
        make_station(load_scenario(tmp_path / "mm.yaml"), render=False)
