"""ROS bags in and out (hardware/rosbag.py, issue 25): a twin session written as a ROS 2 bag and
replayed gives the same verdict and the same X_ES; another tool's bag (16UC1 millimetres, tf for
the flange) replays through the same cell; a bag without the topics needed is one line naming the
topics it has."""

import dataclasses
import sqlite3

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.cli import main
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario, pose

pytest.importorskip("rosbags")


def test_an_inspection_written_as_a_ros2_bag_replays_with_the_same_verdict(tmp_path):
    from pydrake.common.schema import Transform
    from rosbags.highlevel import AnyReader

    from bestview_drake.hardware.record import BAG_DIR
    from bestview_drake.online.manual_plan import write_manual_plan
    from bestview_drake.online.run import replay_inspection, run_inspection
    from bestview_drake.twin.truth import TruthConfig

    demo = load_scenario(SCENES_DIR / "demo.yaml")
    inspection = dataclasses.replace(demo.inspection, scan=dataclasses.replace(demo.inspection.scan, waypoints=[]),
                                     motion=dataclasses.replace(demo.inspection.motion, time_limit_s=3.0))
    scenario = dataclasses.replace(demo, inspection=inspection)
    write_manual_plan(scenario, [(55, -116, 0.30)], tmp_path / "plan")
    X_WP = pose(scenario.part.X_WP)
    truth = TruthConfig(part_X_WP=Transform(RigidTransform(X_WP.rotation(), X_WP.translation() + [0.003, 0, 0])))
    twin = run_inspection(scenario, tmp_path / "plan", truth, tmp_path / "twin", record=tmp_path / "rec", bag=True)
    bag = tmp_path / "rec" / BAG_DIR
    # What ROS tools read: a rosbag2 folder (metadata.yaml, sqlite3) with the standard message types.
    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert reader.message_count > 5
    assert topics["/camera/depth/image_rect_raw"] == "sensor_msgs/msg/Image"
    assert topics["/camera/depth/camera_info"] == "sensor_msgs/msg/CameraInfo"
    assert topics["/joint_states"] == "sensor_msgs/msg/JointState" and topics["/tf"] == "tf2_msgs/msg/TFMessage"
    (db,) = bag.glob("*.db3")
    with sqlite3.connect(db) as connection:
        assert {row[0] for row in connection.execute("select name from topics")} == set(topics)
    replay = replay_inspection(scenario, tmp_path / "plan", bag, tmp_path / "replay")
    a, b = twin.inspection.verdict, replay.inspection.verdict
    assert a.status == b.status == "fail" and b.reason == a.reason
    assert b.deviation.distance_mm == pytest.approx(a.deviation.distance_mm, abs=1e-9)
    assert b.deviation.angle_deg == pytest.approx(a.deviation.angle_deg, abs=1e-9)
    np.testing.assert_array_equal(replay.inspection.capture.depth, twin.inspection.capture.depth)


def test_a_calibration_written_as_a_ros2_bag_replays_with_the_same_mounting(demo_yaml, tmp_path):
    from bestview_drake.calibration.io import load_calibrated_X_ES

    small = ["--poses", "6", "--render-size", "640", "360"]
    assert main(["calibrate", str(demo_yaml), "--simulate", *small, "--record", str(tmp_path / "rec"), "--bag",
                 "--out", str(tmp_path / "twin")]) == 0
    assert main(["calibrate", str(demo_yaml), "--replay", str(tmp_path / "rec" / "bag"), *small, "--pixel-noise", "0.3",
                 "--out", str(tmp_path / "replay")]) == 0
    X_twin = load_calibrated_X_ES(tmp_path / "twin" / "calibration.yaml")
    X_replay = load_calibrated_X_ES(tmp_path / "replay" / "calibration.yaml")
    np.testing.assert_allclose(X_replay.GetAsMatrix4(), X_twin.GetAsMatrix4(), atol=1e-12)


