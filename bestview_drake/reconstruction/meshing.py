"""Moved: a cloud scene's render mesh and collision boxes are `station.cloud_meshes`, the cloud
files `io.pointclouds`. These names stay importable from here until `reconstruction.workflow` and
`cli.sense` import them from there."""

from bestview_drake.io.pointclouds import is_point_cloud_file, load_cloud  # noqa: F401
from bestview_drake.station.cloud_meshes import cloud_obj, collision_boxes, poisson_mesh  # noqa: F401
