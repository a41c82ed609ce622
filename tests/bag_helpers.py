"""Writing test bags with `rosbags` (ROS 1 .bag, ROS 2 .db3 folder, bare .mcap) from a
sequence of odometry and image events, as a robot would have recorded them."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _time(T: Any, t: float) -> Any:
    sec = int(math.floor(t))
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))


def _header(T: Any, t: float, frame: str, ros1: bool, seq: int) -> Any:
    kw = {"seq": seq} if ros1 else {}
    return T["std_msgs/msg/Header"](stamp=_time(T, t), frame_id=frame, **kw)


def _odom(T: Any, t: float, pose: list[float], ros1: bool, seq: int) -> Any:
    x, y, z, yaw = pose
    v3 = T["geometry_msgs/msg/Vector3"]
    p = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                    orientation=T["geometry_msgs/msg/Quaternion"](
                                        x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
    return T["nav_msgs/msg/Odometry"](
        header=_header(T, t, "odom", ros1, seq), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=p, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36)))


def _image(T: Any, t: float, path: Path, raw: bool, ros1: bool, seq: int) -> tuple[str, Any]:
    header = _header(T, t, "camera", ros1, seq)
    if not raw:
        data = np.frombuffer(path.read_bytes(), dtype=np.uint8)
        return "sensor_msgs/msg/CompressedImage", T["sensor_msgs/msg/CompressedImage"](
            header=header, format="jpeg", data=data)
    import cv2

    img = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    h, w = img.shape[:2]
    return "sensor_msgs/msg/Image", T["sensor_msgs/msg/Image"](
        header=header, height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3,
        data=img.reshape(-1))


def _gt_pose(T: Any, t: float, graph: Any, gt: dict[str, Any], ros1: bool, seq: int) -> Any:
    x, y, z = (float(v) for v in graph.arrays().pos[graph.arrays().index[gt["node"]]])
    h = float(gt.get("heading") or 0.0)
    p = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x + 0.3, y=y - 0.2, z=z),
                                    orientation=T["geometry_msgs/msg/Quaternion"](
                                        x=0.0, y=0.0, z=math.sin(h / 2), w=math.cos(h / 2)))
    return T["geometry_msgs/msg/PoseStamped"](header=_header(T, t, "map", ros1, seq), pose=p)


def write_run_bag(path: Path, events: list[dict[str, Any]], base: Path, kind: str,
                  raw_images: bool = False, gt_graph: Any = None) -> Path:
    """A bag of `events` (odometry deltas integrated into /odom poses, image events as
    /camera frames; with `gt_graph`, their ground truth as /gt poses near the node):
    `kind` is "ros1" (.bag), "db3" (ROS 2 folder) or "mcap" (bare file)."""
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    tmp = None
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        target = path
        if kind == "mcap":
            tmp = tempfile.mkdtemp()
            target = Path(tmp) / "bag"
        writer = Writer(target, version=9,
                        storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    with writer:
        odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
        cam_type = "sensor_msgs/msg/Image" if raw_images else "sensor_msgs/msg/CompressedImage"
        cam = writer.add_connection("/camera/image" + ("" if raw_images else "/compressed"), cam_type,
                                    typestore=store)
        gtc = writer.add_connection("/gt", "geometry_msgs/msg/PoseStamped", typestore=store) \
            if gt_graph is not None else None
        pose = [0.0, 0.0, 0.0, 0.3]
        t_first = events[0]["t"] - 0.25
        writer.write(odom, int(round(t_first * 1e9)), ser(_odom(T, t_first, pose, ros1, 0), "nav_msgs/msg/Odometry"))
        for k, ev in enumerate(events, start=1):
            ns = int(round(ev["t"] * 1e9))
            if ev["type"] == "odometry":
                f, s, u, r = ev["delta"]
                c, si = math.cos(pose[3]), math.sin(pose[3])
                pose = [pose[0] + c * f - si * s, pose[1] + si * f + c * s, pose[2] + u, pose[3] + r]
                pose[3] = (pose[3] + math.pi) % (2 * math.pi) - math.pi
                writer.write(odom, ns, ser(_odom(T, ev["t"], pose, ros1, k), "nav_msgs/msg/Odometry"))
            elif ev["type"] == "image":
                mtype, msg = _image(T, ev["t"], base / ev["path"], raw_images, ros1, k)
                writer.write(cam, ns, ser(msg, mtype))
                if gtc is not None and ev.get("gt"):
                    gmsg = _gt_pose(T, ev["t"], gt_graph, ev["gt"], ros1, k)
                    writer.write(gtc, ns + 1000, ser(gmsg, "geometry_msgs/msg/PoseStamped"))
            else:
                raise ValueError(f"a bag cannot carry {ev['type']} events")
    if tmp is not None:
        shutil.move(str(next((Path(tmp) / "bag").glob("*.mcap"))), path)
        shutil.rmtree(tmp)
    return path
