"""Measuring against the fixture and verdicts that say what they know (issue 13, points 3 and 4).

The core (`perception.fixture`) on synthetic surfaces: a corner of three planes pins a correction
down and the registration recovers it; one plane leaves it free. Then the demo cell's twin at the
realistic error level (seed 1: the sensor pose about 2.4 mm off at the part), two views, no
mapping: a correct part passes fixture-referenced where the base frame alone fails it, a part
3 mm off fails with its deviation, an absent part is missing; and the box cell, whose fixture is
one plane under the part, falls back to the base frame and says so.
"""

import dataclasses
import json
import textwrap
import types

import numpy as np
import pytest
import trimesh
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.cli.inspect import EXIT_STATUS
from bestview_drake.geometry.poses import pose_list
from bestview_drake.online.manual_plan import write_manual_plan
from bestview_drake.perception.measure import fixture_support, nominal_evidence
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import load_plan
from bestview_drake.online.sequence import inspect
from bestview_drake.online.verdict import deviation, judge, nearest_equivalent
from bestview_drake.online.verdict_file import (
    ABSENT,
    BASE,
    FAIL,
    FIXTURE,
    MISSING,
    PASS,
    STATUSES,
    UNDETERMINED,
    Attempt,
    FixtureSummary,
    MapSummary,
    Verdict,
    load_verdict_json,
    save_verdict_json,
)
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.fixture import fixture_model, register_fixture
from bestview_drake.perception.model import part_model
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario.inspection import FixtureConfig, RegistrationSettings
from bestview_drake.twin.cell import real_cell
from bestview_drake.twin.sim import SimCell
from bestview_drake.twin.truth import ErrorsConfig, TruthConfig
from tests.conftest import write_box

# The core.

def _plane(centre, e_1, e_2, half: float, step: float = 0.002):
    """Points (N, 3) of a square of side 2 half in the plane spanned by e_1, e_2 and its normal (N, 3)."""
    u = np.arange(-half, half + 1e-9, step)
    a, b = (g.ravel() for g in np.meshgrid(u, u))
    p = np.asarray(centre) + a[:, None] * np.asarray(e_1) + b[:, None] * np.asarray(e_2)
    return p, np.tile(np.cross(e_1, e_2), (len(p), 1))


def _corner():
    """The inside of a box corner: the floor z = 0 and the walls x = 0 and y = 0 (normals inwards)."""
    x, y, z = np.eye(3)
    planes = [_plane([0.06, 0.06, 0.0], x, y, 0.06), _plane([0.0, 0.06, 0.06], y, z, 0.06),
              _plane([0.06, 0.0, 0.06], z, x, 0.06)]
    return np.vstack([p for p, _ in planes]), np.vstack([n for _, n in planes])


PART = np.array([[0.06, 0.06, 0.01]])  # a "part" standing on the floor, its region cut out
VIEWPOINT = np.array([0.4, 0.4, 0.4])


def test_the_registration_recovers_a_sensor_pose_error_on_a_corner():
    p_WF, n_WF = _corner()
    model = fixture_model(p_WF, n_WF, PART, margin_m=0.02)
    assert len(model.p_WF) < len(p_WF)  # the part's region is cut out
    X_RW = RigidTransform(RollPitchYaw(0.002, -0.003, 0.004), [0.002, -0.0015, 0.001]).GetAsMatrix4()
    rng = np.random.default_rng(0)
    p_RQ = (p_WF + rng.normal(scale=0.0003, size=p_WF.shape)) @ X_RW[:3, :3].T + X_RW[:3, 3]
    fit = register_fixture(p_RQ, VIEWPOINT, model, PART[0], RegistrationSettings(depth_scale=False))
    assert fit.constrained and fit.reason == "" and fit.constraint > 0.05
    left = fit.X_WR @ X_RW  # what the correction leaves of the error: noise, 0.3 mm over 10^4 points
    np.testing.assert_allclose(left[:3, 3], 0.0, atol=1e-4)  # 0.1 mm
    np.testing.assert_allclose(left[:3, :3], np.eye(3), atol=5e-4)  # 0.5 mrad (the error: 5 mrad)
    sigma = np.sqrt(np.diag(fit.covariance))
    assert np.all(sigma > 0) and np.all(sigma[3:] < 1e-4) and np.all(sigma[:3] < 5e-4)
    mm, deg = fit.correction()
    assert 1.0 < mm < 5.0 and deg > 0.1


