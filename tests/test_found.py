"""The calibrated "found" decision (`perception.found`) on synthetic scans of the demo part."""

import numpy as np
import pytest

from bestview_drake.perception.found import decide, found_evidence
from bestview_drake.perception.nominal import near_roi, nominal_of
from bestview_drake.perception.scene import prepare_scene
from bestview_drake.perception.score import score_pose
from bestview_drake.scenario.matching import MatcherConfig
from tests.test_matching import X_CP, _pose, model, part  # noqa: F401 (fixtures)
from tests.test_nominal import empty_scan, scan  # noqa: F401 (fixtures)

CONFIG = MatcherConfig()


def _evidence(model, p_CQ, X):
    scene = prepare_scene(p_CQ, None, np.zeros(3), model.diameter_m, CONFIG,
                          near_roi(model, nominal_of(model, X_CP, CONFIG)))
    return found_evidence(X, model, scene, CONFIG, score_pose(X, model, scene, CONFIG, visibility=False).score)


def test_the_true_pose_is_found_with_its_silhouette_on_depth_edges(model, scan):
    e = _evidence(model, scan, X_CP)
    assert decide(e, CONFIG), e.words()
    assert e.support > 0.9 and e.free_space < 0.02 and e.silhouette > 0.4, e.words()


def test_the_pose_without_the_part_is_not_found(model, empty_scan):
    e = _evidence(model, empty_scan, X_CP)
    assert not decide(e, CONFIG) and e.support < 0.3, e.words()


@pytest.mark.parametrize("shift_mm", [(15.0, 0.0, 0.0), (0.0, 0.0, -8.0)])
def test_a_pose_beside_or_sunk_below_the_part_is_not_found(model, scan, shift_mm):
    """Moved sideways over the table, or sunk into it: the sensor saw through it, or its
    silhouette lies on the continuous table."""
    e = _evidence(model, scan, X_CP @ _pose([0.0, 0.0, 0.0], np.array(shift_mm) / 1000))
    assert not decide(e, CONFIG), e.words()
    assert e.free_space > CONFIG.found_max_through or e.silhouette < CONFIG.found_min_silhouette or \
        e.support < CONFIG.found_min_support, e.words()
