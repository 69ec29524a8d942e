"""The match's margin over a pose far from it: a symmetric part has none, an asymmetric one does."""

import math

import numpy as np
import pytest
import trimesh

from bestview_drake.offline.evaluation import Outcome
from bestview_drake.perception.matcher import far_in_pose, match_surface
from bestview_drake.perception.model import load_model
from bestview_drake.scenario.matching import MatcherConfig
from tests.test_matching import X_CP, _posed, _table, raycast_depth, scan_points


def _margin(mesh, tmp_path):
    model = load_model(mesh, MatcherConfig(), tmp_path)
    match = match_surface(model, scan_points(raycast_depth([_posed(mesh, X_CP), _posed(_table(), X_CP)])))
    assert match.found and match.hypotheses > 1
    return match


def test_a_box_cannot_be_told_from_its_flip_and_the_demo_part_can(tmp_path):
    from bestview_drake.paths import SCENES_DIR

    # A block with two bumps at opposite corners: the same after a half turn about z.
    block = trimesh.creation.box(extents=(0.06, 0.04, 0.02))
    block.apply_translation((0, 0, 0.01))  # on the table
    bumps = [trimesh.creation.box(extents=(0.015, 0.015, 0.015),
                                  transform=trimesh.transformations.translation_matrix((s * 0.02, s * 0.012, 0.0275)))
             for s in (1, -1)]
    twin = trimesh.util.concatenate([block, *bumps])
    demo = trimesh.load(SCENES_DIR / "meshes" / "demo_part.obj", force="mesh")
    symmetric, asymmetric = _margin(twin, tmp_path / "twin"), _margin(demo, tmp_path / "demo")
    assert symmetric.score > 0.2 and asymmetric.score > 0.2  # both found, and scored alike
    assert symmetric.margin < 0.02 < 0.05 < asymmetric.margin
    assert asymmetric.margin <= asymmetric.score + 1e-9


def test_far_in_pose_and_the_objective_scaled_by_the_margin():
    X = np.eye(4)
    flipped = np.diag([-1.0, -1.0, 1.0, 1.0])  # 180 deg about z
    nudged = np.eye(4)
    nudged[:3, 3] = [0.002, 0.0, 0.0]
    assert far_in_pose(X, flipped, 0.1) and not far_in_pose(X, nudged, 0.1)
    shifted = np.eye(4)
    shifted[:3, 3] = [0.02, 0.0, 0.0]
    assert far_in_pose(X, shifted, 0.1)  # more than 0.1 d
    outcome = lambda margin, correct=True: Outcome(0.4, correct, 0.1, 0.1, 0.1, 0.1, True, margin, 0.02)  # noqa: E731
    assert outcome(0.05).objective_score == pytest.approx(0.4)
    assert outcome(0.01).objective_score == pytest.approx(0.2)
    assert outcome(0.0).objective_score == 0.0 and outcome(0.05, correct=False).objective_score == 0.0
    assert outcome(math.nan).objective_score == pytest.approx(0.4)  # no margin known: the score
