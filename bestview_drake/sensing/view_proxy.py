"""A cheap forecast of what a view sees: the part's visible fraction by ray casting, no render.

For a camera at p_WC looking at the view sphere's centre, a sample point M of the part's surface
(normal n_WM) counts as seen when
- it faces the camera: the angle between n_WM and p_WC - p_WM is under `max_incidence_deg`
  (the D400 drops grazing returns, sensing/d400.py);
- it lies inside the camera's field of view and depth range;
- the segment from M to the camera crosses no surface of the cell (scene, part, extra models):
  one ray per (sample, camera) pair, cast with Open3D's RaycastingScene (Embree);
- the segment from M to each of the sensor's other imagers (`p_WI`: the D400's right imager,
  `d400.second_imager_p_SR`) crosses none either: a stereo camera measures only what both its
  imagers see, so a point the right imager cannot see lies in an occlusion shadow
  (`d400.occlusion_shadow`) and gets no depth.
The forecast is the seen fraction of all the part's samples, like the matcher's score is a
fraction of the whole model, in [0, 1]. It ignores the robot (its own links rarely hide the part
from the flange camera) and the sensor's noise; it costs about a millisecond per view for
hundreds of samples, against a render and a match (about 0.1 s). The optimizer uses it as a
second input of its GP (optimization/bo.py): views that see more of the part score higher,
across the separate islands of good views that a GP on the direction alone cannot connect.

Shapes: p_WM, n_WM (M, 3); p_WC (V, 3); metres, world frame W.
"""

from __future__ import annotations

import numpy as np

#: Rays start this far (metres) off their sample, along its normal: the matcher model's samples
#: are voxel means of a dense sampling (perception/sampling.py) and lie up to 0.5 mm off the
#: surface, most of them just inside it, where a ray started on the sample hits its own face at
#: once (bench/forecast: 4 % of a tote view's samples were lost so with a 0.1 mm start along the
#: ray). An occluder within 1 mm of the surface is no occluder at a D400's depth resolution.
OFFSET_M = 1e-3


def seen_fraction(p_WM: np.ndarray, n_WM: np.ndarray, p_WC: np.ndarray, p_WT: np.ndarray,
                  triangles_W: list[tuple[np.ndarray, np.ndarray]], half_fov_rad: float,
                  depth_range_m: tuple[float, float], max_incidence_deg: float = 75.0,
                  chunk: int = 200_000, p_WI: np.ndarray | None = None, offset_m: float = OFFSET_M) -> np.ndarray:
    """The fraction (V,) of the part's samples each camera sees (`seen_mask`'s mean)."""
    return seen_mask(p_WM, n_WM, p_WC, p_WT, triangles_W, half_fov_rad, depth_range_m, max_incidence_deg,
                     chunk, p_WI, offset_m).mean(axis=1)


def raycasting_scene(triangles_W):
    """Open3D's ray-casting scene of the surfaces `triangles_W`: (vertices (K, 3), faces (F, 3))
    per mesh, in W (the meshes without faces left out)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for vertices, faces in triangles_W:
        if len(faces):
            scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                                o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene


def seen_mask(p_WM: np.ndarray, n_WM: np.ndarray, p_WC: np.ndarray, p_WT: np.ndarray,
              triangles_W: list[tuple[np.ndarray, np.ndarray]], half_fov_rad: float,
              depth_range_m: tuple[float, float], max_incidence_deg: float = 75.0,
              chunk: int = 200_000, p_WI: np.ndarray | None = None, offset_m: float = OFFSET_M) -> np.ndarray:
    """Which of the part's samples each camera sees: a mask (V, M).

    Args:
        p_WM, n_WM: (M, 3) the part's surface samples and unit normals.
        p_WC: (V, 3) camera positions.
        p_WT: (3,) or (V, 3) the point each camera looks at (the view sphere's centre).
        triangles_W: the occluding surfaces: (vertices (K, 3), faces (F, 3)) per mesh, in W.
        half_fov_rad: the half angle of the cone the camera sees (the smaller of its half fields
            of view).
        depth_range_m: (near, far) along the optical axis.
        max_incidence_deg: a sample seen more obliquely than this counts as unseen.
        chunk: rays cast per call (bounds the memory).
        p_WI: (V, 3) or (V, K, 3) the positions of the camera's other imagers (the D400's right
            one), each of which must see the sample unblocked too; None: the camera alone.
        offset_m: each ray starts this far off its sample along the normal, so that it does not
            hit the face it lies on (`OFFSET_M`).
    """
    import open3d as o3d

    p_WM = np.asarray(p_WM, dtype=np.float64)
    n_WM = np.asarray(n_WM, dtype=np.float64)
    p_WC = np.atleast_2d(np.asarray(p_WC, dtype=np.float64))
    p_WT = np.broadcast_to(np.asarray(p_WT, dtype=np.float64), p_WC.shape)
    scene = raycasting_scene(triangles_W)
    axis = p_WT - p_WC
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    to_camera = p_WC[:, None, :] - p_WM[None, :, :]  # (V, M, 3)
    distance = np.linalg.norm(to_camera, axis=2)
    direction = to_camera / np.maximum(distance, 1e-12)[..., None]
    facing = np.einsum("vmk,mk->vm", direction, n_WM) > np.cos(np.radians(max_incidence_deg))
    along = np.einsum("vmk,vk->vm", -to_camera, axis)  # depth of M along the optical axis
    in_cone = along > distance * np.cos(half_fov_rad)
    in_range = (along >= depth_range_m[0]) & (along <= depth_range_m[1])
    candidate = facing & in_cone & in_range
    seen = candidate.copy()
    v_index, m_index = np.nonzero(candidate)
    seen[v_index, m_index] = _unblocked(scene, p_WM[m_index], n_WM[m_index], p_WC[v_index], chunk, offset_m)
    if p_WI is not None:
        p_WI = np.asarray(p_WI, dtype=np.float64).reshape(len(p_WC), -1, 3)
        for k in range(p_WI.shape[1]):
            v_index, m_index = np.nonzero(seen)
            seen[v_index, m_index] = _unblocked(scene, p_WM[m_index], n_WM[m_index], p_WI[v_index, k], chunk,
                                                offset_m)
    return seen


def _unblocked(scene, p_WM: np.ndarray, n_WM: np.ndarray, p_WE: np.ndarray, chunk: int,
               offset_m: float) -> np.ndarray:
    """(N,) bool: the segment to each eye p_WE (N, 3) from `offset_m` off its sample p_WM (N, 3)
    along the normal n_WM (N, 3) crosses no surface."""
    import open3d as o3d

    origin = p_WM + offset_m * n_WM
    to_eye = p_WE - origin
    distance = np.linalg.norm(to_eye, axis=1)
    direction = to_eye / np.maximum(distance, 1e-12)[:, None]
    clear = np.zeros(len(p_WM), dtype=bool)
    for start in range(0, len(p_WM), chunk):
        part = slice(start, start + chunk)
        rays = np.concatenate([origin[part], direction[part]], axis=1).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        clear[part] = hit >= distance[part] - 1e-5
    return clear
