"""The station: one builder for the Drake diagram of the inspection cell.

`make_station(scenario)` builds, in this order (after Drake's hardware_sim and manipulation's
station):

1. a MultibodyPlant (kinematic: time step 0, never simulated) and SceneGraph;
2. the Panda arm welded at its base pose X_WB, the flange welded to panda_link8 (the end-effector
   frame E) and the RealSense housing welded so that its depth frame S sits at X_ES; the scene
   welded at X_WA (full mesh for rendering, convex pieces for collision), the part at X_WP
   (its convex hull for collision) and the scenario's extra models at their poses, all from the
   files `station.assets.prepare_assets` prepared (once per command: the builder reads no mesh);
3. Finalize, then the SRDF's disabled collision pairs as collision filters;
4. an RgbdSensor on the camera's depth frame (intrinsics, clipping and depth range from the
   sensor preset), the D400 effects on its depth image, and a DepthImageToPointCloud that gives
   the cloud in the world frame;
5. Meshcat visualization when a Meshcat is given;
6. Build.

Exported ports (named `{instance}.{signal}`):
    input (with position_input=True): panda.position (7 joint angles, radians);
    outputs: camera.depth_image (with D400 effects, metres, 0 = no data),
             camera.depth_image_ideal (as rendered), camera.color_image, camera.point_cloud
             (world frame, from camera.depth_image), camera.body_pose_in_world (X_WS),
             panda.state, scene_graph.query.

The plant is kinematic: set the arm's joints with `plant.SetPositions(plant_context, panda, q)`
on the plant's context inside the diagram's context, then evaluate the ports.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    CollisionFilterDeclaration,
    ColorRenderCamera,
    Convex,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    Mesh,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.perception import BaseField, DepthImageToPointCloud
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import CameraInfo, PixelType, RgbdSensor

from bestview_drake.lifetimes import STATION_BATCH, collect_here, owned
from bestview_drake.paths import MODELS_DIR
from bestview_drake.scenario import Scenario, pose
from bestview_drake.scenario.sensor import PRESETS
from bestview_drake.sensing.d400 import D400Effects
from bestview_drake.sensing.realsense import intrinsics
from bestview_drake.station.arms import arm_urdf
from bestview_drake.station.assets import BodyAssets, StationAssets, prepare_assets
from bestview_drake.station.panda import END_EFFECTOR_LINK, srdf_disabled_pairs
from bestview_drake.systems.d400_system import D400DepthEffects

RENDERER = "vtk"
SCENE_COLOR = np.array([0.55, 0.62, 0.70, 1.0])
PART_COLOR = np.array([0.90, 0.45, 0.10, 1.0])


@dataclass(frozen=True)
class CameraModel:
    """The resolved sensor: image size, 3x3 intrinsics K (pixels), baseline and range (metres).

    K follows OpenCV's convention, the one of the depth image's pixel indices: pixel (u, v) has
    its centre at (u, v), and (u - cx) z / fx back-projects it (Drake's DepthImageToPointCloud does
    that too). Drake's renderer instead puts the centre of pixel (u, v) at (u + 0.5, v + 0.5), so
    the render camera gets the principal point shifted by half a pixel (`render_camera_info`);
    without the shift every cloud is off by half a pixel (0.3 mm at 0.6 m for a D415).
    """

    width: int
    height: int
    K: np.ndarray
    baseline_m: float
    depth_min_m: float
    depth_max_m: float

    def camera_info(self) -> CameraInfo:
        """K as a Drake CameraInfo, for back-projection (DepthImageToPointCloud) and OpenCV."""
        K = self.K
        return CameraInfo(self.width, self.height, K[0, 0], K[1, 1], K[0, 2], K[1, 2])

    def render_camera_info(self) -> CameraInfo:
        """The CameraInfo for Drake's renderer: K with the principal point shifted by +0.5 px."""
        K = self.K
        return CameraInfo(self.width, self.height, K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5)


def camera_model(scenario: Scenario) -> CameraModel:
    """The sensor of the scenario, with its overrides applied to the preset."""
    s = scenario.sensor
    width, height = int(s.resolved("width")), int(s.resolved("height"))
    K = intrinsics(width, height, s.resolved("hfov_deg"), s.resolved("vfov_deg"))
    return CameraModel(
        width, height, K, s.resolved("baseline_m"), s.resolved("depth_min_m"), s.resolved("depth_max_m")
    )


