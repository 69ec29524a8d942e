"""Scene reconstruction on the demo cell's twin: five noisy scans along the spherical path.

One module fixture takes the scans (the twin of scenes/demo.yaml with scenes/demo_truth.yaml: the
part mis-mounted, a cable tray; D415 noise on; the joints landing off their commands); the tests
merge them in different ways and measure the distance to the real cell's surface. Voxel 3 mm
(the committed demo cloud's) keeps the merges quick.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
from pydrake.math import RigidTransform

from bestview_drake.paths import SCENES_DIR
from bestview_drake.reconstruction.acquisition import commanded_X_BE
from bestview_drake.reconstruction.evaluation import (
    scene_mesh_in_world,
    surface_distances,
    surface_error,
    true_scene_mesh,
)
from bestview_drake.reconstruction.merging import SensorScan, merge_scans
from bestview_drake.reconstruction.scans_io import load_scans, save_scans
from bestview_drake.reconstruction.workflow import part_samples_in_base, scan_cell, twin
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.sensing.hpr import sample_surface_uniform
from bestview_drake.twin.truth import load_truth


@pytest.fixture(scope="module")
def cell():
    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    truth = load_truth(SCENES_DIR / "demo_truth.yaml")
    assert scenario.sensor.noise.enabled
    config = dataclasses.replace(scenario.reconstruction, voxel_size_m=0.003)
    sim = twin(scenario, truth, config)
    poses, scans, executed = scan_cell(scenario, config, sim.robot, sim.camera, auto=True)
    reference, _ = sample_surface_uniform(scene_mesh_in_world(scenario), 0.002, 0)
    return {
        "scenario": scenario, "truth": truth, "config": config, "poses": poses, "scans": scans, "executed": executed,
        "part": part_samples_in_base(scenario), "surface": true_scene_mesh(scenario, truth), "reference": reference,
    }


@pytest.fixture(scope="module")
def good(cell):
    """The reconstruction with the true mounting and the reported poses: (cloud, error)."""
    return _error(cell, cell["scans"], pose(cell["scenario"].sensor.X_ES))


def _error(cell, scans, X_ES, config=None):
    cloud = merge_scans(scans, X_ES, config or cell["config"], cell["part"])
    return cloud, surface_error(cloud.p_BQ, cell["surface"], cell["reference"])


def test_five_noisy_scans_reconstruct_the_surface_within_2_mm(cell, good):
    scans, poses = cell["scans"], cell["poses"]
    assert len(scans) == 5
    # The path went round the part; the front view (out of reach at phi 45) moved up.
    assert sorted(round(p.theta_deg) for p in poses) == [-150, -75, 0, 75, 150]
    # The joints landed off their commands, and the scans carry the pose the robot reports.
    assert all(np.abs(q - p.q).max() > 0 for q, p in zip(cell["executed"], poses))
    cloud, error = good
    assert error.median_mm <= 2.0
    assert error.p90_mm <= 2.0
    assert error.coverage > 0.4  # of the whole designed scene, its unseeable underside included
    assert np.allclose(np.linalg.norm(cloud.n_BQ, axis=1), 1.0)
    # The part's region is cut out even though the real part sits 5 mm and 3 deg off: few points
    # of the reconstructed scene lie on the actual part.
    from bestview_drake.io.meshes import load_mesh
    from bestview_drake.twin.truth import actual_part_pose

    scenario = cell["scenario"]
    part = load_mesh(scenario.part.file, units="m", field="part.file", source=None)
    part.apply_transform(actual_part_pose(scenario, cell["truth"]).GetAsMatrix4())
    on_part = surface_distances(cloud.p_BQ, part) < 0.001
    assert cloud.part_points_cut > 100 and on_part.mean() < 0.005


def test_a_calibration_5_mm_off_is_visibly_worse(cell, good):
    X_ES = pose(cell["scenario"].sensor.X_ES)
    _, correct = good
    X_wrong = RigidTransform([0.003, 0.004, 0.0]) @ X_ES  # 5 mm off, in E
    _, wrong = _error(cell, cell["scans"], X_wrong)
    assert wrong.median_mm > 1.5 and wrong.median_mm > 5 * correct.median_mm
    assert wrong.p90_mm > 3.0


def test_the_reported_poses_beat_the_commanded_ones(cell, good):
    """Section 5.3: the commanded pose is met only within the IK tolerance and the execution error."""
    scenario = cell["scenario"]
    X_ES = pose(scenario.sensor.X_ES)
    commanded = [SensorScan(s.name, s.p_SQ, commanded_X_BE(p, pose(scenario.robot.X_WB), X_ES))
                 for s, p in zip(cell["scans"], cell["poses"])]
    _, reported = good
    _, sent = _error(cell, commanded, X_ES)
    assert sent.p90_mm > 2 * reported.p90_mm


def test_recorded_scans_reproduce_the_twin_reconstruction(cell, tmp_path):
    csv = save_scans(tmp_path / "scans", cell["scans"][:2])
    loaded = load_scans(tmp_path / "scans", csv)
    for a, b in zip(loaded, cell["scans"][:2]):
        assert a.name == b.name and np.allclose(a.p_SQ, b.p_SQ) and a.X_BE.IsNearlyEqualTo(b.X_BE, 1e-12)


def test_a_scan_pose_blocked_by_an_unknown_obstacle_is_left_out(cell, caplog):
    from pydrake.common.schema import Transform

    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.reconstruction.acquisition import acquire, manual_poses
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell
    from bestview_drake.twin.truth import ObstacleConfig, TruthConfig

    first, second = cell["poses"][:2]
    box = ObstacleConfig(name="crate", box=[0.1, 0.1, 0.1], X_WO=Transform(RigidTransform(first.X_WS.translation())))
    sim = SimCell(real_cell(cell["scenario"], TruthConfig(obstacles=[box])), 0.02, 1.0)
    checker = reachability_checker(cell["scenario"])
    with caplog.at_level(logging.WARNING):
        poses, scans, _ = acquire(sim.robot, sim.camera, checker.check,
                                  lambda check: manual_poses(check, [first.X_WS, second.X_WS]))
    # The robot stopped on the crate at the first pose (a protective stop): left out, the second taken.
    assert "sensor_poses[0]: unreachable (the robot stopped (protective stop" in caplog.text and "crate" in caplog.text
    assert len(poses) == 1 and poses[0].X_WS.IsExactlyEqualTo(second.X_WS)
    assert len(scans) == 1 and len(scans[0].p_SQ) > 1000
