#!/usr/bin/env python3
"""Writes one COLD-layout sequence (a rendered twin, `omniloc simulate`) as robot recordings, with
the libraries robotics people record and convert with, not with omniloc:

  ros2-mcap/            rosbag2 folder, MCAP storage          (rosbags)
  ros2-sqlite/          rosbag2 folder, SQLite storage (.db3)  (rosbags)
  ros1.bag              ROS 1 bag                              (rosbags)
  ros2-direct.mcap      ROS 2 MCAP                             (mcap-ros2-support)
  foxglove-protobuf.mcap Foxglove schemas, protobuf            (foxglove-sdk)
  foxglove-json.mcap    Foxglove schemas, JSON                 (mcap)

Topics (ROS): /camera/image/compressed (sensor_msgs CompressedImage, the JPEGs untouched), /odom
(nav_msgs Odometry from odom.tdf), /ground_truth/pose (geometry_msgs PoseStamped at twice the
camera rate: at each image and half-way to the next), /tf (map -> base_link at the same times) and
/tf_static (base_link -> omni_cam). Foxglove: /camera (CompressedImage), /ground_truth (PoseInFrame),
/odom (PoseInFrame, frame odom), /tf (FrameTransforms).

usage: twin_to_bags.py SEQUENCE_FOLDER OUT_DIR [--formats ros2-mcap,ros2-sqlite,...]
"""

import argparse
import base64
import json
import math
import re
import sys
from pathlib import Path

NAME = re.compile(r"^t(\d+)\.(\d+)_x(-?[\d.]+)_y(-?[\d.]+)_a(-?[\d.]+)\.jpe?g$", re.IGNORECASE)
ALL = ["ros2-mcap", "ros2-sqlite", "ros1", "ros2-direct", "foxglove-protobuf", "foxglove-json"]


def read_sequence(folder: Path):
    images_dir = folder / "omni_cam" if (folder / "omni_cam").is_dir() else folder
    frames = []
    for p in sorted(images_dir.iterdir()):
        m = NAME.match(p.name)
        if not m:
            continue
        sec, usec = int(m.group(1)), int(m.group(2))
        frames.append(
            {
                "ns": sec * 1_000_000_000 + usec * 1000,
                "x": float(m.group(3)),
                "y": float(m.group(4)),
                "a": float(m.group(5)),
                "jpeg": p.read_bytes(),
            }
        )
    frames.sort(key=lambda f: f["ns"])
    odom = []
    tdf = next(iter(sorted(folder.rglob("odom.tdf"))), None)
    if tdf is not None:
        for line in tdf.read_text().splitlines():
            f = line.split()
            if len(f) < 12:
                continue
            odom.append({"ns": int(f[3]) * 1_000_000_000 + int(f[4]) * 1000, "x": float(f[8]), "y": float(f[9]), "a": float(f[11])})
    return frames, odom


def wrap(a):
    while a > math.pi:
        a -= 2 * math.pi
    while a <= -math.pi:
        a += 2 * math.pi
    return a


def truth_samples(frames):
    """Poses at each image and half-way to the next (linear position, shortest-way heading)."""
    out = []
    for i, f in enumerate(frames):
        out.append(f)
        if i + 1 < len(frames):
            g = frames[i + 1]
            out.append(
                {
                    "ns": (f["ns"] + g["ns"]) // 2,
                    "x": (f["x"] + g["x"]) / 2,
                    "y": (f["y"] + g["y"]) / 2,
                    "a": wrap(f["a"] + wrap(g["a"] - f["a"]) / 2),
                }
            )
    return out


def quat(a):
    return (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))


