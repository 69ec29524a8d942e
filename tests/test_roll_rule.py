"""The roll rule (offline/roll_rule.py): roll opens where turning the D400's baseline shows more."""

import numpy as np
import pytest

from bestview_drake.offline.roll_rule import roll_decision, with_roll_rule
from bestview_drake.perception.model import part_model
from bestview_drake.scenario import load_scenario, overlay_of
from bestview_drake.suite.generate import SUITE_DIR
from bestview_drake.views import view_sphere


def test_roll_opens_in_the_tote_where_the_shadows_hide_the_keyway_and_not_on_the_open_plate():
    tote = load_scenario(SUITE_DIR / "bottle_tote_low.yaml")
    model = part_model(tote)
    sphere = view_sphere(tote)
    decision = roll_decision(tote, model, sphere)
    # The shadows of the tote's walls hide the tabs at roll 0; a quarter turn shows them.
    assert decision.opened and decision.gain > 0.3 and abs(decision.best_roll_deg) == 90
    opened = with_roll_rule(sphere, tote, model)
    assert opened.roll_range == pytest.approx((-np.pi / 2, np.pi / 2))
    off = load_scenario(SUITE_DIR / "bottle_tote_low.yaml", [overlay_of({"planner.auto_roll": False})], "the test")
    assert with_roll_rule(sphere, off, model).roll_range is None
    no_shadows = load_scenario(SUITE_DIR / "bottle_tote_low.yaml", [overlay_of({"sensor.noise.enabled": False})],
                               "the test")
    assert with_roll_rule(sphere, no_shadows, model).roll_range is None  # one imager: roll changes nothing

    plate = load_scenario(SUITE_DIR / "demo_plate_low.yaml")
    decision = roll_decision(plate, part_model(plate), view_sphere(plate))
    assert not decision.opened and decision.gain < 0.05
