"""The D400's stereo edge effects and disparity steps (sensing/d400.py), and the depth statistics
that compare a simulated frame with a real one (sensing/depth_stats.py)."""

import numpy as np
import pytest

from bestview_drake.sensing import depth_stats
from bestview_drake.sensing.d400 import (
    D400Effects,
    apply_d400_effects,
    mix_edge_disparities,
    occlusion_shadow,
    quantise_disparity,
    rng_for_image,
)

W, H = 1280, 720
FX, B = 924.2, 0.055
FB = FX * B
K = np.array([[FX, 0.0, 640.0], [0.0, FX, 360.0], [0.0, 0.0, 1.0]])
BOX = (slice(300, 420), slice(600, 700))  # rows, columns of a box 0.8 m away, before a wall at 1.0 m


def box_scene(z_box: float = 0.8, z_wall: float = 1.0) -> np.ndarray:
    depth = np.full((H, W), z_wall, dtype=np.float32)
    depth[BOX] = z_box
    return depth


def test_occlusion_shadow_lies_left_of_the_box_and_is_f_b_disparities_wide():
    shadow = occlusion_shadow(box_scene(), FX, B)
    expected_px = FB * (1 / 0.8 - 1 / 1.0)  # 12.7 px
    rows = shadow[BOX[0]]
    widths = rows.sum(axis=1)
    assert np.all(np.abs(widths - expected_px) <= 1.0), widths[:5]
    assert np.all(rows[:, 600 - int(expected_px):600])  # just left of the box
    assert not rows[:, 600:].any()  # none on the box, none to its right
    assert not shadow[:300].any() and not shadow[420:].any()  # none above or below it
    # Holes and far pixels hide nothing; a plane casts no shadow on itself.
    depth = box_scene()
    depth[BOX] = 0.0
    assert not occlusion_shadow(depth, FX, B).any()
    depth[BOX] = np.inf
    assert not occlusion_shadow(depth, FX, B).any()


def test_quantised_disparities_are_multiples_of_the_step_and_within_half_of_it():
    rng = np.random.default_rng(0)
    z = rng.uniform(0.3, 3.0, (50, 60)).astype(np.float32)
    z[::7, ::5] = 0.0
    out = z.copy()
    step = 1.0 / 32.0
    quantise_disparity(out, FX, B, step)
    valid = z > 0
    assert np.array_equal(out > 0, valid)
    k = FB / out[valid].astype(float) / step
    assert np.max(np.abs(k - np.round(k))) < 1e-3  # float32 depths: k to 1e-3
    assert np.max(np.abs(FB / out[valid] - FB / z[valid])) <= step / 2 + 1e-4
    # Depth steps grow as z^2: z^2 step / (f B), 0.61 mm at 1 m for this D415.
    ramp = np.linspace(0.99, 1.01, 20000, dtype=np.float32).reshape(100, 200)
    quantise_disparity(ramp, FX, B, step)
    assert len(np.unique(ramp)) == pytest.approx((1 / 0.99 - 1 / 1.01) / (step / FB), abs=2)


def test_mixed_pixels_fall_between_the_two_sides_of_an_edge_only():
    depth = box_scene()
    for prob in (1.0, 0.3):
        out = depth.copy()
        mixed = mix_edge_disparities(out, depth, D400Effects.d415(FX, edge_mix_prob=prob), np.random.default_rng(1))
        changed = out != depth
        assert changed.sum() == mixed
        # Candidates: the two columns at each vertical edge of the box (its top and bottom are horizontal neighbours).
        candidates = 4 * 120
        assert mixed == pytest.approx(prob * candidates, abs=max(3, 4 * np.sqrt(candidates * prob * (1 - prob))))
        v, u = np.nonzero(changed)
        assert set(np.unique(u)) <= {599, 600, 699, 700}
        assert np.all((out[changed] > 0.8) & (out[changed] < 1.0))
    out = depth.copy()
    assert mix_edge_disparities(out, depth, D400Effects.d415(FX, edge_mix_prob=0.0), np.random.default_rng(1)) == 0
    assert np.array_equal(out, depth)
    # A pixel the dropout removed comes back mixed; a pixel out of range or in the left band does not.
    out = np.zeros_like(depth)
    assert mix_edge_disparities(out, depth, D400Effects.d415(FX, edge_mix_prob=1.0), np.random.default_rng(1)) == 480
    near = box_scene(z_box=0.2)  # the box closer than the D415's 0.3 m: no edge to mix
    assert mix_edge_disparities(near.copy(), near, D400Effects.d415(FX, edge_mix_prob=1.0), np.random.default_rng(1)) == 0