def ros_messages(frames, odom, typestore, damage=None):
    """(topic, msgtype, ns, message) in time order, as rosbags message objects. `damage` makes
    the recordings omniloc must refuse or warn about (see --damage)."""
    damage = damage or {}
    if "tf2_msgs/msg/TFMessage" not in typestore.types:
        # ROS 1 Noetic's store in rosbags lacks tf2_msgs; its definition is one line.
        from rosbags.typesys import get_types_from_msg

        typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = typestore.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    ros1 = "seq" in Header.__dataclass_fields__
    import numpy as np

    def header(ns, frame):
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if ros1:
            return Header(seq=0, stamp=stamp, frame_id=frame)
        return Header(stamp=stamp, frame_id=frame)

    def pose(s):
        qx, qy, qz, qw = quat(s["a"])
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=s["x"], y=s["y"], z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        )

    def transform(ns, parent, child, s):
        qx, qy, qz, qw = quat(s["a"])
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(ns, parent),
            child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=s["x"], y=s["y"], z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
        )

    msgs = []
    cov = np.zeros(36, dtype=np.float64)
    first = frames[0]["ns"]
    still = {"x": 0.0, "y": 0.0, "a": 0.0}
    msgs.append(
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            first,
            # The camera on the robot, and a laser mounted on a frame the tree does not reach.
            T["tf2_msgs/msg/TFMessage"](
                transforms=[transform(first, "base_link", "omni_cam", still), transform(first, "laser_mount", "laser", still)]
            ),
        )
    )
    cameras = ["/camera/image/compressed"] + (["/camera2/image/compressed"] if "two-cameras" in damage else [])
    raw = damage.get("encoding")
    for i, f in enumerate(frames):
        data = f["jpeg"]
        fmt = "jpeg"
        if damage.get("bad-image") == i:
            data = b"\xff\xd8" + bytes(range(256)) * 4
        if "webp" in damage:
            fmt = "webp"
        for cam in cameras:
            if "no-camera" in damage:
                break
            if raw:
                msgs.append((cam, *image_message(T, header(f["ns"], "omni_cam"), f["jpeg"], raw), ))
                continue
            msgs.append(
                (
                    cam,
                    "sensor_msgs/msg/CompressedImage",
                    f["ns"],
                    T["sensor_msgs/msg/CompressedImage"](header=header(f["ns"], "omni_cam"), format=fmt, data=np.frombuffer(data, dtype=np.uint8)),
                )
            )
    samples = truth_samples(frames)
    if "pose-stops" in damage:
        samples = samples[: len(samples) // 2]
    for s in samples:
        msgs.append(("/ground_truth/pose", "geometry_msgs/msg/PoseStamped", s["ns"], T["geometry_msgs/msg/PoseStamped"](header=header(s["ns"], "map"), pose=pose(s))))
        msgs.append(("/tf", "tf2_msgs/msg/TFMessage", s["ns"], T["tf2_msgs/msg/TFMessage"](transforms=[transform(s["ns"], "map", "base_link", s)])))
    for o in odom:
        twist = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0), angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        )
        msgs.append(
            (
                "/odom",
                "nav_msgs/msg/Odometry",
                o["ns"],
                T["nav_msgs/msg/Odometry"](
                    header=header(o["ns"], "odom"),
                    child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(o), covariance=cov),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
                ),
            )
        )
    msgs.sort(key=lambda m: m[2])
    return msgs


def image_message(T, header, jpeg, encoding):
    """The JPEG as another camera driver would publish it: PNG, or raw rgb8, bgr8 or mono8."""
    import io

    import numpy as np
    from PIL import Image

    img = Image.open(io.BytesIO(jpeg)).convert("RGB")
    ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
    if encoding == "png":
        out = io.BytesIO()
        img.save(out, format="PNG")
        data = np.frombuffer(out.getvalue(), dtype=np.uint8)
        return "sensor_msgs/msg/CompressedImage", ns, T["sensor_msgs/msg/CompressedImage"](header=header, format="png", data=data)
    a = np.asarray(img)
    if encoding == "bgr8":
        a = a[:, :, ::-1]
    elif encoding == "mono8":
        a = np.asarray(img.convert("L"))
    channels = 1 if a.ndim == 2 else 3
    h, w = a.shape[:2]
    return "sensor_msgs/msg/Image", ns, T["sensor_msgs/msg/Image"](
        header=header, height=h, width=w, encoding=encoding, is_bigendian=0, step=w * channels, data=np.ascontiguousarray(a).reshape(-1)
    )


def write_messages(writer, msgs, typestore, serialize):
    """Every message through one rosbags writer, a connection per topic."""
    with writer as w:
        conns = {}
        for topic, msgtype, ns, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=typestore)
            w.write(conns[topic], ns, serialize(msg, msgtype))


