"""ROS bags in and out of the recorded folder (`record.py`'s), with rosbags (pure Python).

    close_recording(recording, bag)     a Recording closed, and written as FOLDER/bag too
    write_ros2_bag(folder, bag)         a recorded folder as a ROS 2 bag (sqlite3) that `ros2 bag`
                                        and rosbags open
    bag_to_folder(bag, folder, X_WB, X_ES)  a ROS 1 (.bag) or ROS 2 bag (a folder with
                                        metadata.yaml) as a recorded folder, for `ReplayCell`

The topics written, one message per recorded step, stamped 1 s + 0.1 s per step:

    /joint_states                  sensor_msgs/JointState    the joints after each move (and the initial ones)
    /tf                            tf2_msgs/TFMessage        panda_link0 -> panda_link8 (X_BE) with each joint state;
                                                             world -> camera_depth_optical_frame (X_WS) at a capture
    /camera/depth/image_rect_raw   sensor_msgs/Image 32FC1   the depth, metres (0: no return)
    /camera/depth/camera_info      sensor_msgs/CameraInfo    its intrinsics (plumb_bob)
    /camera/color/image_raw        sensor_msgs/Image rgb8    the colour image, where there is one
    /camera/color/camera_info      sensor_msgs/CameraInfo
    /bestview/steps                std_msgs/String           each step's manifest record (JSON): the goals and
                                                             executions, so the replay is the recording's

Read back, a bag needs a depth Image (16UC1 millimetres or 32FC1 metres), its CameraInfo and a
JointState topic; /bestview/steps, or else tf from panda_link0 to panda_link8 for the flange
(X_WS = X_WB X_BE X_ES with the scenario's mounting). Without them `BagError` names the topics
the bag has. A foreign bag's moves are its joint states before each capture, each the goal of
its move.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.errors import BestviewError
from bestview_drake.hardware.record import FORMAT, FRAMES_DIR, MANIFEST, VERSION, pose_matrix, save_color_png

_log = logging.getLogger(__name__)

JOINTS = "/joint_states"
TF = "/tf"
DEPTH = "/camera/depth/image_rect_raw"
DEPTH_INFO = "/camera/depth/camera_info"
COLOR = "/camera/color/image_raw"
COLOR_INFO = "/camera/color/camera_info"
STEPS = "/bestview/steps"
BASE_FRAME, FLANGE_FRAME, WORLD_FRAME, SENSOR_FRAME = (
    "panda_link0", "panda_link8", "world", "camera_depth_optical_frame")
JOINT_NAMES = [f"panda_joint{i}" for i in range(1, 8)]
DEPTH_ENCODINGS = ("32FC1", "16UC1", "mono16")


#: The ROS 2 bag of a session, beside its manifest (`--record DIR --bag`).
BAG_DIR = "bag"


def close_recording(recording, bag: bool = False) -> Path:
    """Closes a `record.Recording` (its manifest written) and, with bag, writes the session as a
    ROS 2 bag into its folder's BAG_DIR (replacing one there); returns the manifest's path."""
    import shutil

    path = recording.close()
    if bag:
        shutil.rmtree(recording.folder / BAG_DIR, ignore_errors=True)
        write_ros2_bag(recording.folder, recording.folder / BAG_DIR)
    return path


class BagError(BestviewError):
    """A bag that cannot be replayed: unreadable, or without the topics needed (exit status 2)."""


def is_bag(path: Path) -> bool:
    """A ROS 1 bag file or a ROS 2 bag folder (metadata.yaml)."""
    path = Path(path)
    return (path.is_file() and path.suffix == ".bag") or (path.is_dir() and (path / "metadata.yaml").is_file())


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(types, ns: int):
    return types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(types, ns: int, frame: str):
    return types["std_msgs/msg/Header"](stamp=_stamp(types, ns), frame_id=frame)


def _transform(types, ns: int, parent: str, child: str, X: np.ndarray):
    q = RotationMatrix(np.asarray(X)[:3, :3]).ToQuaternion()
    t = np.asarray(X)[:3, 3]
    transform = types["geometry_msgs/msg/Transform"](
        translation=types["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
        rotation=types["geometry_msgs/msg/Quaternion"](x=q.x(), y=q.y(), z=q.z(), w=q.w()))
    return types["geometry_msgs/msg/TransformStamped"](header=_header(types, ns, parent), child_frame_id=child,
                                                       transform=transform)


def _camera_info(types, ns: int, frame: str, record: dict):
    K = np.array([[record["fx"], 0, record["cx"]], [0, record["fy"], record["cy"]], [0, 0, 1.0]])
    P = np.c_[K, np.zeros(3)]
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return types["sensor_msgs/msg/CameraInfo"](
        header=_header(types, ns, frame), height=int(record["height"]), width=int(record["width"]),
        distortion_model="plumb_bob", d=np.asarray(record["distortion"], dtype=float), k=K.ravel(),
        r=np.eye(3).ravel(), p=P.ravel(), binning_x=0, binning_y=0, roi=roi)


def _image(types, ns: int, frame: str, pixels: np.ndarray, encoding: str):
    pixels = np.ascontiguousarray(pixels)
    return types["sensor_msgs/msg/Image"](
        header=_header(types, ns, frame), height=pixels.shape[0], width=pixels.shape[1], encoding=encoding,
        is_bigendian=0, step=pixels.strides[0], data=pixels.view(np.uint8).ravel())


def write_ros2_bag(folder: str | Path, bag: str | Path) -> Path:
    """Writes the recorded folder (its manifest and frames) as a ROS 2 bag at `bag` (a new folder)."""
    import cv2
    from rosbags.rosbag2 import Writer

    folder, bag = Path(folder), Path(bag)
    manifest = json.loads((folder / MANIFEST).read_text())
    store = _typestore()
    types = store.types
    messages = []  # (topic, msgtype, message) in order

    def joints(ns, q, X_BE):
        messages.append((ns, JOINTS, types["sensor_msgs/msg/JointState"](
            header=_header(types, ns, BASE_FRAME), name=JOINT_NAMES, position=np.asarray(q, dtype=float),
            velocity=np.zeros(0), effort=np.zeros(0))))
        messages.append((ns, TF, types["tf2_msgs/msg/TFMessage"](
            transforms=[_transform(types, ns, BASE_FRAME, FLANGE_FRAME, np.asarray(X_BE, dtype=float))])))

    initial = manifest["initial"]
    joints(1_000_000_000, initial["joints"], initial["X_BE"])
    for index, step in enumerate(manifest["steps"]):
        ns = 1_000_000_000 + (index + 1) * 100_000_000
        messages.append((ns, STEPS, types["std_msgs/msg/String"](data=json.dumps(step))))
        if step["step"] == "move":
            joints(ns, step["q"], step["X_BE"])
            continue
        depth = np.load(folder / step["depth"]).astype(np.float32) * np.float32(step.get("depth_scale_m", 1.0))
        messages.append((ns, DEPTH, _image(types, ns, SENSOR_FRAME, depth, "32FC1")))
        messages.append((ns, DEPTH_INFO, _camera_info(types, ns, SENSOR_FRAME, step["intrinsics"])))
        messages.append((ns, TF, types["tf2_msgs/msg/TFMessage"](
            transforms=[_transform(types, ns, WORLD_FRAME, SENSOR_FRAME, np.asarray(step["X_WS"], dtype=float))])))
        if step.get("color"):
            rgb = cv2.cvtColor(cv2.imread(str(folder / step["color"]), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
            messages.append((ns, COLOR, _image(types, ns, "camera_color_optical_frame", rgb, "rgb8")))
            messages.append((ns, COLOR_INFO, _camera_info(types, ns, "camera_color_optical_frame",
                                                          step["color_intrinsics"])))
    with Writer(bag, version=8) as writer:
        connections = {}
        for ns, topic, message in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, message.__msgtype__, typestore=store)
            writer.write(connections[topic], ns, store.serialize_cdr(message, message.__msgtype__))
    _log.info("ROS 2 bag: %d messages on %d topics written to %s", len(messages), len(connections), bag)
    return bag


def _field(message, *names):
    for name in names:
        if hasattr(message, name):
            return getattr(message, name)
    raise AttributeError(names[0])


def _intrinsics(info) -> dict:
    K = np.asarray(_field(info, "k", "K"), dtype=float).reshape(3, 3)
    d = list(np.asarray(_field(info, "d", "D"), dtype=float)[:5])
    return {"width": int(info.width), "height": int(info.height), "fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2],
            "cy": K[1, 2], "distortion": d + [0.0] * (5 - len(d))}


def _pixels(image) -> np.ndarray:
    data = np.asarray(image.data, dtype=np.uint8)
    encoding = image.encoding
    if encoding == "32FC1":
        dtype, channels = np.dtype("<f4" if not image.is_bigendian else ">f4"), 1
    elif encoding in ("16UC1", "mono16"):
        dtype, channels = np.dtype("<u2" if not image.is_bigendian else ">u2"), 1
    elif encoding in ("rgb8", "bgr8"):
        dtype, channels = np.dtype(np.uint8), 3
    else:
        raise ValueError(encoding)
    rows = data.reshape(image.height, image.step)[:, : image.width * channels * dtype.itemsize]
    pixels = rows.copy().view(dtype).reshape(image.height, image.width, channels)
    pixels = pixels[:, :, 0] if channels == 1 else pixels
    return pixels[:, :, ::-1].copy() if encoding == "bgr8" else pixels


def _pose_of(transform) -> np.ndarray:
    t, q = transform.translation, transform.rotation
    return RigidTransform(Quaternion(q.w, q.x, q.y, q.z), [t.x, t.y, t.z]).GetAsMatrix4()


def bag_to_folder(bag: str | Path, folder: str | Path, X_WB: RigidTransform, X_ES: RigidTransform) -> Path:
    """Writes a bag as a recorded folder (module docstring); returns the folder.

    Raises:
        BagError: the bag does not open, or lacks a needed topic (the topics it has named).
    """
    from rosbags.highlevel import AnyReader

    bag, folder = Path(bag), Path(folder)
    try:
        reader = AnyReader([bag], default_typestore=_typestore())
        reader.open()
    except Exception as error:  # rosbags raises its own errors for every malformed file
        raise BagError(f"{bag}: not a ROS 1 or ROS 2 bag ({error})") from None
    try:
        return _convert(reader, bag, folder, X_WB, X_ES)
    finally:
        reader.close()


def _convert(reader, bag: Path, folder: Path, X_WB: RigidTransform, X_ES: RigidTransform) -> Path:
    topics = {c.topic: c.msgtype for c in reader.connections}
    has = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
    by_type = lambda kind: [t for t, m in sorted(topics.items()) if m == kind]  # noqa: E731
    images, infos, states = (by_type("sensor_msgs/msg/Image"), by_type("sensor_msgs/msg/CameraInfo"),
                             by_type("sensor_msgs/msg/JointState"))
    depth_topic = DEPTH if DEPTH in images else next((t for t in images if "depth" in t), None)
    info_topic = (DEPTH_INFO if DEPTH_INFO in infos
                  else next((t for t in infos if "depth" in t), infos[0] if infos else None))
    joint_topic = JOINTS if JOINTS in states else (states[0] if states else None)
    tf_topic = TF if topics.get(TF) == "tf2_msgs/msg/TFMessage" else None
    steps_topic = STEPS if topics.get(STEPS) == "std_msgs/msg/String" else None
    missing = [what for what, topic in (("depth sensor_msgs/Image", depth_topic),
                                        ("sensor_msgs/CameraInfo", info_topic),
                                        ("sensor_msgs/JointState", joint_topic)) if topic is None]
    if steps_topic is None and tf_topic is None:
        missing.append(f"tf ({BASE_FRAME} -> {FLANGE_FRAME}) for the flange")
    if missing:
        raise BagError(f"{bag}: the bag has no {', no '.join(missing)}; its topics: {has}")
    color_topic = COLOR if COLOR in images else next((t for t in images if "color" in t or "rgb" in t), None)
    color_info = COLOR_INFO if COLOR_INFO in infos else next((t for t in infos if "color" in t), None)
    wanted = [c for c in reader.connections if c.topic in {depth_topic, info_topic, joint_topic, tf_topic, steps_topic,
                                                           color_topic, color_info}]
    events = []  # (time ns, topic, message)
    for connection, ns, raw in reader.messages(connections=wanted):
        events.append((ns, connection.topic, reader.deserialize(raw, connection.msgtype)))
    events.sort(key=lambda e: (e[0], e[1] == depth_topic))  # a depth image after what shares its stamp
    (folder / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
    last = {}  # the latest camera infos and colour image
    states_seen, captures, recorded = [], [], []  # captures: (depth, colour, infos, q, X_BE) at each depth image
    X_BE = first_X_BE = None
    for ns, topic, message in events:
        if topic == steps_topic:
            recorded.append(json.loads(message.data))
        elif topic == joint_topic:
            states_seen.append(np.asarray(message.position, dtype=float)[:7])
        elif topic == tf_topic:
            for t in message.transforms:
                if t.header.frame_id == BASE_FRAME and t.child_frame_id == FLANGE_FRAME:
                    X_BE = _pose_of(t.transform)
                    first_X_BE = X_BE if first_X_BE is None else first_X_BE
        elif topic == depth_topic:
            captures.append((message, last.pop("color", None), last.get(info_topic), last.get(color_info),
                             states_seen[-1] if states_seen else None, X_BE))
        elif topic == color_topic:
            last["color"] = message
        else:
            last[topic] = message
    if not captures:
        raise BagError(f"{bag}: {depth_topic} holds no image; its topics: {has}")
    if not states_seen:
        raise BagError(f"{bag}: {joint_topic} holds no joint state; its topics: {has}")
    frames = []
    for index, (image, *_) in enumerate(captures):
        try:
            depth = _pixels(image).astype(np.float32)
        except ValueError:
            raise BagError(f"{bag}: {depth_topic}: encoding {image.encoding!r}; expected 32FC1 (metres) or 16UC1 "
                           "(millimetres)") from None
        if image.encoding != "32FC1":
            depth *= np.float32(0.001)
        name = Path(FRAMES_DIR) / f"{index:03d}_depth.npy"
        np.save(folder / name, depth)
        frames.append(name.as_posix())
    if first_X_BE is None and not recorded:
        raise BagError(f"{bag}: no tf from {BASE_FRAME} to {FLANGE_FRAME} (the flange pose); its topics: {has}")
    if recorded:
        manifest_steps = _recorded_steps(recorded, frames, captures, folder)
    else:
        manifest_steps = _foreign_steps(bag, states_seen[0], captures, frames, folder, X_WB, X_ES)
    initial = {"joints": states_seen[0].tolist(),
               "X_BE": (first_X_BE if first_X_BE is not None else np.eye(4)).tolist()}
    manifest = {"format": FORMAT, "version": VERSION, "initial": initial, "steps": manifest_steps,
                "source": str(bag)}
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    _log.info("bag %s: %d captures, %d moves read", bag, len(captures),
              sum(s["step"] == "move" for s in manifest_steps))
    return folder


def _recorded_steps(recorded: list[dict], frames: list[str], captures: list, folder: Path) -> list[dict]:
    """Our own bag: the manifest's steps as recorded, the frames from the images."""
    taken = iter(range(len(captures)))
    out = []
    for step in recorded:
        if step["step"] == "capture":
            index = next(taken, None)
            if index is None:
                raise BagError("the bag's /bestview/steps name more captures than it has depth images")
            step = dict(step, depth=frames[index], depth_scale_m=1.0, color=None)
            color = captures[index][1]
            if color is not None:
                name = Path(FRAMES_DIR) / f"{index:03d}_color.png"
                save_color_png(folder / name, _pixels(color))
                step["color"] = name.as_posix()
        out.append(step)
    return out