def d400_effects(scenario: Scenario) -> D400Effects:
    """The D400 effects of the scenario's sensor (all off when noise.enabled is false)."""
    camera, noise = camera_model(scenario), scenario.sensor.noise
    return D400Effects(
        fx_px=float(camera.K[0, 0]),
        baseline_m=camera.baseline_m,
        depth_min_m=camera.depth_min_m,
        depth_max_m=camera.depth_max_m,
        sigma_disparity_px=noise.sigma_disparity_px,
        noise=noise.enabled,
        left_band=noise.enabled and noise.left_band,
        grazing_start_deg=noise.grazing_start_deg,
        grazing_full_deg=noise.grazing_full_deg,
        grazing_dropout=noise.enabled and noise.grazing_dropout,
        shadows=noise.enabled,
        edge_mix_prob=D400Effects.edge_mix_prob if noise.enabled else 0.0,
        disparity_step_px=D400Effects.disparity_step_px if noise.enabled else 0.0,
    )


def make_station(
    scenario: Scenario,
    meshcat=None,
    *,
    assets: StationAssets | None = None,
    cache_dir: Path | None = None,
    render: bool = True,
    position_input: bool = False,
    robot_urdf: Path | None = None,
) -> Diagram:
    """Builds the station diagram of a scenario.

    Args:
        scenario: a loaded scenario (`load_scenario`), mesh paths absolute.
        meshcat: optional pydrake.geometry.Meshcat to visualize in.
        assets: the scenario's mesh files (`station.assets.prepare_assets`, once per command);
            None prepares them here (from the cache when they were before).
        cache_dir: where converted meshes and convex pieces are kept, with assets None (default:
            ~/.cache); the arm's converted meshes are kept in the assets' folder.
        render: add the renderer and camera systems (False gives a lighter diagram for
            pure collision and kinematics work).
        position_input: drive the geometry from an input port `panda.position` (7 joint
            angles, radians) through MultibodyPositionToGeometryPose, for diagrams where another
            system commands the arm. The plant's own context then no longer moves the geometry,
            so such a station is not for inverse kinematics (ReachabilityChecker refuses it) and
            has no `panda.state` output.
        robot_urdf: the arm's URDF instead of the scenario's exact arm (`arms.arm_urdf`): the digital twin's
            arm with its kinematic errors (`twin.kinematics`); its links and joints must be named
            as the Panda's.

    Returns:
        The Diagram, with subsystems named "plant", "scene_graph", "camera", "d400" and
        "to_point_cloud", owned by the calling thread (`bestview_drake.lifetimes`: the
        thread's dead stations are freed here first, once it holds STATION_BATCH objects).
    """
    collect_here(STATION_BATCH)
    assets = prepare_assets(scenario, cache_dir) if assets is None else assets.check(scenario)
    builder = DiagramBuilder()
    if position_input:
        plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())
    else:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        plant.set_name("plant")
        scene_graph.set_name("scene_graph")

    panda = _add_panda(plant, scenario, assets.cache_dir, robot_urdf)
    camera_frame = _add_flange_and_camera(plant, scenario)
    _add_fixed_body(plant, "scene", assets.scene, pose(scenario.scene.X_WA), SCENE_COLOR)
    _add_fixed_body(plant, "part", assets.part, pose(scenario.part.X_WP), PART_COLOR)
    for extra, files in zip(scenario.extra_models, assets.extras):
        _add_extra_model(plant, extra, files)
    if position_input:
        # The arm moves kinematically (the input drives the geometry); its unused continuous state
        # stays at rest without gravity, so a Simulator takes a few large steps between events
        # instead of integrating a falling arm (20,000 steps over a 50-view plan).
        plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    plant.SetDefaultPositions(panda, np.asarray(scenario.robot.q_home, dtype=float))
    _apply_srdf_filters(plant, scene_graph)

    if position_input:
        to_pose = builder.AddNamedSystem("to_pose", MultibodyPositionToGeometryPose(plant))
        builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
        builder.ExportInput(to_pose.get_input_port(), "panda.position")
    else:
        builder.ExportOutput(plant.get_state_output_port(panda), "panda.state")
    builder.ExportOutput(scene_graph.get_query_output_port(), "scene_graph.query")
    if render:
        _add_camera(builder, plant, scene_graph, camera_frame, scenario)
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
    diagram = owned(builder.Build())
    diagram.set_name("station")
    return diagram


def _add_panda(plant: MultibodyPlant, scenario: Scenario, cache_dir: Path, robot_urdf: Path | None = None):
    (panda,) = Parser(plant).AddModels(str(robot_urdf or arm_urdf(scenario.robot.model, cache_dir)))
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("panda_link0", panda), pose(scenario.robot.X_WB)
    )
    return panda


