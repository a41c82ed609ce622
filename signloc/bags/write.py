"""Writing estimates as ``geometry_msgs/PoseWithCovarianceStamped`` (frame ``map``, REP-103:
x east, y north, z up, yaw counter-clockwise from east, as the graph's world frame) into a
new ROS 1 ``.bag``, a bare ``.mcap`` file (Foxglove opens it; ROS 2 plays it) or a ROS 2
bag folder (MCAP storage) for any other name."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path
from typing import Any

from signloc.errors import SignlocError

POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"


def covariance6(cov3: list[list[float]], var_z: float = 0.0) -> list[float]:
    """The row-major 6×6 (x, y, z, roll, pitch, yaw) covariance from (x, y, heading)."""
    out = [0.0] * 36
    idx = (0, 1, 5)
    for i, a in enumerate(idx):
        for j, b in enumerate(idx):
            out[a * 6 + b] = float(cov3[i][j])
    out[2 * 6 + 2] = float(var_z)
    return out


class PoseBagWriter:
    """``with PoseBagWriter(path) as w: w.write(t, record)``; refuses to replace a file."""

    def __init__(self, path: str | Path, topic: str = "/signloc/pose", frame_id: str = "map") -> None:
        self.path = Path(path)
        self.topic, self.frame_id = topic, frame_id
        if self.path.exists():
            raise SignlocError("output bag exists (a bag is never overwritten)", path=self.path)
        self.ros1 = self.path.suffix == ".bag"
        self.bare_mcap = self.path.suffix == ".mcap"
        self._tmp: tempfile.TemporaryDirectory | None = None
        self.count = 0

    def __enter__(self) -> PoseBagWriter:
        from rosbags.typesys import Stores, get_typestore

        if self.ros1:
            from rosbags.rosbag1 import Writer as Writer1

            self.store = get_typestore(Stores.ROS1_NOETIC)
            self.writer: Any = Writer1(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            self.store = get_typestore(Stores.ROS2_HUMBLE)
            target = self.path
            if self.bare_mcap:  # written as a bag folder, then its .mcap moved into place
                self._tmp = tempfile.TemporaryDirectory(dir=self.path.parent, prefix=".signloc-bag-")
                target = Path(self._tmp.name) / "bag"
            self.writer = Writer2(target, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer.open()
        except OSError as exc:
            raise SignlocError(f"cannot write the bag: {exc.strerror}", path=self.path) from None
        self.conn = self.writer.add_connection(self.topic, POSE_TYPE, typestore=self.store)
        return self

    def write(self, t: float, rec: dict[str, Any]) -> None:
        """One estimate at time `t` (s): position, heading and covariance of a record."""
        T = self.store.types
        sec = int(math.floor(t))
        nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
        if self.ros1:
            header = T["std_msgs/msg/Header"](seq=self.count, stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                              frame_id=self.frame_id)
        else:
            header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                              frame_id=self.frame_id)
        h = float(rec["heading"])
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(h / 2), w=math.cos(h / 2))
        p = T["geometry_msgs/msg/Point"](x=float(rec["x"]), y=float(rec["y"]), z=float(rec["z"]))
        import numpy as np

        cov = np.array(covariance6(rec.get("covariance") or [[0.0] * 3] * 3), dtype=np.float64)
        pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](position=p, orientation=q),
                                                         covariance=cov)
        msg = T[POSE_TYPE](header=header, pose=pose)
        data = (self.store.serialize_ros1(msg, POSE_TYPE) if self.ros1
                else self.store.serialize_cdr(msg, POSE_TYPE))
        self.writer.write(self.conn, sec * 1_000_000_000 + nsec, data)
        self.count += 1

    def __exit__(self, *exc: Any) -> None:
        """Close the bag; after a failure remove it (a partial bag is never left behind)."""
        failed = exc[0] is not None
        try:
            self.writer.close()
            if self._tmp is not None and not failed:
                mcap = next((Path(self._tmp.name) / "bag").glob("*.mcap"))
                shutil.move(str(mcap), self.path)
        finally:
            if self._tmp is not None:
                self._tmp.cleanup()
            if failed and self._tmp is None:
                if self.path.is_dir():
                    shutil.rmtree(self.path, ignore_errors=True)
                else:
                    self.path.unlink(missing_ok=True)
