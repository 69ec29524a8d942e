"""Settings of the surface matcher (scenario key `matching`), typed for `yaml_load_typed`.

Lengths are relative to the model diameter d (the largest distance between two points of the part),
as in Drost et al. 2010 and HALCON's surface matching, so one set of values fits parts of any size.
Angles are in degrees. The matcher's backends are named here, once (BACKENDS). This module must
not use `from __future__ import annotations`: `yaml_load_typed` reads the annotations as types.
"""

from dataclasses import dataclass

from bestview_drake.errors import MatchingError
from bestview_drake.scenario.checks import Where, fail, finite

#: The matcher backends: ours, OpenCV's PPF and Open3D's FPFH + RANSAC.
BACKENDS = ("ppf", "opencv", "fpfh")


@dataclass
class MatcherConfig:
    """How the part is found in a scan and how the match is scored.

    Fields:
        backend: "ppf" (ours: point pair features after Drost et al. 2010 with the improvements of
            Vidal et al. 2018), "opencv" (OpenCV's `cv2.ppf_match_3d`, Drost's method) or "fpfh"
            (Open3D's FPFH features + RANSAC; free of the PPF patents, see the package docstring).
        sampling_rel: sampling distance of the model and the scene for the pair features, and the
            distance step of their quantization, x d (Drost: 0.05).
        angle_step_deg: quantization step of the feature angles and of the rotation alpha about
            the aligned normals (Drost: 360 / 30 = 12).
        reference_stride: every k-th sampled scene point is a reference point (Drost: 5).
        max_votes_per_pair: the most model pairs one scene pair votes for; a fuller feature bin
            (pairs on one plane share few bins) is visited with a stride. 0 = no limit.
        spread_margin: a feature angle within this fraction of a bin edge also votes in the
            neighbouring bin (Vidal 2018); alpha votes go to the neighbouring bins too. 0 = off.
        cluster_distance_rel, cluster_angle_deg: poses closer than both join one cluster (x d).
        refine_top: how many pose clusters (most votes first) are refined with ICP and scored.
        dense_sampling_rel: spacing of the dense model samples used for ICP and the score, x d.
        scene_voxel_rel: voxel size of the scene cloud used for ICP and the score, x d.
        normal_radius_rel: neighbourhood radius of the scene normal estimation, x d.
        icp_iterations: point-to-plane ICP iterations per stage (three stages, coarse to fine).
        score_distance_rel: a model point lies on the scene surface when a scene point is this
            close, x d.
        score_normal_deg: ... and their normals differ by less than this.
        noise_sigmas: ... or, on a noisy scan, within sqrt((score_distance_rel d)^2 + (noise_sigmas
            sigma(r))^2), sigma(r) the depth noise at the point's range r (`noise.py`); 0 = the
            part-relative tolerance alone.
        depth_sigma_1m_m: the sensor's depth noise (standard deviation) at 1 m, metres, when its
            preset is known (it grows with the range squared); 0 = measured on each scan.
        normal_tilt_deg: the scene normals' neighbourhood is widened (beyond normal_radius_rel x d)
            until the depth noise tilts a fitted plane by less than this; 0 = never widened.
        min_found_score: a best pose scoring less than this is no match (`Match.found` false; its
            pose and score are still reported). Never found with score 0. The minimum of
            evidence of the found decision (`perception.found`), with found_min_samples.
        found_min_samples: ... and at least this many of the samples the view is predicted to
            see at the pose lie on the scan.
        found_min_unoccluded: ... and at least this share of what the view would see of the part
            at the pose is not hidden by scan points in front of it.
        found_min_support: ... and at least this share of them (the score relative to what the
            view can see).
        found_max_through: ... and the sensor saw through at most this share of them (free space).
        found_min_silhouette: ... and at least this share of the silhouette the view sees lies on
            a depth edge of the scan.
        found_edge_rel: the smallest depth step that is an edge for the silhouette test, x d
            (at least the inlier tolerance; a step within the tolerance is a continuous surface).
            The found_* shares were chosen on simulated and real positives and negatives
            (bench/found/results.md: the twin's suite scenes and the LM-O frame).
        min_constraint: a pose whose matched points pin it down less than this (the smallest
            eigenvalue of their point-to-plane information, see `score.pose_constraint`) scores 0.
        roi_radius_rel: radius of the optional region of interest, a sphere around the nominal part
            centre that crops the scene before matching, x d. Used only when a nominal pose is given.
        nominal_distance_m, nominal_angle_deg: the nominal search (`matcher.match_near`) finds the
            part with its centre within nominal_distance_m (metres) of the nominal pose's and its
            rotation within nominal_angle_deg of it; farther is "not found".
        nominal_reference_stride: every k-th sampled scene point is a reference point of the
            nominal search's voting (its crop is small: more references than reference_stride).
        seed: seeds the model sampling and RANSAC (FPFH backend).
        cache_dir: folder of the trained models; "" = $BESTVIEW_CACHE/ppf or
            ~/.cache/bestview_drake/ppf.
    """

    backend: str = "ppf"
    sampling_rel: float = 0.05
    angle_step_deg: float = 12.0
    reference_stride: int = 5
    max_votes_per_pair: int = 32
    spread_margin: float = 0.25
    cluster_distance_rel: float = 0.1
    cluster_angle_deg: float = 30.0
    refine_top: int = 3
    dense_sampling_rel: float = 0.015
    scene_voxel_rel: float = 0.015
    normal_radius_rel: float = 0.03
    icp_iterations: int = 15
    score_distance_rel: float = 0.02
    score_normal_deg: float = 45.0
    noise_sigmas: float = 3.0
    depth_sigma_1m_m: float = 0.0
    normal_tilt_deg: float = 5.0
    min_constraint: float = 0.005
    min_found_score: float = 0.05
    found_min_samples: int = 30
    found_min_unoccluded: float = 0.15
    found_min_support: float = 0.50
    found_max_through: float = 0.10
    found_min_silhouette: float = 0.35
    found_edge_rel: float = 0.05
    roi_radius_rel: float = 0.75
    nominal_distance_m: float = 0.03
    nominal_angle_deg: float = 30.0
    nominal_reference_stride: int = 2
    seed: int = 0
    cache_dir: str = ""


