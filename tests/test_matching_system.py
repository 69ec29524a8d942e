"""The SurfaceMatcher LeafSystem: its ports give the pure function's match, computed once."""

import numpy as np
import trimesh
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.matcher import match_surface, nominal_roi
from bestview_drake.perception.model import load_model
from bestview_drake.scenario.matching import MatcherConfig
from bestview_drake.systems.surface_matcher import SurfaceMatcher
from tests.test_matching import X_CP, _posed, _table, raycast_depth, scan_points

# The scan in a world frame W: the camera C at X_WC.
X_WC = np.array([[0.0, -1.0, 0.0, 0.3], [-1.0, 0.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.6], [0.0, 0.0, 0.0, 1.0]])


def _world_scan(tmp_path):
    part = trimesh.load(SCENES_DIR / "meshes" / "demo_part.obj", force="mesh")
    model = load_model(part, MatcherConfig(), tmp_path)
    p_CQ = scan_points(raycast_depth([_posed(part, X_CP), _posed(_table(), X_CP)]))
    return model, p_CQ @ X_WC[:3, :3].T + X_WC[:3, 3]


def _cloud(p_WQ: np.ndarray) -> PointCloud:
    cloud = PointCloud(len(p_WQ) + 3)
    xyzs = np.concatenate([p_WQ, np.full((3, 3), np.nan)])  # pixels without data
    cloud.mutable_xyzs()[:] = xyzs.T
    return cloud


def test_ports_give_the_pure_functions_match(tmp_path):
    model, p_WQ = _world_scan(tmp_path)
    config = MatcherConfig()
    X_WP = X_WC @ X_CP
    system = SurfaceMatcher(model, config, X_CP_nominal=X_WP)
    context = system.CreateDefaultContext()
    system.GetInputPort("point_cloud").FixValue(context, _cloud(p_WQ))
    system.GetInputPort("X_WS").FixValue(context, RigidTransform(X_WC))
    pose = system.GetOutputPort("pose").Eval(context)
    score = system.GetOutputPort("score").Eval(context)[0]
    match = system.GetOutputPort("match").Eval(context)
    # A PointCloud stores float32: the pure function gets the same rounded points.
    p_WQ32 = p_WQ.astype(np.float32).astype(float)
    expected = match_surface(model, p_WQ32, None, X_WC[:3, 3], config, nominal_roi(model, X_WP, config))
    np.testing.assert_allclose(pose.GetAsMatrix4(), expected.X_CP, atol=1e-9)
    assert score == expected.score == match.score
    assert np.linalg.norm(pose.translation() - X_WP[:3, 3]) < 1e-3
    # One cache entry: a second evaluation returns the same result without matching again.
    again = system.GetOutputPort("match").Eval(context)
    assert again.time_s == match.time_s


def test_in_a_diagram_with_the_viewpoint_unconnected(tmp_path):
    model, p_WQ = _world_scan(tmp_path)
    p_CQ = (p_WQ - X_WC[:3, 3]) @ X_WC[:3, :3]  # back in the camera frame, where the viewpoint is the origin
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(_cloud(p_CQ))))
    matcher = builder.AddNamedSystem("matcher", SurfaceMatcher(model, MatcherConfig()))
    builder.Connect(source.get_output_port(), matcher.GetInputPort("point_cloud"))
    builder.ExportOutput(matcher.GetOutputPort("pose"), "matcher.pose")
    diagram = builder.Build()
    pose = diagram.GetOutputPort("matcher.pose").Eval(diagram.CreateDefaultContext())
    assert np.linalg.norm(pose.translation() - X_CP[:3, 3]) < 1e-3
