"""Reading a bag's odometry and camera topics as localizer events.

``nav_msgs/Odometry`` → increments in the robot frame of the previous pose
[forward, sideways, up, rotation] (REP-103: x forward, y left, yaw counter-clockwise);
``sensor_msgs/CompressedImage`` → its JPEG/PNG bytes; ``sensor_msgs/Image`` → PNG bytes
of its pixels (lossless). Time ``t`` is the header stamp (the bag's log time if unset).
"""

from __future__ import annotations

import contextlib
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from signloc.errors import SignlocError

ODOMETRY = "nav_msgs/msg/Odometry"
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
#: increments smaller than this (m, rad) are a robot standing still: not an event
STILL = 1e-9


@dataclass
class BagEvent:
    """An event from a bag: ``odometry`` with ``delta``, or ``image`` with encoded bytes."""

    type: str
    t: float
    delta: list[float] | None = None
    data: bytes | None = None
    name: str = ""

    def to_json(self) -> dict[str, Any]:
        if self.type == "odometry":
            return {"type": "odometry", "delta": self.delta, "t": self.t}
        return {"type": "image", "path": self.name, "t": self.t}


def yaw_of(q: Any) -> float:
    """Yaw (rad) of a quaternion message."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def increment(prev: tuple[float, float, float, float], cur: tuple[float, float, float, float]) -> list[float]:
    """Robot-frame increment from pose (x, y, z, yaw) `prev` to `cur`."""
    dx, dy = cur[0] - prev[0], cur[1] - prev[1]
    c, s = math.cos(prev[3]), math.sin(prev[3])
    rot = (cur[3] - prev[3] + math.pi) % (2 * math.pi) - math.pi
    return [c * dx + s * dy, -s * dx + c * dy, cur[2] - prev[2], rot]


def _stamp(msg: Any, logtime: int) -> float:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    if st is not None:
        sec = getattr(st, "sec", None)
        nsec = getattr(st, "nanosec", getattr(st, "nsec", 0))
        if sec is not None and (sec or nsec):
            return sec + nsec * 1e-9
    return logtime * 1e-9


def image_bytes(msg: Any, msgtype: str) -> bytes:
    """Encoded bytes of an image message (raw pixels become a PNG)."""
    if msgtype.endswith("CompressedImage"):
        return bytes(msg.data)
    import cv2

    enc = msg.encoding.lower()
    chans = {"mono8": 1, "8uc1": 1, "bgr8": 3, "rgb8": 3, "8uc3": 3, "bgra8": 4, "rgba8": 4, "8uc4": 4}
    if enc not in chans:
        raise SignlocError(f"image encoding {msg.encoding!r} is not supported "
                           f"(use one of {', '.join(sorted(chans))} or CompressedImage)")
    k = chans[enc]
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if buf.size < msg.height * msg.step:
        raise SignlocError(f"image message has {buf.size} bytes, expected {msg.height * msg.step}")
    img: np.ndarray = buf[: msg.height * msg.step].reshape(msg.height, msg.step)[:, : msg.width * k]
    img = img.reshape(msg.height, msg.width, k) if k > 1 else img.reshape(msg.height, msg.width)
    if enc.startswith("rgb"):
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR if k == 3 else cv2.COLOR_RGBA2BGRA)
    ok, png = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise SignlocError("cannot encode the image message")
    return png.tobytes()


@contextlib.contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """An open `rosbags` AnyReader (ROS 1 .bag, ROS 2 folder, bare .mcap or .db3)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    p = Path(path)
    if not p.exists():
        raise SignlocError("bag not found", path=p)
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        raise SignlocError("not a ROS 2 bag folder (it has no metadata.yaml); --bag takes a "
                           "ROS 1 .bag, a ROS 2 bag folder or a .mcap/.db3 file", path=p)
    try:
        reader = AnyReader([p], default_typestore=_typestore())
        reader.open()
    except (AnyReaderError, OSError) as exc:
        raise SignlocError(f"cannot read the bag: {exc}", path=p) from None
    try:
        yield reader
    finally:
        reader.close()


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _connections(reader: Any, topic: str | None, types: tuple[str, ...], what: str, path: Path) -> list:
    if not topic:
        return []
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        avail = ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)) or "none"
        raise SignlocError(f"no topic {topic!r} in the bag; topics: {avail}", path=path)
    bad = [c.msgtype for c in conns if c.msgtype not in types]
    if bad:
        raise SignlocError(f"{what} topic {topic!r} carries {bad[0]}, expected {' or '.join(types)}",
                           path=path)
    return conns


def bag_events(path: str | Path, image_topic: str | None, odom_topic: str | None) -> Iterator[BagEvent]:
    """Odometry increments and frames of a bag, in the bag's order."""
    from rosbags.highlevel import AnyReaderError

    p = Path(path)
    with open_bag(p) as reader:
        odom = _connections(reader, odom_topic, (ODOMETRY,), "odometry", p)
        cams = _connections(reader, image_topic, IMAGE_TYPES, "image", p)
        if not odom and not cams:
            raise SignlocError("give --image-topic and/or --odom-topic", path=p)
        odom_ids = {id(c) for c in odom}
        prev = None
        k = 0
        for conn, logtime, raw in reader.messages(connections=odom + cams):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except (AnyReaderError, struct.error, IndexError, KeyError, ValueError) as exc:
                raise SignlocError(f"cannot decode a {conn.msgtype} message on {conn.topic}: {exc}",
                                   path=p) from None
            t = _stamp(msg, logtime)
            if id(conn) in odom_ids:
                pose = msg.pose.pose
                cur = (pose.position.x, pose.position.y, pose.position.z, yaw_of(pose.orientation))
                if not all(math.isfinite(v) for v in cur):
                    raise SignlocError(f"odometry at t={t:.3f} is not finite", path=p)
                if prev is not None:
                    d = increment(prev, cur)
                    if max(abs(v) for v in d) > STILL:
                        yield BagEvent("odometry", t, delta=d)
                prev = cur
            else:
                ext = "jpg" if conn.msgtype.endswith("CompressedImage") and \
                    "png" not in getattr(msg, "format", "").lower() else "png"
                yield BagEvent("image", t, data=image_bytes(msg, conn.msgtype), name=f"frame{k:06d}.{ext}")
                k += 1


GT_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
            "nav_msgs/msg/Odometry")


def topic_ground_truth(path: str | Path, topic: str, graph: Any) -> list[tuple[float, dict[str, Any]]]:
    """Ground truth from a pose topic in the map frame (the graph's world frame): each
    message → the nearest traversable node (in x, y, z) and the yaw as heading, by time."""
    from scipy.spatial import cKDTree

    p = Path(path)
    a = graph.arrays()
    cand = np.nonzero(a.traversable)[0]
    tree = cKDTree(a.pos[cand])
    out = []
    with open_bag(p) as reader:
        conns = _connections(reader, topic, GT_TYPES, "ground-truth", p)
        for conn, logtime, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
            xyz = (pose.position.x, pose.position.y, pose.position.z)
            _, k = tree.query(xyz)
            out.append((_stamp(msg, logtime), {"node": a.ids[cand[int(k)]],
                                               "heading": yaw_of(pose.orientation)}))
    return sorted(out, key=lambda x: x[0])
