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


def test_a_session_written_as_a_ros2_bag_replays_step_for_step(tmp_path):
    from rosbags.highlevel import AnyReader

    from bestview_drake.hardware.record import Recording
    from bestview_drake.hardware.replay import open_replay
    from bestview_drake.hardware.rosbag import BAG_DIR, close_recording
    from tests.test_hardware_replay import PlaneCell, _workflow

    cell = PlaneCell()
    recording = Recording(tmp_path / "rec", cell.robot, cell.camera)
    taken = _workflow(recording.robot, recording.camera)
    close_recording(recording, bag=True)
    bag = tmp_path / "rec" / BAG_DIR
    # What ROS tools read: a rosbag2 folder (metadata.yaml, sqlite3) with the standard message types.
    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert topics["/camera/depth/image_rect_raw"] == "sensor_msgs/msg/Image" and counts["/camera/depth/image_rect_raw"] == 3
    assert topics["/camera/depth/camera_info"] == "sensor_msgs/msg/CameraInfo"
    assert topics["/camera/color/image_raw"] == "sensor_msgs/msg/Image"
    assert topics["/joint_states"] == "sensor_msgs/msg/JointState" and counts["/joint_states"] == 4  # initial + 3 moves
    assert topics["/tf"] == "tf2_msgs/msg/TFMessage"
    (db,) = bag.glob("*.db3")
    with sqlite3.connect(db) as connection:
        assert {row[0] for row in connection.execute("select name from topics")} == set(topics)
    # Replayed: the same moves (the protective stop too) and the same captures, bit for bit.
    replayed = open_replay(bag, RigidTransform(), RigidTransform())
    again = _workflow(replayed.robot, replayed.camera)
    for (e, X_BE, capture), (e2, X_BE2, capture2) in zip(taken, again, strict=True):
        assert (e2.completed, e2.configurations, e2.contacts, e2.reason) == (e.completed, e.configurations, e.contacts, e.reason)
        np.testing.assert_array_equal(e2.q, e.q)
        np.testing.assert_allclose(X_BE2.GetAsMatrix4(), X_BE.GetAsMatrix4(), atol=1e-15)
        np.testing.assert_array_equal(capture2.depth, capture.depth)
        np.testing.assert_array_equal(capture2.color, capture.color)
        np.testing.assert_array_equal(capture2.X_WS.GetAsMatrix4(), capture.X_WS.GetAsMatrix4())
        np.testing.assert_array_equal(capture2.intrinsics.K, capture.intrinsics.K)


def test_a_calibration_written_as_a_ros2_bag_replays_with_the_same_mounting(demo_yaml, tmp_path):
    from bestview_drake.io.calibration_file import load_calibrated_X_ES

    small = ["--poses", "6", "--render-size", "640", "360"]
    assert main(["calibrate", str(demo_yaml), "--simulate", *small, "--record", str(tmp_path / "rec"), "--bag",
                 "--out", str(tmp_path / "twin")]) == 0
    assert main(["calibrate", str(demo_yaml), "--replay", str(tmp_path / "rec" / "bag"), *small, "--pixel-noise", "0.3",
                 "--out", str(tmp_path / "replay")]) == 0
    X_twin = load_calibrated_X_ES(tmp_path / "twin" / "calibration.yaml")
    X_replay = load_calibrated_X_ES(tmp_path / "replay" / "calibration.yaml")
    np.testing.assert_allclose(X_replay.GetAsMatrix4(), X_twin.GetAsMatrix4(), atol=1e-12)


def _foreign_bag(path, topics=("depth", "info", "joints", "tf"), ros1=False):
    """A bag as another tool writes it: 16UC1 millimetres, CameraInfo, JointState and tf, two
    captures; a ROS 1 .bag (ROS 1 field names, embedded message definitions) or a ROS 2 bag."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        from rosbags.rosbag1 import Writer

        serialize, writer = store.serialize_ros1, Writer(path)
    else:
        from rosbags.rosbag2 import Writer

        serialize, writer = store.serialize_cdr, Writer(path, version=8)
    T = store.types

    def header(ns, frame=""):
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame) if ros1 else T["std_msgs/msg/Header"](
            stamp=stamp, frame_id=frame)

    def camera_info(ns):
        K = np.array([5.0, 0, 2.5, 0, 5.0, 1.5, 0, 0, 1])
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        arrays = dict(zip(("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p"),
                          (np.zeros(5), K, np.eye(3).ravel(), np.r_[K[:3], 0, K[3:6], 0, K[6:], 0])))
        return T["sensor_msgs/msg/CameraInfo"](header=header(ns, "cam"), height=4, width=6, distortion_model="plumb_bob",
                                                binning_x=0, binning_y=0, roi=roi, **arrays)

    def transform(ns, X):
        q = RigidTransform(X).rotation().ToQuaternion()
        moved = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=X[0, 3], y=X[1, 3], z=X[2, 3]),
            rotation=T["geometry_msgs/msg/Quaternion"](x=q.x(), y=q.y(), z=q.z(), w=q.w()))
        return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
            header=header(ns, "panda_link0"), child_frame_id="panda_link8", transform=moved)])

    with writer:
        connections = {}

        def write(topic, ns, message):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, message.__msgtype__, typestore=store)
            writer.write(connections[topic], ns, serialize(message, message.__msgtype__))

        for k, q0 in enumerate((0.1, 0.2)):
            ns = (k + 1) * 10**9
            q = np.r_[q0, np.zeros(6)]
            X_BE = RigidTransform(RollPitchYaw(0.1 * k, 0, 0), [q0, 0, 0.5]).GetAsMatrix4()
            if "joints" in topics:
                write("/franka/joint_states", ns, T["sensor_msgs/msg/JointState"](
                    header=header(ns), name=[f"fr3_joint{i}" for i in range(1, 8)], position=q, velocity=np.zeros(0),
                    effort=np.zeros(0)))
            if "tf" in topics:
                write("/tf", ns, transform(ns, X_BE))
            if "info" in topics:
                write("/cam/depth/camera_info", ns + 1, camera_info(ns + 1))
            if "depth" in topics:
                millimetres = np.full((4, 6), 500 + 100 * k, dtype="<u2")
                millimetres[0, 0] = 0
                write("/cam/depth/image_raw", ns + 2, T["sensor_msgs/msg/Image"](
                    header=header(ns + 2, "cam"), height=4, width=6, encoding="16UC1", is_bigendian=0, step=12,
                    data=millimetres.view(np.uint8).ravel()))
    return path


@pytest.mark.parametrize("ros1", [False, True], ids=["ros2", "ros1"])
def test_another_tool_s_bag_replays_its_joints_flange_and_millimetres(tmp_path, ros1):
    from bestview_drake.hardware.replay import ReplayError, open_replay

    bag = _foreign_bag(tmp_path / ("foreign.bag" if ros1 else "foreign"), ros1=ros1)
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
    # --bag is a form of --record.
    assert main(["inspect", str(SCENES_DIR / "demo.yaml"), "--plan", str(tmp_path), "--bag", "--no-meshcat",
                 "--out", str(tmp_path / "out")]) == 2
    assert "inspect --bag writes the recording as a ROS 2 bag: give --record DIR too" in capsys.readouterr().err