def write_rosbag2(path: Path, msgs, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=9 if storage == "mcap" else 8, storage_plugin=plugin)
    write_messages(writer, msgs, typestore, typestore.serialize_cdr)


def write_ros1(path: Path, msgs, typestore):
    from rosbags.rosbag1 import Writer

    write_messages(Writer(path), msgs, typestore, typestore.serialize_ros1)


def write_ros2_direct(path: Path, frames, odom):
    """Through mcap-ros2-support's writer, which takes message definitions and dicts."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)

    def definition(msgtype):
        # ROS 2 concatenated definitions, as `ros2 bag record` stores them.
        text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
        return text

    def header(ns, frame):
        return {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": frame}

    def pose(s):
        qx, qy, qz, qw = quat(s["a"])
        return {"position": {"x": s["x"], "y": s["y"], "z": 0.0}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}

    with open(path, "wb") as f:
        w = Writer(f)
        schemas = {}

        def schema(msgtype):
            if msgtype not in schemas:
                schemas[msgtype] = w.register_msgdef(msgtype, definition(msgtype))
            return schemas[msgtype]

        rows = []
        for fr in frames:
            rows.append((fr["ns"], "/camera/image/compressed", "sensor_msgs/msg/CompressedImage", {"header": header(fr["ns"], "omni_cam"), "format": "jpeg", "data": fr["jpeg"]}))
        for s in truth_samples(frames):
            rows.append((s["ns"], "/ground_truth/pose", "geometry_msgs/msg/PoseStamped", {"header": header(s["ns"], "map"), "pose": pose(s)}))
        zero = {"x": 0.0, "y": 0.0, "z": 0.0}
        for o in odom:
            rows.append(
                (
                    o["ns"],
                    "/odom",
                    "nav_msgs/msg/Odometry",
                    {
                        "header": header(o["ns"], "odom"),
                        "child_frame_id": "base_link",
                        "pose": {"pose": pose(o), "covariance": [0.0] * 36},
                        "twist": {"twist": {"linear": zero, "angular": zero}, "covariance": [0.0] * 36},
                    },
                )
            )
        rows.sort(key=lambda r: r[0])
        for ns, topic, msgtype, msg in rows:
            w.write_message(topic=topic, schema=schema(msgtype), message=msg, log_time=ns, publish_time=ns)
        w.finish()


def write_foxglove_protobuf(path: Path, frames, odom):
    import foxglove
    from foxglove.channels import CompressedImageChannel, FrameTransformsChannel, PoseInFrameChannel
    from foxglove.messages import CompressedImage, FrameTransform, FrameTransforms, Pose, PoseInFrame, Quaternion, Timestamp, Vector3

    def ts(ns):
        return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    def pose(s):
        qx, qy, qz, qw = quat(s["a"])
        return Pose(position=Vector3(x=s["x"], y=s["y"], z=0.0), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))

    with foxglove.open_mcap(str(path), allow_overwrite=True):
        cam = CompressedImageChannel("/camera")
        gt = PoseInFrameChannel("/ground_truth")
        od = PoseInFrameChannel("/odom")
        tf = FrameTransformsChannel("/tf")
        rows = [(f["ns"], "cam", f) for f in frames] + [(s["ns"], "gt", s) for s in truth_samples(frames)] + [(o["ns"], "od", o) for o in odom]
        rows.sort(key=lambda r: r[0])
        for ns, kind, s in rows:
            if kind == "cam":
                cam.log(CompressedImage(timestamp=ts(ns), frame_id="omni_cam", data=s["jpeg"], format="jpeg"), log_time=ns)
            elif kind == "gt":
                gt.log(PoseInFrame(timestamp=ts(ns), frame_id="map", pose=pose(s)), log_time=ns)
                qx, qy, qz, qw = quat(s["a"])
                tf.log(
                    FrameTransforms(
                        transforms=[
                            FrameTransform(
                                timestamp=ts(ns),
                                parent_frame_id="map",
                                child_frame_id="base_link",
                                translation=Vector3(x=s["x"], y=s["y"], z=0.0),
                                rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
                            )
                        ]
                    ),
                    log_time=ns,
                )
            else:
                od.log(PoseInFrame(timestamp=ts(ns), frame_id="odom", pose=pose(s)), log_time=ns)


def write_foxglove_json(path: Path, frames, odom):
    from mcap.writer import Writer

    def ts(ns):
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    def pose(s):
        qx, qy, qz, qw = quat(s["a"])
        return {"position": {"x": s["x"], "y": s["y"], "z": 0.0}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="twin_to_bags.py")
        image_schema = w.register_schema("foxglove.CompressedImage", "jsonschema", json.dumps({"type": "object"}).encode())
        pose_schema = w.register_schema("foxglove.PoseInFrame", "jsonschema", json.dumps({"type": "object"}).encode())
        tf_schema = w.register_schema("foxglove.FrameTransforms", "jsonschema", json.dumps({"type": "object"}).encode())
        cam = w.register_channel("/camera", "json", image_schema)
        gt = w.register_channel("/ground_truth", "json", pose_schema)
        od = w.register_channel("/odom", "json", pose_schema)
        tf = w.register_channel("/tf", "json", tf_schema)

        def transform(s):
            p = pose(s)
            return {
                "transforms": [
                    {
                        "timestamp": ts(s["ns"]),
                        "parent_frame_id": "map",
                        "child_frame_id": "base_link",
                        "translation": p["position"],
                        "rotation": p["orientation"],
                    }
                ]
            }

        rows = [(fr["ns"], cam, {"timestamp": ts(fr["ns"]), "frame_id": "omni_cam", "format": "jpeg", "data": base64.b64encode(fr["jpeg"]).decode()}) for fr in frames]
        rows += [(s["ns"], gt, {"timestamp": ts(s["ns"]), "frame_id": "map", "pose": pose(s)}) for s in truth_samples(frames)]
        rows += [(s["ns"], tf, transform(s)) for s in truth_samples(frames)]
        rows += [(o["ns"], od, {"timestamp": ts(o["ns"]), "frame_id": "odom", "pose": pose(o)}) for o in odom]
        rows.sort(key=lambda r: r[0])
        for seq, (ns, ch, msg) in enumerate(rows):
            w.add_message(channel_id=ch, log_time=ns, publish_time=ns, sequence=seq, data=json.dumps(msg).encode())
        w.finish()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sequence", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--formats", default=",".join(ALL))
    ap.add_argument(
        "--damage",
        default="",
        help="for the ROS formats, comma-separated: no-camera, two-cameras, webp (an unknown image format), "
        "bad-image=N (image N does not decode), pose-stops (ground truth ends half-way), "
        "encoding=png|rgb8|bgr8|mono8 (the images as PNG or raw sensor_msgs/Image)",
    )
    a = ap.parse_args()
    damage = {}
    for d in filter(None, a.damage.split(",")):
        k, _, v = d.partition("=")
        damage[k] = (int(v) if v.isdigit() else v) if v else True
    frames, odom = read_sequence(a.sequence)
    if not frames:
        sys.exit(f"{a.sequence}: no COLD-named JPEGs")
    a.out.mkdir(parents=True, exist_ok=True)
    formats = [f for f in a.formats.split(",") if f]
    ros = None
    for fmt in formats:
        if fmt in ("ros2-mcap", "ros2-sqlite"):
            from rosbags.typesys import Stores, get_typestore

            if ros is None:
                ros = ros_messages(frames, odom, get_typestore(Stores.ROS2_HUMBLE), damage)
            write_rosbag2(a.out / fmt, ros, "mcap" if fmt == "ros2-mcap" else "sqlite3")
        elif fmt == "ros1":
            from rosbags.typesys import Stores, get_typestore

            store = get_typestore(Stores.ROS1_NOETIC)
            write_ros1(a.out / "ros1.bag", ros_messages(frames, odom, store, damage), store)
        elif fmt == "ros2-direct":
            write_ros2_direct(a.out / "ros2-direct.mcap", frames, odom)
        elif fmt == "foxglove-protobuf":
            write_foxglove_protobuf(a.out / "foxglove-protobuf.mcap", frames, odom)
        elif fmt == "foxglove-json":
            write_foxglove_json(a.out / "foxglove-json.mcap", frames, odom)
        else:
            sys.exit(f"unknown format {fmt!r}; formats: {', '.join(ALL)}")
        print(f"wrote {fmt}", flush=True)


if __name__ == "__main__":
    main()
