"""Pose errors against a known pose, as in the BOP toolkit (`bop_toolkit_lib/pose_error.py`).

Poses are (4, 4) arrays X_CP (part frame P in the camera or world frame C), points p_PM (n, 3)
in the part frame, metres. References:
- ADD and ADI: Hinterstoisser et al., "Model based training, detection and pose estimation of
  texture-less 3D objects in heavily cluttered scenes", ACCV 2012.
- MSSD: Hodaň et al., "BOP challenge 2020 on 6D object localization", ECCVW 2020.
- Rotation and translation error: Hodaň, Matas and Obdržálek, "On evaluation of 6D object pose
  estimation", ECCVW 2016. The rotation error (`rotation_error_deg`) is `geometry.poses`'s.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.geometry.poses import apply, rotation_error_deg  # noqa: F401 (re, beside te)


def add(X_est: np.ndarray, X_gt: np.ndarray, p_PM: np.ndarray) -> float:
    """Average Distance of model points: mean |X_est p - X_gt p| over p in p_PM (n, 3), metres."""
    return float(np.mean(np.linalg.norm(apply(X_est, p_PM) - apply(X_gt, p_PM), axis=1)))


def adi(X_est: np.ndarray, X_gt: np.ndarray, p_PM: np.ndarray) -> float:
    """ADD for symmetric parts: mean distance of each true point (X_gt p) to the closest estimated
    point (X_est p), metres, as bop_toolkit's `pose_error.adi`."""
    distance, _ = cKDTree(apply(X_est, p_PM)).query(apply(X_gt, p_PM))
    return float(np.mean(distance))


def translation_error(t_est: np.ndarray, t_gt: np.ndarray) -> float:
    """|t_est - t_gt| for (3,) translations, metres."""
    return float(np.linalg.norm(np.asarray(t_est, dtype=float) - np.asarray(t_gt, dtype=float)))


def mssd(X_est: np.ndarray, X_gt: np.ndarray, p_PM: np.ndarray, symmetries: list[np.ndarray] | None = None) -> float:
    """Maximum Symmetry-aware Surface Distance (BOP 2019+), metres.

    min over the part's symmetries S of max over p of |X_est p - X_gt S p|.

    Args:
        X_est, X_gt: (4, 4) poses.
        p_PM: (n, 3) model points (BOP uses the mesh vertices).
        symmetries: (4, 4) transforms S in P that map the part onto itself; default: identity only.
    """
    p_est = apply(X_est, p_PM)
    symmetries = symmetries if symmetries is not None else [np.eye(4)]
    return float(min(np.max(np.linalg.norm(p_est - apply(X_gt @ S, p_PM), axis=1)) for S in symmetries))


def add_or_adi(X_est: np.ndarray, X_gt: np.ndarray, p_PM: np.ndarray, symmetric: bool) -> float:
    """BOP's ADD/ADI error (Hinterstoisser et al. 2012): ADI for a symmetric part, else ADD, metres.

    Args:
        X_est, X_gt: (4, 4) poses.
        p_PM: (n, 3) model points (BOP uses the mesh vertices).
        symmetric: whether the part has symmetries (BOP: models_info lists some).
    """
    return adi(X_est, X_gt, p_PM) if symmetric else add(X_est, X_gt, p_PM)


def add_adi_correct(X_est: np.ndarray, X_gt: np.ndarray, p_PM: np.ndarray, diameter_m: float,
                    symmetric: bool, threshold_rel: float = 0.1) -> bool:
    """Whether a pose counts as correct by the ADD/ADI rule: `add_or_adi` < threshold_rel x d.

    Hinterstoisser et al. 2012 (and BOP's recall on LM/LM-O): threshold 0.1 d, d the model diameter
    in metres. Recall is the share of the ground-truth instances with a correct estimate.
    """
    return bool(add_or_adi(X_est, X_gt, p_PM, symmetric) < threshold_rel * diameter_m)