def _foreign_steps(bag, q_initial, captures, frames, folder, X_WB, X_ES) -> list[dict]:
    """Another tool's bag: each capture preceded by a move to the last joint state before it (its goal)."""
    out, previous = [], q_initial
    for index, (image, color, info, color_info, q, X_BE) in enumerate(captures):
        if info is None:
            raise BagError(f"{bag}: no camera_info before depth image {index}")
        if X_BE is None:
            raise BagError(f"{bag}: no tf from {BASE_FRAME} to {FLANGE_FRAME} before depth image {index}")
        if q is not None and np.max(np.abs(q - previous)) > 1e-9:
            out.append({"step": "move", "command": "move", "goal": q.tolist(), "q": q.tolist(), "X_BE": X_BE.tolist(),
                        "completed": True, "configurations": 1, "contacts": 0, "min_distance_m": "nan", "reason": ""})
            previous = q
        X_WS = X_WB @ RigidTransform(X_BE) @ X_ES
        step = {"step": "capture", "depth": frames[index], "depth_scale_m": 1.0, "color": None,
                "intrinsics": _intrinsics(info), "color_intrinsics": None, "X_WS": pose_matrix(X_WS)}
        if color is not None and color_info is not None:
            name = Path(FRAMES_DIR) / f"{index:03d}_color.png"
            save_color_png(folder / name, _pixels(color))
            step["color"], step["color_intrinsics"] = name.as_posix(), _intrinsics(color_info)
        out.append(step)
    return out