def check_matching(config: MatcherConfig, where: Where) -> None:
    """Checks the values types cannot express."""

    def need(name: str, ok: bool, expected: str) -> None:
        value = getattr(config, name)
        if not (ok and (not isinstance(value, float) or finite(value))):
            fail(where, name, expected, value)

    need("backend", config.backend in BACKENDS, f"one of {', '.join(BACKENDS)}")
    for name in ("sampling_rel", "dense_sampling_rel", "scene_voxel_rel", "normal_radius_rel",
                 "cluster_distance_rel", "score_distance_rel", "roi_radius_rel"):
        need(name, 0 < getattr(config, name) <= 1, "a fraction of the model diameter in (0, 1]")
    need("angle_step_deg", 1 <= config.angle_step_deg <= 45, "a step between 1 and 45 degrees")
    for name in ("cluster_angle_deg", "score_normal_deg", "nominal_angle_deg"):
        need(name, 0 < getattr(config, name) <= 180, "an angle in (0, 180] degrees")
    for name in ("reference_stride", "nominal_reference_stride", "refine_top", "icp_iterations"):
        need(name, getattr(config, name) >= 1, "an integer >= 1")
    need("max_votes_per_pair", config.max_votes_per_pair >= 0, "an integer >= 0 (0 = no limit)")
    need("spread_margin", 0 <= config.spread_margin < 0.5, "a fraction of a bin in [0, 0.5)")
    need("noise_sigmas", 0 <= config.noise_sigmas <= 10, "a number of standard deviations in [0, 10]")
    need("depth_sigma_1m_m", 0 <= config.depth_sigma_1m_m < 0.1,
         "a depth noise at 1 m in [0, 0.1) metres (0 = measured on the scan)")
    need("normal_tilt_deg", 0 <= config.normal_tilt_deg < 45, "an angle in [0, 45) degrees (0 = off)")
    need("nominal_distance_m", 0 < config.nominal_distance_m <= 1, "a distance in (0, 1] metres")
    need("min_found_score", 0 <= config.min_found_score < 1, "a score in [0, 1)")
    need("found_min_samples", config.found_min_samples >= 0, "an integer >= 0")
    for name in ("found_min_unoccluded", "found_min_support", "found_max_through", "found_min_silhouette"):
        need(name, 0 <= getattr(config, name) <= 1, "a share in [0, 1]")
    need("found_edge_rel", 0 < config.found_edge_rel <= 1, "a fraction of the model diameter in (0, 1]")
    need("min_constraint", 0 <= config.min_constraint < 1, "a value in [0, 1)")
    need("seed", config.seed >= 0, "an integer >= 0")


def check_matcher_config(config: MatcherConfig) -> None:
    """Checks matcher settings outside a scenario (`bestview match`); raises MatchingError."""
    check_matching(config, Where(error=MatchingError))
