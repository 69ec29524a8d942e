"""The offline report: tables in words and numbers (no reprs), a caption per figure, vectorised drawing."""

import dataclasses
import html
import math
import re

import numpy as np
import pytest
from matplotlib.axes import Axes

from bestview_drake.io.views_csv import DETECTABLE_COLUMNS, ViewRecord
from bestview_drake.offline.report import FIGURES, write_report

P_WC = np.array([0.55, -0.1, 0.1])


def _view(i, reach=1, score=0.0, correct=0, found=1, add_mm=0.05):
    phi, theta = 10.0 + (i * 7) % 80, -150.0 + (i * 37) % 300
    s, c = math.sin(math.radians(phi)), math.cos(math.radians(phi))
    p = P_WC + 0.5 * np.array([s * math.cos(math.radians(theta)), s * math.sin(math.radians(theta)), c])
    judged = reach == 1
    return ViewRecord(
        *map(float, p), 0.0, 0.0, 0.0, 1.0, reach, score if judged else 0.0, phi, theta,
        -5000.0 + 5000 * score if judged else -48000.0, i, "bo", "reachable" if judged else "joint limits",
        translation_error_mm=add_mm if judged else math.nan, rotation_error_deg=0.02 if judged else math.nan,
        add_mm=add_mm if judged else math.nan, correct=correct if judged else 0,
        match_time_s=0.4 if judged else math.nan, found=found if judged else 0)


def _records():
    return [
        _view(0, score=0.4, correct=1),
        _view(1, score=0.0, correct=1, add_mm=0.03),  # correct pose, score zeroed: unconstrained
        _view(2, score=0.3, correct=0, add_mm=61.0),
        _view(3, found=0, add_mm=500.8),
        _view(4, score=0.12, correct=1),
        _view(5, reach=-1),
        dataclasses.replace(_view(6, score=0.35, correct=1),
                            **dict(zip(DETECTABLE_COLUMNS, [0.05, 0.12, 0.07, 0.1, 0.3, math.inf]))),
    ]


def _summary(best):
    # What run.py's _summary gives: numpy scalars where the records' numbers came from numpy.
    f = np.float64
    return {
        "scenario": "scenes/demo.yaml", "method": "bo", "thesis_mode": np.bool_(False), "seed": 0,
        "evaluations": 6, "reachability_checks": 7, "views_recorded": 7, "reachable_views": np.int64(6),
        "correct_matches": 4,
        "best_view": {
            "phi_deg": f(best.phi_deg), "theta_deg": f(best.theta_deg), "score": f(best.score),
            "pose": {k: f(getattr(best, k)) for k in ("x", "y", "z", "qx", "qy", "qz", "qw")},
            "translation_error_mm": f(0.10637831280416776), "rotation_error_deg": f(0.05065353867499644),
            "iteration": best.iteration,
        },
        "wall_time_s": f(38.07), "config": "method: bo\nbo:\n  initial_views: 10\n",
    }


def _cells(page, table_id):
    table = re.search(rf'<table id="{table_id}">(.*?)</table>', page, re.S).group(1)
    return [[html.unescape(c) for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row)]
            for row in re.findall(r"<tr>(.*?)</tr>", table, re.S)]