def test_the_d400_model_shows_its_stereo_form_in_the_statistics():
    """The statistics bench/realdata/sensor_stats.py compares with a real frame, on the box scene."""
    depth = box_scene()
    full = D400Effects.d415(FX)
    new = apply_d400_effects(depth, K, full, rng_for_image(0, depth))
    old = apply_d400_effects(depth, K, full.edges_off(), rng_for_image(0, depth))
    # Disparity steps: constant in 1/z, step / (f B); none without quantisation.
    steps = depth_stats.inverse_depth_steps(new, 0.95, 1.05)
    assert np.median(steps) == pytest.approx(full.disparity_step_px / FB, rel=0.05)
    assert np.median(depth_stats.inverse_depth_steps(old, 0.95, 1.05)) < 0.05 * full.disparity_step_px / FB
    # Shadows on one side: around the box's left edge (the foreground on the right), not its right edge.
    left, right = depth_stats.shadow_sides(new)
    assert left > 0.6 and right < 0.5 * left, (left, right)  # the grazing dropout thins both
    old_left, old_right = depth_stats.shadow_sides(old)
    assert abs(old_left - old_right) < 0.15, (old_left, old_right)
    # Holes and flying pixels at edges.
    band = depth_stats.edge_band(new)
    holes = depth_stats.hole_fractions(new, band)
    assert holes.in_band > 5 * holes.off_band
    assert depth_stats.flying_fraction(new, band)[1] > depth_stats.flying_fraction(old, depth_stats.edge_band(old))[1] + 20
    # Off: the thesis's effects exactly (the stereo stages change nothing else).
    assert np.array_equal(apply_d400_effects(depth, K, full.edges_off(), rng_for_image(0, depth)), old)


def test_edge_effects_off_with_the_noise_switch_in_the_station():
    import dataclasses

    from bestview_drake.paths import SCENES_DIR
    from bestview_drake.scenario import load_scenario
    from bestview_drake.station.builder import d400_effects

    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    on = d400_effects(scenario)
    assert on.shadows and on.edge_mix_prob > 0 and on.disparity_step_px == pytest.approx(1 / 32)
    quiet = dataclasses.replace(scenario, sensor=dataclasses.replace(
        scenario.sensor, noise=dataclasses.replace(scenario.sensor.noise, enabled=False)))
    off = d400_effects(quiet)
    assert not off.shadows and off.edge_mix_prob == 0 and off.disparity_step_px == 0


def test_bad_edge_parameters_are_refused():
    from bestview_drake.errors import BestviewError

    for kwargs in ({"edge_mix_prob": 1.5}, {"edge_jump_px": 0.0}, {"disparity_step_px": -1.0}):
        with pytest.raises(BestviewError, match="edge_mix_prob"):
            D400Effects.d415(FX, **kwargs)


# --- the statistics themselves ------------------------------------------------------------------


def test_plane_fit_residual_is_the_noise_on_a_tilted_plane():
    rng = np.random.default_rng(3)
    v, u = np.mgrid[0:120, 0:160]
    z = 1.0 / (1.0 + 0.0005 * (u - 80) + 0.0003 * (v - 60))  # a plane: 1/z linear in u, v
    noisy = z + rng.normal(0.0, 0.002, z.shape)
    band = np.zeros(z.shape, dtype=bool)
    zt, rms = depth_stats.plane_residuals(noisy, band, block=6)
    assert len(zt) == 20 * 26
    assert np.median(rms) == pytest.approx(0.002 * np.sqrt(33 / 36), rel=0.1)  # 3 of 36 dof in the fit
    assert np.max(depth_stats.plane_residuals(z, band)[1]) < 1e-9


def test_edge_band_holes_and_flying_pixels_of_a_step():
    depth = np.full((50, 60), 1.0)
    depth[:, 30:] = 0.8
    band = depth_stats.edge_band(depth, band_px=2)
    assert band[:, 27:33].all() and not band[:, :27].any() and not band[:, 33:].any()
    assert depth_stats.flying_fraction(depth, band) == (0.0, 0)  # a crisp edge: nothing flies
    depth[:, 29] = 0.9  # a column between the two sides
    depth[:, 28] = 0.0  # a shadow left of it
    band = depth_stats.edge_band(depth, band_px=2)
    fraction, count = depth_stats.flying_fraction(depth, band)
    assert count == 50
    holes = depth_stats.hole_fractions(depth, band)
    assert holes.overall == pytest.approx(1 / 60) and holes.off_band == 0.0 and holes.in_band > 0.1
    within = np.ones(depth.shape, dtype=bool)
    within[:, 28] = False  # e.g. no surface there in the ideal render
    assert depth_stats.hole_fractions(depth, band, within).overall == 0.0
    assert depth_stats.shadow_sides(depth) > depth_stats.shadow_sides(depth, within=within)
