"""Camera poses on the view sphere (thesis section 4.3, equations 4.3 to 4.6).

A candidate view is a point on a sphere of radius rho around the centre c (the part), given by
the polar angle phi (from the world z axis) and the azimuth theta (from the world x axis):

    p_WS = c + rho * e_r,  e_r = (sin phi cos theta, sin phi sin theta, cos phi).

The sensor frame S has its z axis pointing at the centre (z_S = -e_r) and its x axis along
e_phi = (cos phi cos theta, cos phi sin theta, -sin phi), the direction of increasing phi; y_S =
z_S x x_S completes a right-handed frame. This is the thesis's rotation of the sphere frame about
e_theta by gamma = -90 degrees (equation 4.3): with x = e_r, y = e_theta, z = e_phi it maps x to
e_phi and z to -e_r. (The thesis's (e_r, e_theta, e_phi) is right-handed only with e_theta pointing
towards decreasing azimuth; we keep its z and x axes and let y follow.) S is Drake's camera
convention: z forward, x right, y down in the image.

At phi = 0 the camera is above the centre looking straight down, its x axis along
(cos theta, sin theta, 0). An optional roll turns the sensor about its optical axis.

The end-effector pose follows from the sensor mounting X_ES (equation 4.6):
X_WE = X_WS X_ES^-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix


@dataclass(frozen=True)
class SphereLimits:
    """The search box of the view sphere, angles in radians (defaults: table 6.1)."""

    phi_min: float = np.deg2rad(5.0)
    phi_max: float = np.deg2rad(90.0)
    theta_min: float = np.deg2rad(-150.0)
    theta_max: float = np.deg2rad(150.0)


def denormalize(u: float, v: float, limits: SphereLimits) -> tuple[float, float]:
    """Maps the optimizer's normalized (u, v) in [0, 1]^2 to (phi, theta) in radians."""
    if not (0.0 <= u <= 1.0 and 0.0 <= v <= 1.0):
        raise ValueError(f"normalized coordinates must lie in [0, 1], got u={u}, v={v}")
    phi = limits.phi_min + u * (limits.phi_max - limits.phi_min)
    theta = limits.theta_min + v * (limits.theta_max - limits.theta_min)
    return phi, theta


def normalize(phi: float, theta: float, limits: SphereLimits) -> tuple[float, float]:
    """The inverse of `denormalize`."""
    u = (phi - limits.phi_min) / (limits.phi_max - limits.phi_min)
    v = (theta - limits.theta_min) / (limits.theta_max - limits.theta_min)
    return u, v


def wrap_angle(angle: float) -> float:
    """The angle wrapped into (-pi, pi]."""
    wrapped = np.remainder(angle + np.pi, 2 * np.pi) - np.pi
    return float(np.pi if wrapped == -np.pi else wrapped)


def direction(phi, theta) -> np.ndarray:
    """The view directions e_r (..., 3), unit vectors from the centre to the sensor, of polar
    angles phi (...) and azimuths theta (...), radians."""
    phi, theta = np.asarray(phi), np.asarray(theta)
    return np.stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)], axis=-1)


def angles(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(phi, theta) (...) in radians of unit directions d (..., 3), `direction`'s inverse; theta in
    (-pi, pi]."""
    phi = np.arccos(np.clip(d[..., 2], -1.0, 1.0))
    theta = np.arctan2(d[..., 1], d[..., 0])
    return phi, theta


def sphere_frame(phi: float, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit vectors (e_r, e_phi, e_theta) in W at (phi, theta), radians."""
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    e_r = direction(phi, theta)
    e_phi = np.array([cp * ct, cp * st, -sp])
    e_theta = np.array([-st, ct, 0.0])
    return e_r, e_phi, e_theta


def sensor_pose(
    phi: float, theta: float, p_WC: np.ndarray, rho: float, roll: float = 0.0
) -> RigidTransform:
    """X_WS: the sensor on the sphere of centre p_WC (3,) and radius rho (m), looking at the centre.

    Args:
        phi: polar angle from the world z axis, radians.
        theta: azimuth from the world x axis, radians.
        p_WC: the sphere centre in W, metres, shape (3,).
        rho: the sphere radius, metres.
        roll: rotation about the sensor's optical (z) axis, radians.
    """
    e_r, e_phi, _ = sphere_frame(phi, theta)
    z_S = -e_r
    x_S = e_phi
    y_S = np.cross(z_S, x_S)
    R_WS = RotationMatrix(np.column_stack([x_S, y_S, z_S])) @ RotationMatrix.MakeZRotation(roll)
    return RigidTransform(R_WS, np.asarray(p_WC, dtype=float) + rho * e_r)


def end_effector_pose(X_WS: RigidTransform, X_ES: RigidTransform) -> RigidTransform:
    """X_WE = X_WS X_ES^-1 (equation 4.6)."""
    return X_WS @ X_ES.inverse()


def sphere_grid(limits: SphereLimits, n_phi: int = 20, n_theta: int = 20) -> np.ndarray:
    """The (n_phi * n_theta, 2) grid of (phi, theta) in radians of table 6.1, limits included."""
    phis = np.linspace(limits.phi_min, limits.phi_max, n_phi)
    thetas = np.linspace(limits.theta_min, limits.theta_max, n_theta)
    return np.array([(phi, theta) for phi in phis for theta in thetas])
