"""The SDFormat models in models/: they parse, and their geometry matches the documented numbers."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, Role
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from bestview_drake.paths import MODELS_DIR

# (file, housing size W x H x D in m, front glass z in the depth frame, housing centre x in it)
CAMERAS = {
    "D415": ("realsense_d415.sdf", (0.099, 0.023, 0.020), 0.0011, 0.020),
    "D435": ("realsense_d435.sdf", (0.090, 0.025, 0.025), 0.0042, 0.0175),
}
#: Thesis eq. 4.5: the depth frame in panda_link8, identity rotation.
X_L8D_THESIS = RigidTransform([-0.02, 0.0, 0.05285])


def _parse(*files: str):
    """A finalized plant with the models welded (each body frame) at the world origin."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    instances = [parser.AddModels(str(MODELS_DIR / f))[0] for f in files]
    return builder, plant, scene_graph, instances


def _box_corners(plant, scene_graph, body, role: Role = Role.kProximity) -> np.ndarray:
    """(8, 3) corners of the body's single box geometry, in the body frame."""
    inspector = scene_graph.model_inspector()
    if role == Role.kProximity:
        ids = plant.GetCollisionGeometriesForBody(body)
    else:
        ids = plant.GetVisualGeometriesForBody(body)
    boxes = [i for i in ids if isinstance(inspector.GetShape(i), Box)]
    assert len(boxes) == 1
    box = inspector.GetShape(boxes[0])
    X_BG = inspector.GetPoseInFrame(boxes[0])
    half = np.array([box.width(), box.depth(), box.height()]) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return _transform(X_BG, signs * half)


def _transform(X_AB: RigidTransform, p_BQ: np.ndarray) -> np.ndarray:
    """(N, 3) points Q from frame B to frame A."""
    return (X_AB.GetAsMatrix34() @ np.vstack([p_BQ.T, np.ones(len(p_BQ))])).T


@pytest.mark.parametrize("preset", sorted(CAMERAS))
def test_camera_housing_relative_to_depth_frame(preset):
    file, size, front_z, centre_x = CAMERAS[preset]
    _, plant, scene_graph, (camera,) = _parse(file)
    plant.Finalize()
    assert plant.HasFrameNamed("depth", camera)
    body = plant.GetBodyByName("camera_body", camera)
    depth = plant.GetFrameByName("depth", camera)
    assert depth.body().index() == body.index()
    X_DB = depth.GetFixedPoseInBodyFrame().inverse()
    for role in (Role.kProximity, Role.kIllustration):
        p_DC = _transform(X_DB, _box_corners(plant, scene_graph, body, role))
        lo, hi = p_DC.min(axis=0), p_DC.max(axis=0)
        np.testing.assert_allclose(hi - lo, size, atol=1e-9)  # W x H x D along x, y, z
        assert hi[2] == pytest.approx(front_z, abs=1e-9)  # front glass in front of the depth origin
        assert (lo + hi)[0] / 2 == pytest.approx(centre_x, abs=1e-9)
        assert (lo + hi)[1] / 2 == pytest.approx(0.0, abs=1e-9)
    assert body.default_mass() > 0.0


def test_camera_model_resolves_by_package_url():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    (instance,) = parser.AddModels(url="package://bestview_drake/realsense_d415.sdf")
    assert plant.HasBodyNamed("camera_body", instance)


def test_flange_bridges_to_the_d415_back_at_the_thesis_mount():
    _, plant, scene_graph, (flange, camera) = _parse("flange.sdf", "realsense_d415.sdf")
    link8 = plant.world_frame()  # the flange frame is panda_link8's
    plant.WeldFrames(link8, plant.GetFrameByName("flange", flange), RigidTransform())
    plant.WeldFrames(link8, plant.GetFrameByName("depth", camera), X_L8D_THESIS)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("flange", flange)

    disks = [
        i for i in plant.GetCollisionGeometriesForBody(body) if isinstance(inspector.GetShape(i), Cylinder)
    ]
    assert len(disks) == 1
    disk = inspector.GetShape(disks[0])
    assert 2 * disk.radius() == pytest.approx(0.063)  # ISO 9409-1-A50
    z_disk = inspector.GetPoseInFrame(disks[0]).translation()[2]
    assert (z_disk - disk.length() / 2, z_disk + disk.length() / 2) == pytest.approx((0.0, 0.010))

    bracket = _box_corners(plant, scene_graph, body)  # in the flange frame = panda_link8
    camera_body = plant.GetBodyByName("camera_body", camera)
    X_L8B = plant.EvalBodyPoseInWorld(context, camera_body)
    housing = _transform(X_L8B, _box_corners(plant, scene_graph, camera_body))
    assert bracket[:, 2].min() == pytest.approx(0.010, abs=1e-9)  # on the disk
    assert bracket[:, 2].max() == pytest.approx(housing[:, 2].min(), abs=1e-9)  # touches the back
    assert housing[:, 2].min() == pytest.approx(0.05285 - 0.0189, abs=1e-9)
    # The bracket's top lies within the housing's back face.
    assert np.all(bracket[:, :2].min(axis=0) >= housing[:, :2].min(axis=0) - 1e-9)
    assert np.all(bracket[:, :2].max(axis=0) <= housing[:, :2].max(axis=0) + 1e-9)
    assert body.default_mass() > 0.0