def _add_flange_and_camera(plant: MultibodyPlant, scenario: Scenario):
    """Welds the flange to panda_link8 and the camera's depth frame at X_ES; returns that frame."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    (flange,) = parser.AddModels(str(MODELS_DIR / "flange.sdf"))
    (camera,) = parser.AddModels(str(MODELS_DIR / PRESETS[scenario.sensor.preset].housing_model))
    link8 = plant.GetFrameByName(END_EFFECTOR_LINK)
    plant.WeldFrames(link8, plant.GetFrameByName("flange", flange), RigidTransform())
    depth_frame = plant.GetFrameByName("depth", camera)
    plant.WeldFrames(link8, depth_frame, pose(scenario.sensor.X_ES))
    return depth_frame


def _add_fixed_body(plant: MultibodyPlant, name: str, files: BodyAssets, X_WB: RigidTransform,
                    color: np.ndarray) -> None:
    """A body welded to the world at X_WB: its OBJ to see, its convex pieces to collide with."""
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(name, instance, SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    plant.RegisterVisualGeometry(body, RigidTransform(), Mesh(str(files.visual)), f"{name}_visual", color)
    friction = CoulombFriction(0.5, 0.5)
    for index, piece in enumerate(files.collision):
        plant.RegisterCollisionGeometry(body, RigidTransform(), Convex(str(piece)), f"{name}_collision_{index}",
                                        friction)
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)


def _add_extra_model(plant: MultibodyPlant, extra, files: BodyAssets | None) -> None:
    """An extra model of the scenario (FixedModelConfig) welded to the world: an SDF/URDF parsed
    (files None), else its prepared files."""
    X_WM = pose(extra.X_WM)
    if files is None:
        parser = Parser(plant, extra.name)
        parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
        (instance,) = parser.AddModels(extra.file)
        body = plant.get_body(plant.GetBodyIndices(instance)[0])
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WM)
    else:
        _add_fixed_body(plant, extra.name, files, X_WM, np.asarray(extra.color))


def _apply_srdf_filters(plant: MultibodyPlant, scene_graph) -> None:
    manager = scene_graph.collision_filter_manager()
    for link_a, link_b in srdf_disabled_pairs():
        geometries_a = plant.CollectRegisteredGeometries([plant.GetBodyByName(link_a)])
        geometries_b = plant.CollectRegisteredGeometries([plant.GetBodyByName(link_b)])
        manager.Apply(CollisionFilterDeclaration().ExcludeBetween(geometries_a, geometries_b))


def _add_camera(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph, camera_frame, scenario: Scenario):
    """The RgbdSensor on the depth frame, the D400 effects and the world-frame point cloud."""
    if not scene_graph.HasRenderer(RENDERER):
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams(backend="EGL")))
    camera = camera_model(scenario)
    info = camera.camera_info()
    core = RenderCameraCore(RENDERER, camera.render_camera_info(), ClippingRange(0.01, camera.depth_max_m + 1.0),
                            RigidTransform())
    depth_camera = DepthRenderCamera(core, DepthRange(max(camera.depth_min_m, 0.011), camera.depth_max_m))
    sensor = builder.AddNamedSystem(
        "camera",
        RgbdSensor(
            plant.GetBodyFrameIdOrThrow(camera_frame.body().index()),
            camera_frame.GetFixedPoseInBodyFrame(),
            ColorRenderCamera(core, False),
            depth_camera,
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    effects = builder.AddNamedSystem("d400", D400DepthEffects(info, d400_effects(scenario), scenario.seed))
    builder.Connect(sensor.depth_image_32F_output_port(), effects.get_input_port())
    to_cloud = builder.AddNamedSystem(
        "to_point_cloud", DepthImageToPointCloud(info, PixelType.kDepth32F, 1.0, BaseField.kXYZs)
    )
    builder.Connect(effects.get_output_port(), to_cloud.depth_image_input_port())
    builder.Connect(sensor.body_pose_in_world_output_port(), to_cloud.camera_pose_input_port())
    builder.ExportOutput(effects.get_output_port(), "camera.depth_image")
    builder.ExportOutput(sensor.depth_image_32F_output_port(), "camera.depth_image_ideal")
    builder.ExportOutput(sensor.color_image_output_port(), "camera.color_image")
    builder.ExportOutput(to_cloud.point_cloud_output_port(), "camera.point_cloud")
    builder.ExportOutput(sensor.body_pose_in_world_output_port(), "camera.body_pose_in_world")