def test_the_depth_scale_is_told_from_a_translation_where_the_fixture_has_depth():
    # Three planes through one corner cannot tell a scaling about the sensor from a translation
    # (each plane's residual moves by a constant): with the scale, the corner leaves a motion free.
    p_WF, n_WF = _corner()
    model = fixture_model(p_WF, n_WF, PART, margin_m=0.02)
    corner = register_fixture(*_scaled(p_WF, 0.005), model, PART[0], RegistrationSettings(min_constraint=0.5))
    assert not corner.constrained and "leave the correction free" in corner.reason
    # Then the registration goes on without the scale (the corner constrains a rigid correction).
    rigid_corner = register_fixture(*_scaled(p_WF, 0.005), model, PART[0])
    assert rigid_corner.constrained and not rigid_corner.scale_estimated and abs(rigid_corner.depth_scale) < 1e-12
    # A platform 100 mm above the floor tells them apart, weakly (the demo's and the suite's
    # assemblies, with more depth, constrain it well: bench/inspection/fixture_check.md).
    platform, up = _plane([0.2, 0.2, 0.1], *np.eye(3)[:2], 0.06)
    p_WF, n_WF = np.vstack([p_WF, platform]), np.vstack([n_WF, up])
    model = fixture_model(p_WF, n_WF, PART, margin_m=0.02)
    weak = RegistrationSettings(min_constraint=1e-4)
    rigid = register_fixture(*_scaled(p_WF, 0.005), model, PART[0], dataclasses.replace(weak, depth_scale=False))
    fit = register_fixture(*_scaled(p_WF, 0.005), model, PART[0], weak)
    assert fit.constrained and fit.scale_estimated and corner.constraint < 1e-6 < fit.constraint
    assert fit.depth_scale == pytest.approx(0.005, abs=1e-4)
    assert fit.rms_m < 0.1 * rigid.rms_m  # what a rigid correction cannot explain


def _scaled(p_WF, scale):
    """(the points as a sensor at VIEWPOINT with a depth scale error measures them, VIEWPOINT)."""
    return VIEWPOINT + (1 + scale) * (p_WF - VIEWPOINT), VIEWPOINT


def test_one_plane_leaves_the_correction_free_and_no_points_are_too_few():
    p_WF, n_WF = _plane([0.06, 0.06, 0.0], *np.eye(3)[:2], 0.06)
    model = fixture_model(p_WF, n_WF, PART, margin_m=0.02)
    fit = register_fixture(p_WF + [0.0, 0.0, 0.001], VIEWPOINT, model, PART[0])
    assert not fit.constrained and fit.constraint < 1e-6 and "leave the correction free" in fit.reason
    none = register_fixture(np.zeros((0, 3)), VIEWPOINT, model, PART[0], RegistrationSettings())
    assert not none.constrained and "too few points" in none.reason


def test_the_sensor_pose_error_grows_with_the_lever_to_the_part():
    from bestview_drake.perception.measure import sensor_pose_covariance

    covariance = sensor_pose_covariance(np.zeros(3), [0.0, 0.0, 0.5], 0.001, np.radians(0.2))
    sigma = np.sqrt(np.diag(covariance))
    np.testing.assert_allclose(sigma[:3], np.radians(0.2))
    # At 0.5 m along z a rotation about x or y moves the part by 0.5 m x 0.2 deg = 1.75 mm.
    np.testing.assert_allclose(sigma[3:], [np.hypot(1e-3, 0.5 * np.radians(0.2))] * 2 + [1e-3], rtol=1e-9)


def test_the_evidence_says_a_part_is_there_even_where_no_pose_is_pinned():
    """A cylinder turned about its axis lays its surface where the nominal one does: the score's
    constraint test zeroes every match, but the part is there (`measure.Evidence`), not missing;
    an empty place (the plate under it) shows none of it."""
    angle = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    height = np.linspace(0.0, 0.04, 20)
    a, h = (v.ravel() for v in np.meshgrid(angle, height))
    n = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    cylinder = types.SimpleNamespace(p_PD=np.column_stack([0.02 * n[:, :2], h]), n_PD=n)
    sensor = np.array([0.4, 0.0, 0.02])
    turned = np.column_stack([0.02 * np.cos(a + 1.3), 0.02 * np.sin(a + 1.3), h])
    there = nominal_evidence(cylinder, np.eye(4), turned, sensor, 0.002)
    assert there.surface > 0.95 and there.present(0.2)
    plate = np.column_stack([np.random.default_rng(0).uniform(-0.1, 0.1, (4000, 2)), np.zeros(4000)])
    empty = nominal_evidence(cylinder, np.eye(4), plate, sensor, 0.002)
    assert empty.surface < 0.1 and not empty.present(0.2)
    assert nominal_evidence(cylinder, np.eye(4), np.zeros((0, 3)), sensor, 0.002).surface == 0.0


