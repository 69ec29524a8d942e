"""The planner knows the uncertainty (issue 13, point 5): the smallest mounting error a view detects.

A 60 x 40 x 30 mm block at the origin, seen from 0.5 m: where three faces are seen every axis is
pinned down to tenths of a millimetre; where only its top is seen, sliding in the plane and
turning about its normal are free (infinite) while its normal and the tilts stay pinned; a scan
of the top alone, its points on the part found by `seen_surface`, says the same. The fixture's
correction adds its own uncertainty. The columns of views.csv, and a file written before them.
"""

import csv
import math

import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.io.views_csv import COLUMNS, DETECTABLE_COLUMNS, ViewRecord, load_views_csv, save_views_csv
from bestview_drake.offline.evaluation import detectable_errors, seen_surface

SIGMA_1M = 0.0016  # the D415's depth noise at 1 m (perception/noise.py)
SENSOR = np.array([0.3, 0.3, 0.3])


def _face(centre, e_1, e_2, half_1, half_2, step=0.002):
    u, v = np.meshgrid(np.arange(-half_1, half_1 + 1e-9, step), np.arange(-half_2, half_2 + 1e-9, step))
    p = np.asarray(centre) + u.ravel()[:, None] * e_1 + v.ravel()[:, None] * e_2
    return p, np.tile(np.cross(e_1, e_2), (len(p), 1))


x, y, z = np.eye(3)
TOP = _face([0, 0, 0.03], x, y, 0.03, 0.02)
FRONT_X = _face([0.03, 0, 0.015], y, z, 0.02, 0.015)
FRONT_Y = _face([0, 0.02, 0.015], z, x, 0.015, 0.03)


def test_three_faces_pin_every_axis_and_one_face_leaves_three_free():
    p, n = (np.vstack(a) for a in zip(TOP, FRONT_X, FRONT_Y))
    errors = detectable_errors(p, n, SENSOR, np.eye(4), SIGMA_1M)
    assert errors.shape == (6,) and np.all(np.isfinite(errors))
    assert np.all(errors[:3] < 0.1) and np.all(errors[3:] < 0.5)  # mm, deg: 1300 points at 0.43 m
    top = detectable_errors(*TOP, SENSOR, np.eye(4), SIGMA_1M)
    assert np.all(np.isinf(top[[0, 1, 5]]))  # the top alone leaves x, y and the turn about z free
    assert top[2] < 0.1 and np.all(top[3:5] < 0.5)  # its normal and the tilts stay pinned
    noisier = detectable_errors(p, n, SENSOR, np.eye(4), 2 * SIGMA_1M)
    np.testing.assert_allclose(noisier, 2 * errors)


def test_the_fixture_correction_adds_its_uncertainty():
    p, n = (np.vstack(a) for a in zip(TOP, FRONT_X, FRONT_Y))
    floor = _face([0, 0, 0], x, y, 0.1, 0.1, step=0.005)
    wall_x = _face([-0.05, 0, 0.05], y, z, 0.1, 0.05, step=0.005)
    wall_y = _face([0, -0.05, 0.05], z, x, 0.05, 0.1, step=0.005)
    p_F, n_F = (np.vstack(a) for a in zip(floor, wall_x, wall_y))
    alone = detectable_errors(p, n, SENSOR, np.eye(4), SIGMA_1M)
    referenced = detectable_errors(p, n, SENSOR, np.eye(4), SIGMA_1M, p_F, n_F)
    assert np.all(referenced > alone) and np.all(np.isfinite(referenced))
    on_floor = detectable_errors(p, n, SENSOR, np.eye(4), SIGMA_1M, *floor)  # a floor alone: slides free
    assert np.all(np.isinf(on_floor[[0, 1, 5]])) and np.all(np.isfinite(on_floor[[2, 3, 4]]))


def test_a_scan_of_one_face_leaves_its_plane_free_and_pins_its_normal():
    """The wiring's core: the scan's points on the part (`seen_surface`: near a sample whose
    normal faces the sensor), a floor's points and a hidden face's samples left out."""
    rng = np.random.default_rng(0)
    p_M, n_M = (np.vstack(a) for a in zip(TOP, FRONT_X, FRONT_Y, _face([-0.03, 0, 0.015], z, y, 0.015, 0.02)))
    floor, _ = _face([0, 0, 0], x, y, 0.1, 0.1, step=0.004)
    top, _ = TOP
    scan = np.vstack([top + rng.normal(scale=2e-4, size=top.shape), floor[np.abs(floor[:, 0]) > 0.04]])
    sensor = np.array([0.0, 0.0, 0.5])  # above: only the top faces it
    p, n = seen_surface(scan, sensor, n_M, cKDTree(p_M), 0.001)
    assert 0.9 * len(top) < len(p) <= len(top) and np.allclose(n, [0, 0, 1])  # edges: a side's sample may be nearer
    errors = detectable_errors(p, n, sensor, np.eye(4), SIGMA_1M)
    assert np.all(errors[[0, 1]] > 100) and errors[5] > 100  # slides in the face's plane, the turn about its normal
    assert errors[2] < 0.05 and np.all(errors[3:5] < 0.5)  # along its normal (mm), the tilts (deg)


def test_views_csv_has_the_columns_and_old_files_still_load(tmp_path):
    start = COLUMNS.index(DETECTABLE_COLUMNS[0])
    assert list(DETECTABLE_COLUMNS) == COLUMNS[start:start + 6]  # the six, together, in order
    record = ViewRecord(0.3, -0.35, 0.33, 0.0, 0.0, 0.0, 1.0, 1, 0.4, 55.0, -116.0, -2000.4, 0, "bo", "reachable",
                        **dict(zip(DETECTABLE_COLUMNS, [0.05, 0.06, 0.07, 0.1, 0.2, math.inf])))
    path = save_views_csv(tmp_path / "views.csv", [record])
    again = load_views_csv(path)[0]
    assert again.detectable_y_mm == 0.06 and math.isinf(again.detectable_rz_deg)
    with open(path) as f:  # a file of before the columns
        rows = list(csv.DictReader(f))
    old = tmp_path / "old.csv"
    with open(old, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[c for c in COLUMNS if c not in DETECTABLE_COLUMNS], extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    legacy = load_views_csv(old)[0]
    assert legacy.score == 0.4 and all(math.isnan(getattr(legacy, name)) for name in DETECTABLE_COLUMNS)