def test_report_shows_tables_and_captions_not_reprs(tmp_path):
    records = _records()
    page = write_report(tmp_path, records, _summary(records[0]), P_WC).read_text()
    assert "np." not in page and "float64" not in page and "{" not in page.split("</style>")[1]
    facts = dict(_cells(page, "summary"))
    assert facts["method"] == "bo" and facts["reachable views"] == "6" and facts["wall time (s)"] == "38.07"
    assert facts["thesis mode (unreachable views in the GP)"] == "no"
    head, row = _cells(page, "best-view")
    assert head == ["phi (deg)", "theta (deg)", "score", "pose error", "position x, y, z (m)",
                    "quaternion qx, qy, qz, qw", "view"]
    best = records[0]
    assert row[:4] == [f"{best.phi_deg:.1f}", f"{best.theta_deg:.1f}", "0.400", "0.11 mm / 0.05 deg"]
    assert row[4] == f"{best.x:.4f}, {best.y:.4f}, {best.z:.4f}" and row[5] == "0.0000, 0.0000, 0.0000, 1.0000"
    # Best views: every row says why it scores what it does; nothing-found rows show no pose error.
    rows = _cells(page, "best-views")
    assert rows[0][-1] == "why"
    why = {int(r[7]): r[9] for r in rows[1:]}
    assert why == {0: "ok", 6: "ok", 4: "low score (< 0.2)", 1: "unconstrained: score zeroed",
                   2: "wrong pose (ADD 61.0 mm)", 3: "nothing found", 5: "unreachable: joint limits"}
    assert next(r for r in rows[1:] if r[7] == "3")[5] == ""
    # The detectable error of the worst axis; none where not computed.
    assert next(r for r in rows[1:] if r[7] == "6")[8] == "0.12 mm / free"
    assert next(r for r in rows[1:] if r[7] == "0")[8] == ""
    # A caption in words under each figure, naming the thesis figure it mirrors.
    captions = re.findall(r"<figure><img src=\"([^\"]+)\"[^>]*><figcaption>(.*?)</figcaption></figure>", page)
    assert [name for name, _ in captions] == list(FIGURES)
    for (name, caption), thesis in zip(captions, ("6.12", "6.13", "6.17 to 6.19", "6.22")):
        assert f"Thesis figure{'s' if 'to' in thesis else ''} {thesis}." in caption and len(caption) > 80
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "this run's views" in captions[0][1]


def test_report_without_a_best_view(tmp_path):
    records = [_view(0, reach=-1), _view(1, found=0, add_mm=500.8)]
    summary = {"method": "grid", "evaluations": 1, "best_view": None}
    page = write_report(tmp_path, records, summary, P_WC, surface_records=_records()).read_text()
    assert _cells(page, "best-view")[1] == ["none: no view gave a correct match"]
    assert "a grid run's views" in page
    assert write_report(tmp_path / "empty", [], {"best_view": None}, P_WC).is_file()


def test_report_draws_each_class_of_points_in_one_call(tmp_path, monkeypatch):
    """Drawing per record took 10 s for a 50-view BO run (2,748 scatter calls); now a few calls."""
    calls = []
    original = Axes.scatter

    def counting(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Axes, "scatter", counting)
    base = _records()
    records = [_view(i, **({"reach": -1} if i % 3 else {"score": 0.3, "correct": 1})) for i in range(7, 600)] + base
    write_report(tmp_path, records, _summary(base[0]), P_WC)
    # Surfaces: reachable, unreachable, best (x 2); per view: 2 classes x 2 axes; 3D: views, centre.
    assert len(calls) <= 12
    calls.clear()
    write_report(tmp_path, base[:1], _summary(base[0]), P_WC)
    assert 0 < len(calls) <= 12


@pytest.mark.parametrize("n", [3, 2])
def test_report_with_too_few_views_for_a_surface(tmp_path, n):
    records = _records()[:n]
    assert write_report(tmp_path, records, _summary(records[0]), P_WC).is_file()


def test_figure_4_labels_do_not_overlap_and_the_arrows_reach_the_part(tmp_path):
    """Issue 28: the rank and score labels overlapped into a blob (five best views close together),
    no colour bar, arrows stopping short. Now: a legend beside the plot, a colour bar, full arrows."""
    from bestview_drake.offline.report import _best_views, _Views

    # Five correct views a few millimetres apart (one island): labels in the plot would overlap.
    records = [dataclasses.replace(_view(0, score=0.5 - 0.01 * i, correct=1), x=0.9 + 0.002 * i, iteration=i)
               for i in range(8)] + [_view(i, score=0.1, correct=1) for i in range(8, 40)]
    labels, arrows = _best_views(tmp_path / "fig4.png", records, _Views.of(records), P_WC)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(labels[0].figure)  # the figure as it was saved, drawn again to measure it
    canvas.draw()
    renderer = canvas.get_renderer()
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in labels if t.get_text()]
    texts = [text for text, _ in boxes]
    assert any("objective score" in t for t in texts)  # the colour bar's label
    assert [t.split(":")[0] for t in texts if t[:1].isdigit()] == ["1", "2", "3", "4", "5"]
    assert "1: score 0.50, phi" in " ".join(texts)
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            assert not box_a.overlaps(box_b), f"{a!r} and {b!r} overlap"
    assert len(arrows) == 5 and all(np.allclose(end, P_WC) for _, end in arrows)
    assert (tmp_path / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