def test_a_free_match_on_the_fixture_is_told_from_the_part():
    """Where the part is absent, the free search may lay the part on the fixture's own surfaces (a
    false match): its support is the fixture's CAD; the part standing anywhere else is not."""
    from scipy.spatial import cKDTree

    plate, _ = _plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.1)
    square, normals = _plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.02)
    part = types.SimpleNamespace(p_PD=square, n_PD=normals)
    sensor, tree = np.array([0.0, 0.0, 0.5]), cKDTree(plate)
    raised = RigidTransform([0.0, 0.0, 0.03]).GetAsMatrix4()
    scan = np.vstack([plate, square + [0.0, 0.0, 0.03]])
    assert fixture_support(part, np.eye(4), scan, sensor, tree, 0.002) == 1.0  # laid on the plate
    assert fixture_support(part, raised, scan, sensor, tree, 0.002) == 0.0  # the part, 30 mm above it
    assert fixture_support(part, raised, plate, sensor, tree, 0.002) == 0.0  # nothing there: no support


def _exact(mesh, distance_m=0.0004):
    """The exact symmetries S of a mesh's dense samples (`symmetry.twins` at distance_m)."""
    from bestview_drake.perception.sampling import sample_oriented
    from bestview_drake.perception.symmetry import near_symmetries, twins

    p, n = sample_oriented(mesh, 0.002, 0)
    dense_p, dense_n = sample_oriented(mesh, 0.0015, 1)
    return [t.S for t in twins(dense_p, dense_n, near_symmetries(p, n, 0.002, most=6), distance_m) if t.exact]


def test_the_deviation_is_taken_from_the_nominal_pose_an_exactly_symmetric_part_cannot_be_told_from():
    """A 60 x 40 x 30 mm box maps onto itself under the half turns about its axes: one turned a half
    turn about z is at its nominal pose; a keyed one is not (its key breaks the symmetry)."""
    box = trimesh.creation.box([0.06, 0.04, 0.03])
    exact = _exact(box)
    assert len(exact) == 3 and all(np.isclose(np.trace(S[:3, :3]), -1.0) for S in exact)
    X_WPn = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.1, 0.02]).GetAsMatrix4()
    half_turn = np.diag([-1.0, -1.0, 1.0, 1.0])
    X_WPe = X_WPn @ half_turn @ RigidTransform([0.001, 0, 0]).GetAsMatrix4()
    turned = deviation(nearest_equivalent(X_WPn, X_WPe, exact), X_WPe)
    # S is refined onto the surface (`symmetry.refine`): good to a hundredth of a degree and millimetre.
    assert turned.angle_deg < 0.05 and turned.distance_mm == pytest.approx(1.0, abs=0.05)
    assert deviation(nearest_equivalent(X_WPn, X_WPe, []), X_WPe).angle_deg == pytest.approx(180.0)
    key = trimesh.creation.box([0.01, 0.01, 0.01])
    key.apply_translation([0.035, 0.0, 0.0])
    assert all(not np.allclose(S[:3, :3], half_turn[:3, :3], atol=0.01) for S in _exact(trimesh.util.concatenate([box, key])))


def test_a_small_feature_makes_the_twin_a_defect_but_the_body_alone_is_exact():
    """A revolved bottle whose nozzle sits 7 mm off its axis (issue 23): its body covers itself
    under the half turn about z within the score's 2 % of d nearly everywhere, but the nozzle's
    samples (about 4 %) leave the surface: the twin is to be detected, not taken modulo. A plain
    cylinder of its body maps onto itself within 0.4 mm everywhere: exact."""
    from bestview_drake.suite.parts import nozzle_bottle

    bottle = nozzle_bottle()
    assert _exact(bottle) == []
    body = trimesh.creation.cylinder(0.022, 0.06, sections=48)
    body.apply_translation([0, 0, 0.03])
    assert len(_exact(body)) >= 1


