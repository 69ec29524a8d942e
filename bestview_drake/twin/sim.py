"""The digital twin as a Robot and a Camera (`hardware.interfaces`): `SimCell`, for every workflow.

The twin is the station of the real cell (`twin.cell.RealCell`: the truth's part pose and
obstacles, the true sensor mounting and arm) in a diagram

    JointPathPlayer ──q──► + joint offsets ──► station (panda.position) ──scene_graph.query──► CollisionMonitor
                                                  └── camera.depth_image, camera.color_image ──► SimCamera

run by a Simulator (the station's plant is only kinematics here: a position-driven station has no
gravity, `make_station`, so its unused dynamic state stays at rest). The player steps through a
path, one configuration every `resolution_rad / speed_rad_s` seconds; the robot reports the
player's q (the executed joints), its links are at q + the truth's joint offsets. The monitor
checks each configuration against the true geometry (exact Drake distance query) and stops the
simulation at the first contact, as a protective stop would.

`execute(path)` plays the planned path (the inspection). `move_to(q)` places the arm at q (the
calibration's and the reconstruction's poses, planned on the known cell without a motion): the
joints land `execution_error_rad` off the command (seeded per move, clipped to the joint
limits), and the monitor checks the configuration there. The camera renders from its true pose;
the capture is the sensor's depth image (the D400 effects, then the depth scale and bias along
each ray) with the intrinsics and the pose the robot reports, X_WB FK_model(q) X_ES (the
scenario's X_ES), as a hardware back end would; the colour image where asked for. With a
Meshcat, the motion is recorded for replay.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.geometry import MeshcatVisualizer
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource

from bestview_drake.hardware.interfaces import CameraIntrinsics, Capture, Execution, interpolate_path
from bestview_drake.lifetimes import owned
from bestview_drake.scenario import Scenario, pose
from bestview_drake.systems.collision_monitor import CollisionMonitor, MonitorLog
from bestview_drake.systems.joint_path_player import JointPathPlayer

_log = logging.getLogger(__name__)


class SimCell:
    """The digital twin: the real cell simulated, with a robot and a camera.

    Args:
        cell: the real cell (`twin.cell.real_cell`); a Scenario is taken as a real cell without
            errors (`twin.cell.exact_cell`).
        resolution_rad: the largest joint-space step between executed configurations.
        speed_rad_s: the joint speed of the motions.
        meshcat: optional Meshcat to visualize (and record) the twin in.
        report_distance_m: the monitor computes pairs this close (for the clearance statistics).
        execution_error_rad: standard deviation of each joint's landing error of `move_to`, radians.
        seed: seeds the landing errors (one stream per move).
        color: the camera also renders the colour image (the calibration's).

    Attributes: `robot` (a `Robot`), `camera` (a `Camera`).
    """

    def __init__(self, cell, resolution_rad: float, speed_rad_s: float, meshcat=None,
                 report_distance_m: float = 0.1, *, execution_error_rad: float = 0.0, seed: int = 0,
                 color: bool = False):
        from bestview_drake.station.builder import camera_model
        from bestview_drake.twin.cell import exact_cell

        if isinstance(cell, Scenario):
            cell = exact_cell(cell)
        self._cell = cell
        self._arm = cell.arm_model()
        self._X_ES = pose(cell.nominal.sensor.X_ES)
        self._resolution = float(resolution_rad)
        self._execution_error = float(execution_error_rad)
        self._seed = int(seed)
        self._moves = 0
        self._color = bool(color)
        camera = camera_model(cell.scenario)
        self._intrinsics = CameraIntrinsics.pinhole(camera.width, camera.height, np.array(camera.K, dtype=float))
        builder = DiagramBuilder()
        station = builder.AddNamedSystem("station", cell.station(meshcat, position_input=True))
        step_s = self._resolution / float(speed_rad_s)
        q_home = np.asarray(cell.scenario.robot.q_home, dtype=float)
        self._player = builder.AddNamedSystem("player", JointPathPlayer(q_home, step_s))
        self._monitor = builder.AddNamedSystem(
            "monitor", CollisionMonitor(step_s, report_distance_m, _robot_ids(station)))
        # The links are at the reported joints plus the real cell's joint offsets.
        offsets = builder.AddNamedSystem("joint_offsets", ConstantVectorSource(cell.errors.joint_offsets_rad))
        links = builder.AddNamedSystem("link_positions", Adder(2, len(q_home)))
        builder.Connect(self._player.GetOutputPort("q"), links.get_input_port(0))
        builder.Connect(offsets.get_output_port(), links.get_input_port(1))
        builder.Connect(links.get_output_port(), station.GetInputPort("panda.position"))
        builder.Connect(station.GetOutputPort("scene_graph.query"), self._monitor.GetInputPort("query"))
        self._diagram = owned(builder.Build())
        self._station = station
        plant = station.GetSubsystemByName("plant")
        self._lower, self._upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        self._simulator = owned(Simulator(self._diagram))
        self._simulator.Initialize()
        self._visualizer = next((s for s in station.GetSystems() if isinstance(s, MeshcatVisualizer)), None)
        self.robot = SimRobot(self)
        self.camera = SimCamera(self)

    @property
    def cell(self):
        """The real cell simulated (`twin.cell.RealCell`)."""
        return self._cell

    @property
    def context(self):
        """The simulator's root context."""
        return self._simulator.get_context()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The camera's (depth and colour: the twin renders both from one camera)."""
        return self._intrinsics

    def monitor_log(self) -> MonitorLog:
        """Everything the collision monitor has checked so far."""
        return self._monitor.log(self._monitor.GetMyContextFromRoot(self.context))

    def start_recording(self) -> None:
        """Records the twin's motion in Meshcat (no-op without Meshcat)."""
        if self._visualizer is not None:
            self._visualizer.StartRecording()

    def publish_recording(self) -> None:
        """Stops recording and sends the animation to Meshcat (no-op without Meshcat)."""
        if self._visualizer is not None:
            self._visualizer.StopRecording()
            self._visualizer.PublishRecording()

    def place(self, q: np.ndarray) -> Execution:
        """Puts the twin's arm at q (7,) radians without a planned motion (checked there): where a
        real robot reports itself, for a twin that follows it (`following_camera`)."""
        return self._play(np.asarray(q, dtype=float)[None])

    def following_camera(self, robot) -> "FollowingCamera":
        """A Camera that renders the twin at the joints `robot` (another Robot, e.g. a real arm)
        reports at each capture: `--camera twin` beside a real robot."""
        return FollowingCamera(self, robot)

    # The back end of SimRobot and SimCamera.

    def _player_context(self):
        return self._player.GetMyMutableContextFromRoot(self._simulator.get_mutable_context())

    def _joints(self) -> np.ndarray:
        context = self._player_context()
        return self._player.playback(context).configurations[self._player.index_at(context)].copy()

    def _X_BE(self) -> RigidTransform:
        return self._arm.X_BE(self._joints())

    def _execute(self, path: np.ndarray) -> Execution:
        return self._play(interpolate_path(np.asarray(path, dtype=float), self._resolution))

    def _move_to(self, q: np.ndarray) -> Execution:
        q = np.asarray(q, dtype=float)
        if self._execution_error > 0:
            rng = np.random.default_rng([self._seed, self._moves])
            q = np.clip(q + rng.normal(0.0, self._execution_error, len(q)), self._lower, self._upper)
        self._moves += 1
        return self._play(q[None])

    def _play(self, configurations: np.ndarray) -> Execution:
        step = self._player.step_s
        t0 = math.ceil(self.context.get_time() / step - 1e-6) * step
        monitor_context = self._monitor.GetMyMutableContextFromRoot(self._simulator.get_mutable_context())
        self._monitor.start_segment(monitor_context)
        before = self.monitor_log()
        self._player.load(self._player_context(), configurations, t0)
        self._simulator.AdvanceTo(t0 + len(configurations) * step)
        after = self.monitor_log()
        checked, contacts = after.checked - before.checked, after.contacts - before.contacts
        q = self._joints()
        if contacts:  # protective stop: hold where the contact was found
            self._player.load(self._player_context(), q[None], self.context.get_time())
            _log.warning("twin: the robot touched the cell (%s) and stopped", after.first_contact)
            return Execution(False, checked, contacts, after.segment_min_distance_m, q,
                             f"protective stop: {after.first_contact}")
        return Execution(True, checked, 0, after.segment_min_distance_m, q)

    def _capture(self) -> Capture:
        context = self._station.GetMyContextFromRoot(self.context)
        depth = self._station.GetOutputPort("camera.depth_image").Eval(context).data[:, :, 0]
        depth = self._cell.sensor_depth(depth)
        color = None
        if self._color:
            color = np.array(self._station.GetOutputPort("camera.color_image").Eval(context).data[:, :, :3])
        X_WS = self._arm.X_WE(self._joints()) @ self._X_ES  # what the robot reports
        return Capture(depth, self._intrinsics, X_WS, color, self._intrinsics if self._color else None)


def _robot_ids(station) -> list:
    """The proximity GeometryIds of the arm, the flange and the camera in a station."""
    from pydrake.geometry import Role

    from bestview_drake.station.panda import END_EFFECTOR_LINK

    plant = station.GetSubsystemByName("plant")
    panda = plant.GetModelInstanceByName("panda")
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(panda)]
    bodies += list(plant.GetBodiesWeldedTo(plant.GetBodyByName(END_EFFECTOR_LINK)))
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    return list(inspector.GetGeometryIds(plant.CollectRegisteredGeometries(bodies), Role.kProximity))


class SimRobot:
    """The twin's arm (`hardware.interfaces.Robot`)."""

    def __init__(self, cell: SimCell):
        self._cell = cell

    def joints(self) -> np.ndarray:
        return self._cell._joints()

    def X_BE(self) -> RigidTransform:
        return self._cell._X_BE()

    def execute(self, path: np.ndarray) -> Execution:
        return self._cell._execute(path)

    def move_to(self, q: np.ndarray) -> Execution:
        return self._cell._move_to(q)


class SimCamera:
    """The twin's depth camera (`hardware.interfaces.Camera`), with the D400 effects of the twin's sensor."""

    def __init__(self, cell: SimCell):
        self._cell = cell

    def capture(self) -> Capture:
        return self._cell._capture()


class FollowingCamera:
    """The twin's camera at the joints another Robot reports (`SimCell.following_camera`)."""

    def __init__(self, cell: SimCell, robot):
        self._cell, self._robot = cell, robot

    def capture(self) -> Capture:
        self._cell.place(self._robot.joints())
        return self._cell._capture()
