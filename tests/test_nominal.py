"""The nominal search (the inspection case) and the noise-aware score, on synthetic scans."""

import json

import numpy as np
import pytest
import trimesh

from bestview_drake.cli import main
from bestview_drake.io.pointclouds import save_ply
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.matcher import match_near, match_surface
from bestview_drake.perception.model import load_model
from bestview_drake.perception.noise import DepthNoise, inlier_distance_m, measure_noise
from bestview_drake.perception.nominal import nominal_of
from bestview_drake.scenario.matching import MatcherConfig
from tests.test_matching import X_CP, _errors, _pose, _posed, _table, model, part, raycast_depth, scan_points  # noqa: F401 (the demo part and its model, fixtures)

#: The nominal pose is off the true one by 15 mm and about 15 degrees: a misplaced part, found.
OFFSET = _pose([10.0, -8.0, 6.0], [0.012, -0.006, 0.006])


@pytest.fixture(scope="module")
def scan(part) -> np.ndarray:
    clutter = trimesh.creation.cylinder(radius=0.015, height=0.05,
                                        transform=trimesh.transformations.translation_matrix((0.07, 0.05, 0.025)))
    return scan_points(raycast_depth([_posed(part, X_CP), _posed(_table(), X_CP), _posed(clutter, X_CP)]))


@pytest.fixture(scope="module")
def empty_scan() -> np.ndarray:
    """The table and a clutter block where the part should be, no part."""
    block = trimesh.creation.box(extents=(0.03, 0.02, 0.015),
                                 transform=trimesh.transformations.translation_matrix((0.0, 0.0, 0.0075)))
    return scan_points(raycast_depth([_posed(_table(), X_CP), _posed(block, X_CP)]))


def _noisy(p: np.ndarray, sigma_1m_m: float, seed: int = 0) -> np.ndarray:
    """p (N, 3) with depth noise of sigma_1m (r / 1 m)^2 along each point's ray (a triangulating sensor)."""
    r = np.linalg.norm(p, axis=1, keepdims=True)
    return p * (1 + np.random.default_rng(seed).normal(0, sigma_1m_m, (len(p), 1)) * r)  # dr = sigma_1m r^2


def test_the_nominal_search_finds_a_displaced_part(model, scan):
    nominal = X_CP @ OFFSET
    near = nominal_of(model, nominal, MatcherConfig())
    distance, angle = near.offsets(X_CP, model)
    assert 0.01 < distance < near.distance_m and np.degrees(angle) > 10  # really displaced, within the limits
    match = match_near(model, scan, nominal)
    te_mm, re_deg = _errors(match.X_CP, X_CP)
    assert match.found and te_mm < 1.0 and re_deg < 0.5, (te_mm, re_deg)
    assert match.score > 0.2  # its speed is bench/matching's, not a unit test's


def test_the_nominal_search_says_not_found_without_the_part(model, empty_scan):
    match = match_near(model, empty_scan, X_CP @ OFFSET)
    assert not match.found and match.score < MatcherConfig().min_found_score


def test_a_part_beyond_the_limits_is_not_found(model, scan):
    far = X_CP @ _pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    far[:3, 3] += [0.0, 0.06, 0.0]  # 6 cm beside the part, limits 3 cm and 30 deg
    match = match_near(model, scan, far)
    assert not match.found or nominal_of(model, far, MatcherConfig()).admits(match.X_CP, model)
    assert not match.found


def test_restricted_votes_give_only_near_nominal_peaks(model, scan):
    from bestview_drake.perception.backends.ppf import PpfBackend
    from bestview_drake.perception.nominal import near_roi
    from bestview_drake.perception.scene import prepare_scene

    config = MatcherConfig()
    near = nominal_of(model, X_CP @ OFFSET, config)
    scene = prepare_scene(scan, None, np.zeros(3), model.diameter_m, config, near_roi(model, near))
    hypotheses = PpfBackend(model, config).hypotheses(scene, near)
    assert hypotheses
    for h in hypotheses:  # refined near-nominal clusters stay near: at most the vote slack beyond
        distance, angle = near.offsets(h.X_CP, model)
        assert distance < near.distance_m + config.sampling_rel * model.diameter_m + 0.01
        assert np.degrees(angle) < config.nominal_angle_deg + config.angle_step_deg + 10


def test_no_match_is_found_with_score_zero(model):
    plane = trimesh.creation.box(extents=(0.3, 0.3, 0.01))
    scan = scan_points(raycast_depth([_posed(plane, X_CP)]))
    for match in (match_surface(model, scan), match_near(model, scan, X_CP)):
        assert not match.found and match.score < MatcherConfig().min_found_score