def test_the_deviation_carries_its_uncertainty_and_straddling_is_undetermined():
    covariance = np.diag([0.0, 0.0, 0.0, 0.0005**2, 0.0002**2, 0.0])  # v_x 0.5 mm, v_y 0.2 mm
    X = np.eye(4)
    X[:3, 3] = [0.002, 0.0, 0.0]
    dev = deviation(np.eye(4), X, covariance, np.zeros(3))
    assert dev.distance_mm == pytest.approx(2.0)
    np.testing.assert_allclose(dev.translation_sigma_mm, [0.5, 0.2, 0.0], atol=1e-9)
    assert dev.distance_sigma_mm == pytest.approx(0.5) and dev.angle_sigma_deg == pytest.approx(0.0)
    assert judge(dev, 2.0, 1.0, 3.0)[0] == UNDETERMINED and "straddles" in judge(dev, 2.0, 1.0, 3.0)[1]
    assert judge(dev, 3.6, 1.0, 3.0)[0] == PASS and judge(dev, 0.4, 1.0, 3.0)[0] == FAIL
    assert judge(deviation(np.eye(4), X), 2.5, 1.0, 3.0)[0] == PASS  # no covariance: the value alone
    # A rotation about a point away from the part origin moves the origin: its sigma follows.
    turned = deviation(np.eye(4), np.eye(4), np.diag([0.0, 0.0, 0.001**2, 0.0, 0.0, 0.0]), [0.0, -0.01, 0.0])
    np.testing.assert_allclose(turned.translation_sigma_mm, [0.01, 0.0, 0.0], atol=1e-9)
    assert turned.angle_sigma_deg == pytest.approx(np.degrees(0.001))


def test_missing_has_its_own_exit_status_and_old_verdict_files_still_read(tmp_path):
    assert STATUSES == ("pass", "fail", "missing", "undetermined")
    assert EXIT_STATUS == {"pass": 0, "fail": 1, "undetermined": 3, "missing": 4}
    dev = deviation(np.eye(4), np.eye(4), np.eye(6) * 1e-8, np.zeros(3))
    verdict = Verdict(PASS, "fine", dev, 2.0, 1.0, 0.3, 1, pose_list(np.eye(4)), pose_list(np.eye(4)),
                      [Attempt(1, 55.0, -116.0, "matched", reference=FIXTURE)], MapSummary(), 0, 10, 1.0,
                      reference=FIXTURE, deviation_fixture=dev, deviation_base=dev,
                      fixture=FixtureSummary("registered", "", 900, 0.1, 0.3, 2.4, 0.1, pose_list(np.eye(4))),
                      uncertainty_sigmas=3.0)
    again = load_verdict_json(save_verdict_json(tmp_path / "verdict.json", verdict))
    assert again == verdict
    old = tmp_path / "old.json"  # a verdict written before the fixture referencing
    data = json.loads((tmp_path / "verdict.json").read_text())
    for name in ("reference", "deviation_fixture", "deviation_base", "fixture", "uncertainty_sigmas"):
        data.pop(name)
    for name in ("translation_sigma_mm", "rotation_sigma_deg", "distance_sigma_mm", "angle_sigma_deg"):
        data["deviation"].pop(name)
    old.write_text(json.dumps(data))
    legacy = load_verdict_json(old)
    assert legacy.fixture is None and legacy.reference == "" and np.isnan(legacy.deviation.distance_sigma_mm)


# The demo cell at the realistic level.