def _foreign_bag(path, topics=("depth", "info", "joints", "tf")):
    """A bag as another tool writes it: 16UC1 millimetres, CameraInfo, JointState and tf, two captures."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from bestview_drake.hardware import rosbag

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    info = {"width": 6, "height": 4, "fx": 5.0, "fy": 5.0, "cx": 2.5, "cy": 1.5, "distortion": [0.0] * 5}
    with Writer(path, version=8) as writer:
        connections = {}

        def write(topic, ns, message):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, message.__msgtype__, typestore=store)
            writer.write(connections[topic], ns, store.serialize_cdr(message, message.__msgtype__))

        for k, q0 in enumerate((0.1, 0.2)):
            ns = (k + 1) * 1_000_000_000
            q = np.r_[q0, np.zeros(6)]
            X_BE = RigidTransform(RollPitchYaw(0.1 * k, 0, 0), [q0, 0, 0.5]).GetAsMatrix4()
            if "joints" in topics:
                write("/franka/joint_states", ns, types["sensor_msgs/msg/JointState"](
                    header=rosbag._header(types, ns, ""), name=rosbag.JOINT_NAMES, position=q, velocity=np.zeros(0),
                    effort=np.zeros(0)))
            if "tf" in topics:
                write("/tf", ns, types["tf2_msgs/msg/TFMessage"](
                    transforms=[rosbag._transform(types, ns, "panda_link0", "panda_link8", X_BE)]))
            if "info" in topics:
                write("/cam/depth/camera_info", ns + 1, rosbag._camera_info(types, ns + 1, "cam", info))
            if "depth" in topics:
                millimetres = np.full((4, 6), 500 + 100 * k, dtype=np.uint16)
                millimetres[0, 0] = 0
                write("/cam/depth/image_raw", ns + 2, rosbag._image(types, ns + 2, "cam", millimetres, "16UC1"))
    return path


def test_another_tool_s_bag_replays_its_joints_flange_and_millimetres(tmp_path):
    from bestview_drake.hardware.replay import ReplayError, open_replay

    bag = _foreign_bag(tmp_path / "foreign")
    X_WB, X_ES = RigidTransform([0.0, 0.0, 0.1]), RigidTransform(RollPitchYaw(0, 0, 0.2), [0.0, 0.01, 0.05])
    cell = open_replay(bag, X_WB, X_ES)
    for k, q0 in enumerate((0.1, 0.2)):
        q = np.r_[q0, np.zeros(6)]
        if k:  # the first capture is at the initial joints: no move before it
            execution = cell.robot.move_to(q)
            assert execution.completed and np.allclose(execution.q, q)
        np.testing.assert_allclose(cell.robot.joints(), q)
        X_BE = RigidTransform(RollPitchYaw(0.1 * k, 0, 0), [q0, 0, 0.5])
        np.testing.assert_allclose(cell.robot.X_BE().GetAsMatrix4(), X_BE.GetAsMatrix4(), atol=1e-12)
        capture = cell.camera.capture()
        assert capture.depth[0, 0] == 0 and capture.depth[1, 1] == pytest.approx(0.5 + 0.1 * k, abs=1e-6)
        np.testing.assert_allclose(capture.X_WS.GetAsMatrix4(), (X_WB @ X_BE @ X_ES).GetAsMatrix4(), atol=1e-12)
        assert capture.intrinsics.K[0, 0] == 5.0 and capture.color is None
    with pytest.raises(ReplayError, match="the recording ends after"):
        cell.camera.capture()


def test_a_bag_without_the_topics_needed_names_those_it_has(tmp_path, capsys):
    from bestview_drake.hardware.replay import open_replay
    from bestview_drake.hardware.rosbag import BagError

    bag = _foreign_bag(tmp_path / "only_tf", topics=("tf", "info"))
    with pytest.raises(BagError, match=r"only_tf: the bag has no depth sensor_msgs/Image, no sensor_msgs/JointState; "
                                       r"its topics: /cam/depth/camera_info \(sensor_msgs/msg/CameraInfo\), /tf "
                                       r"\(tf2_msgs/msg/TFMessage\)$"):
        open_replay(bag, RigidTransform(), RigidTransform())
    no_tf = _foreign_bag(tmp_path / "no_tf", topics=("depth", "info", "joints"))
    with pytest.raises(BagError, match=r"no tf \(panda_link0 -> panda_link8\) for the flange; its topics: "):
        open_replay(no_tf, RigidTransform(), RigidTransform())
    status = main(["reconstruct", str(SCENES_DIR / "demo.yaml"), "--auto", "--scans", "2", "--no-mesh", "--replay",
                   str(bag), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "its topics: /cam/depth/camera_info" in err[0], err
    assert not (tmp_path / "out").exists()