def test_measured_noise_follows_the_range_squared():
    rng = np.random.default_rng(1)
    for z, sigma_1m in [(0.5, 0.003), (1.0, 0.003), (1.5, 0.003), (1.0, 0.0)]:
        u, v = np.meshgrid(np.arange(-100, 100), np.arange(-80, 80))
        plane = np.stack([u * z / 600.0, v * z / 600.0, np.full(u.shape, z)], axis=-1).reshape(-1, 3)
        noise = measure_noise(_noisy(plane, sigma_1m, int(rng.integers(1000))), np.zeros(3))
        assert noise.source == "measured"
        assert abs(noise.sigma_1m_m - sigma_1m) < 0.15 * sigma_1m + 1e-5, (z, noise.sigma_1m_m)
        assert abs(noise.spacing_1m_m - 1 / 600.0) < 0.2 / 600.0


def test_the_inlier_tolerance_grows_with_range_and_noise():
    base = 0.002
    clean, kinect = DepthNoise(0.0), DepthNoise(0.003, "preset")
    assert inlier_distance_m(1.0, clean, base, 3.0) == pytest.approx(base)
    near, far = inlier_distance_m(np.array([0.5, 1.5]), kinect, base, 3.0)
    assert base < near < far and far == pytest.approx(np.hypot(base, 3 * 0.003 * 1.5**2))
    assert inlier_distance_m(1.5, DepthNoise(0.006), base, 3.0) > far


def test_a_correct_match_scores_on_a_noisy_scan_as_on_a_clean_one(part, tmp_path):
    # The part 0.9 m away, with the depth noise of a Kinect v1 (3 mm at 1 m): the fixed tolerance
    # (noise_sigmas 0) loses much of the part, the noise-aware one scores it as the clean scan.
    X_far = X_CP.copy()
    X_far[:3, 3] = [0.02, -0.01, 0.9]
    clean = scan_points(raycast_depth([_posed(part, X_far), _posed(_table(), X_far)]))
    noisy = _noisy(clean, 0.003)
    model = load_model(part, MatcherConfig(), tmp_path)
    scores = {}
    for name, cloud, sigmas in [("clean", clean, 3.0), ("noisy", noisy, 3.0), ("fixed", noisy, 0.0)]:
        config = MatcherConfig(noise_sigmas=sigmas, normal_tilt_deg=5.0 if sigmas else 0.0)
        match = match_near(model, cloud, X_far, config=config)
        scores[name] = match.score if match.found else 0.0
    assert scores["noisy"] > 0.8 * scores["clean"] and scores["noisy"] > scores["fixed"] + 0.05, scores


def test_match_command_nominal(scan, empty_scan, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    mesh = str(SCENES_DIR / "meshes" / "demo_part.obj")
    nominal = X_CP @ OFFSET
    (tmp_path / "nominal.json").write_text(json.dumps({"X_CP": nominal.tolist()}))
    code = main(["match", "--model", mesh, "--scene", str(save_ply(tmp_path / "scan.ply", scan)), "--nominal",
                 str(tmp_path / "nominal.json"), "--json"])
    record = json.loads(capsys.readouterr().out)
    assert code == 0 and record["found"] and np.allclose(record["nominal"], nominal)
    assert max(np.array(_errors(np.array(record["X_CP"]), X_CP)) / [1.0, 0.5]) < 1.0
    from scipy.spatial.transform import Rotation

    rpy = Rotation.from_matrix(nominal[:3, :3]).as_euler("xyz", degrees=True)
    numbers = [f"{v:.6f}" for v in list(nominal[:3, 3]) + list(rpy)]
    empty = str(save_ply(tmp_path / "empty.ply", empty_scan))
    assert main(["match", "--model", mesh, "--scene", empty, "--json", "--nominal", *numbers]) == 1
    record = json.loads(capsys.readouterr().out)
    assert not record["found"] and np.allclose(record["nominal"], nominal, atol=1e-5)
    assert record["X_CP"] is None  # not found: no pose, never the nominal echoed back (issue 23)
    (tmp_path / "lost.json").write_text(json.dumps(record))  # a not-found match is no nominal
    assert main(["match", "--model", mesh, "--scene", empty, "--nominal", str(tmp_path / "lost.json")]) == 2
    assert "X_CP is null" in capsys.readouterr().err
    (tmp_path / "bad.yaml").write_text("[[1, 0], [0, 1]]\n")
    for argv, words in [(["--nominal", "1", "2"], "six numbers"), (["--nominal", str(tmp_path / "bad.yaml")], "4 x 4"),
                        (["--nominal", *numbers, "--nominal-angle-deg", "0"], "nominal_angle_deg")]:
        assert main(["match", "--model", mesh, "--scene", empty, *argv]) == 2
        assert words in capsys.readouterr().err