@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo scenario without mapping, a plan of two views, its planning scene, IK checker and part."""
    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    inspection = dataclasses.replace(scenario.inspection, scan=dataclasses.replace(scenario.inspection.scan, waypoints=[]))
    scenario = dataclasses.replace(scenario, inspection=inspection)
    checker = reachability_checker(scenario)
    plan_dir = tmp_path_factory.mktemp("plan")
    write_manual_plan(scenario, [(55, -116, 0.30), (55, -96, 0.29)], plan_dir, checker)
    return dict(scenario=scenario, checker=checker, views=load_plan(plan_dir),
                scene=PlanningScene(scenario, inspection.motion.margin_m), model=part_model(scenario))


def _inspect(cell, truth: TruthConfig):
    scenario = cell["scenario"]
    config = scenario.inspection
    twin = SimCell(real_cell(scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
    return inspect(scenario, cell["views"], twin.robot, twin.camera, config=config, scene=cell["scene"],
                   reach_check=cell["checker"].check, model=cell["model"]).verdict


REALISTIC = TruthConfig(errors=ErrorsConfig(level="realistic"), seed=1)


def test_a_correct_part_passes_against_the_fixture_where_the_base_frame_fails_it(demo):
    verdict = _inspect(demo, REALISTIC)
    tol = demo["scenario"].inspection.tolerance
    assert verdict.status == PASS and verdict.reference == FIXTURE and verdict.fixture.status == "registered"
    assert verdict.deviation == verdict.deviation_fixture and verdict.deviation.distance_mm < 0.5
    assert verdict.deviation_base.distance_mm > tol.translation_mm  # the sensor pose's error alone
    # In the base frame the reported sensor pose's uncertainty (1 mm, 0.2 deg) is carried too.
    assert verdict.deviation_base.distance_sigma_mm > 1.0
    assert judge(verdict.deviation_base, tol.translation_mm, tol.rotation_deg, 0.0)[0] == FAIL
    assert verdict.fixture.correction_mm > 1.5 and verdict.fixture.inliers >= 1000
    assert 0 < verdict.deviation.distance_sigma_mm < 0.2 and 0 < verdict.deviation.angle_sigma_deg < 0.2


def test_a_part_3_mm_off_fails_with_its_deviation_and_at_its_value_is_undetermined(demo):
    X_WP = pose(demo["scenario"].part.X_WP) @ RigidTransform([0.0, 0.003, 0.0])
    verdict = _inspect(demo, dataclasses.replace(REALISTIC, part_X_WP=Transform(X_WP)))
    dev = verdict.deviation
    assert verdict.status == FAIL and verdict.reference == FIXTURE
    assert abs(dev.distance_mm - 3.0) <= 0.5 and abs(dev.translation_mm[1] - 3.0) <= 0.5
    assert f"{dev.distance_mm:.2f} +- " in verdict.reason
    # With the tolerance at the measured value, the interval straddles it.
    assert judge(dev, dev.distance_mm, 1.0, verdict.uncertainty_sigmas)[0] == UNDETERMINED


def test_an_absent_part_is_missing_never_a_deviation(demo):
    verdict = _inspect(demo, dataclasses.replace(REALISTIC, part_present=False))
    assert verdict.status == MISSING and verdict.deviation is None and verdict.deviation_fixture is None
    assert verdict.deviation_base is None and verdict.X_WP_estimated == []
    assert [a.outcome for a in verdict.attempts] == [ABSENT, ABSENT]
    assert "missing" in verdict.summary().lower() and "mm" not in verdict.reason


# A fixture seen as one plane.

@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """The box cell: a stepped block (no symmetry) on a 0.4 x 0.4 x 0.1 m block (one plane around
    the part), no noise."""
    folder = tmp_path_factory.mktemp("box")
    write_box(folder / "block.stl", (0.4, 0.4, 0.1), center=(0.0, 0.0, 0.05))
    step = trimesh.util.concatenate([trimesh.creation.box(extents=(0.06, 0.04, 0.03)),
                                     trimesh.creation.box(extents=(0.02, 0.04, 0.02))])
    step.vertices[len(step.vertices) // 2:] += [0.02, 0.0, 0.025]  # the second box on one end of the first
    step.vertices[:, 2] += 0.015
    step.export(folder / "part.obj")
    (folder / "box.yaml").write_text(textwrap.dedent("""\
        scene: {file: block.stl, X_WA: {translation: [0.6, 0.0, 0.0]}}
        part: {file: part.obj, X_WP: {translation: [0.6, 0.0, 0.1], rotation: !Rpy {deg: [0, 0, 20]}}}
        sensor: {noise: {enabled: false}}
        inspection: {scan: {waypoints: []}}
        """))
    scenario = load_scenario(folder / "box.yaml")
    scenario = dataclasses.replace(scenario, inspection=dataclasses.replace(
        scenario.inspection, fixture=FixtureConfig(radius_m=0.15)))
    checker = reachability_checker(scenario)
    write_manual_plan(scenario, [(40, 180, 0.3)], folder / "plan", checker)
    return dict(scenario=scenario, checker=checker, views=load_plan(folder / "plan"),
                scene=PlanningScene(scenario, scenario.inspection.motion.margin_m), model=part_model(scenario))


def test_a_fixture_seen_as_one_plane_falls_back_to_the_base_frame_and_says_so(box, caplog):
    with caplog.at_level("WARNING", logger="bestview_drake.perception.measure"):
        verdict = _inspect(box, TruthConfig(seed=1))
    assert verdict.reference == BASE and verdict.deviation == verdict.deviation_base
    assert verdict.deviation_fixture is None
    assert verdict.fixture.status == "fallback" and "leave the correction free" in verdict.fixture.reason
    assert "measured in the base frame" in verdict.reason
    assert any("not seen well enough" in r.getMessage() for r in caplog.records)
    # The exact cell: the base frame's value is right, but it carries the reported sensor pose's
    # uncertainty (1 mm, 0.2 deg by default: a few mm at the part), which straddles 2 mm.
    assert verdict.deviation.distance_mm < 1.0 and verdict.deviation.distance_sigma_mm > 1.0
    assert verdict.status == UNDETERMINED and "straddles" in verdict.reason


def _keyed_cylinder(turn: float, step: float = 0.001):
    """Points (N, 3) and outward normals of a 25 mm cylinder (axis z, 50 mm tall) with a key (10 mm
    wide, 6 mm proud, full height) on its +x side, turned by `turn` about z."""
    height = np.arange(0.0, 0.05, step)
    angle = np.arange(0, 2 * np.pi, step / 0.025)
    key = np.abs(0.025 * angle - 0.025 * np.pi) > 0.025 * np.pi - 0.005  # the arc under the key
    a, h = (v.ravel() for v in np.meshgrid(angle[~key], height))
    side = np.column_stack([0.025 * np.cos(a), 0.025 * np.sin(a), h])
    side_n = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    y, h = (v.ravel() for v in np.meshgrid(np.arange(-0.005, 0.005, step), height))
    face = np.column_stack([np.full_like(y, 0.031), y, h])
    r, h = (v.ravel() for v in np.meshgrid(np.arange(0.025, 0.031, step), height))
    walls = np.vstack([np.column_stack([r, np.full_like(r, s * 0.005), h]) for s in (-1, 1)])
    walls_n = np.vstack([np.tile([0.0, s, 0.0], (len(r), 1)) for s in (-1, 1)])
    p = np.vstack([side, face, walls])
    n = np.vstack([side_n, np.tile([1.0, 0.0, 0.0], (len(face), 1)), walls_n])
    R = RollPitchYaw(0.0, 0.0, turn).ToRotationMatrix().matrix()
    return p @ R.T, n @ R.T, np.r_[np.zeros(len(side), bool), np.ones(len(face) + len(walls), bool)]


def test_free_space_rules_out_the_nominal_pose_of_a_keyed_cylinder_turned_with_its_key_hidden():
    """Turned half about its axis, a keyed cylinder lays its surface where the nominal one does,
    save the key: no match pins its pose, but the sensor sees through where the nominal key would
    be, beyond any pose within the tolerances (`measure.free_space_test`): the nominal is ruled out.
    At its nominal pose, and moved within the tolerances (whose edges uncover slivers of the
    cylinder behind the key), it is not."""
    from bestview_drake.perception.measure import CONTRADICTED_SHARE, free_space_test
    from bestview_drake.scenario.matching import MatcherConfig

    p_PD, n_PD, key = _keyed_cylinder(0.0)
    model = types.SimpleNamespace(p_PD=p_PD, n_PD=n_PD, p_PO=np.array([0.0, 0.0, 0.025]), diameter_m=0.07)
    S = np.eye(4)
    S[:3, :3] = RollPitchYaw(0.0, 0.0, np.pi).ToRotationMatrix().matrix()
    telling = [(S, key)]
    sensor = np.array([0.35, 0.05, 0.1])
    wall = np.column_stack([np.full(20000, -0.1), np.random.default_rng(0).uniform(-0.1, 0.1, (20000, 2))])
    envelope = 0.002 + 0.031 * np.radians(1.0)

    def scan(turn, shift=(0.0, 0.0, 0.0)):
        p, n, _ = _keyed_cylinder(turn)
        p = p + shift
        facing = np.einsum("ij,ij->i", n, sensor - p) > 0
        return np.vstack([p[facing], wall])

    config = MatcherConfig()
    flipped = free_space_test(model, np.eye(4), telling, scan(np.pi), sensor, config, envelope)
    assert flipped.contradicted and flipped.share > 0.3 and "180 deg twin" in flipped.which
    for turn, shift in ((0.0, (0, 0, 0)), (np.radians(1.0), (0, 0, 0)), (np.radians(1.0), (0, 0.002, 0))):
        there = free_space_test(model, np.eye(4), telling, scan(turn, shift), sensor, config, envelope)
        assert not there.contradicted and there.share < CONTRADICTED_SHARE
    # The whole part alone does not tell: the key is a small share of it.
    assert free_space_test(model, np.eye(4), [], scan(np.pi), sensor, config, envelope).share < flipped.share
