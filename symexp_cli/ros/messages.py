"""ROS messages without ROS: build typed ``rosbags`` messages from symexp's arrays, and write bags.

The ROS side of the interop (``ros.bags`` reads, ``ros.export`` writes, ``ros.rosbridge`` talks JSON) shares the
conventions stated here once: times are seconds ``t`` after an epoch ``epoch_ns`` (integer nanoseconds since
1970, default 0), turned into ``builtin_interfaces/Time`` (``sec``, ``nanosec``) and bag timestamps in integer
nanoseconds (``epoch_ns + round(t * 1e9)``, exact: no float holds nanoseconds since 1970); the world frame is
``map``; robot ``R1``'s odometry frame is ``R1/odom`` and its body frame ``R1/base_link``; a planar pose ``(x, y, theta)`` is the position ``(x, y, 0)`` and
the quaternion ``(0, 0, sin(theta/2), cos(theta/2))``.

``message(typestore, name, **fields)`` builds any message type the typestore knows, filling the fields not
given with ROS defaults (0, "", false, empty sequences, zero arrays, nested defaults), so callers name only
what they mean. ``BagWriter`` writes a ROS1 ``.bag``, a bare ``.mcap`` file or a rosbag2 folder (MCAP or
sqlite3 storage) with one interface; a *latched* topic (a map) is offered transient-local in rosbag2 (so
``ros2 bag play`` serves its last message to late subscribers, as map_server does) and with ``latching=1`` in
ROS1.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError

WORLD_FRAME = "map"

_NUMPY = {"bool": np.bool_, "int8": np.int8, "uint8": np.uint8, "byte": np.uint8, "char": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64,
          "uint64": np.uint64, "float32": np.float32, "float64": np.float64}


def _import():
    try:
        # lazy: optional (the ros extra)
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("ROS interop needs the 'ros' extra: pip install 'symexp[ros]'") from None
    return Stores, get_typestore


def typestore(ros1: bool = False):
    """The message definitions used for writing: ROS2 humble, or ROS1 noetic for ``.bag`` files."""
    Stores, get_typestore = _import()
    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    # lazy: optional (the ros extra)
    from rosbags.typesys import get_types_from_msg

    ts = get_typestore(Stores.ROS1_NOETIC)
    # rosbags' noetic store lacks tf2_msgs; its definition is one line (tf2_msgs/msg/TFMessage.msg).
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return ts


def _default(ts, node):
    kind, desc = node
    kind = int(kind)
    if kind == 1:  # BASE
        name = desc[0]
        if name == "string":
            return ""
        if name == "bool":
            return False
        return 0.0 if name.startswith("float") else 0
    if kind == 2:  # NAME
        return message(ts, desc)
    sub, size = desc
    if int(sub[0]) == 1 and sub[1][0] in _NUMPY:
        return np.zeros(size if kind == 3 else 0, dtype=_NUMPY[sub[1][0]])
    return [_default(ts, sub) for _ in range(size)] if kind == 3 else []


def message(ts, name: str, **fields):
    """A ``name`` message (e.g. ``"geometry_msgs/msg/Twist"``) with ``fields`` set and every other field at
    its ROS default. An unknown field name is a ``TypeError`` (a bug, not bad input)."""
    _, defs = ts.fielddefs[name]
    known = {f for f, _ in defs}
    extra = set(fields) - known
    if extra:
        raise TypeError(f"{name} has no field(s) {sorted(extra)}")
    values = {f: fields[f] if f in fields else _default(ts, node) for f, node in defs}
    return ts.types[name](**values)


def stamp(ts, t: float, epoch_ns: int = 0):
    """``builtin_interfaces/Time`` of ``t`` seconds after ``epoch_ns`` (``>= 0`` in all), nanoseconds rounded."""
    ns = int(epoch_ns) + time_ns(t)
    return message(ts, "builtin_interfaces/msg/Time", sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def header(ts, t: float, frame_id: str = WORLD_FRAME, epoch_ns: int = 0):
    return message(ts, "std_msgs/msg/Header", stamp=stamp(ts, t, epoch_ns), frame_id=frame_id)


def quaternion(ts, theta: float):
    return message(ts, "geometry_msgs/msg/Quaternion", z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def pose(ts, x: float, y: float, theta: float):
    return message(ts, "geometry_msgs/msg/Pose", position=message(ts, "geometry_msgs/msg/Point", x=float(x), y=float(y)),
                   orientation=quaternion(ts, float(theta)))


def yaw_of(q) -> float:
    """Heading (rad) of a quaternion-like object with ``x, y, z, w``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def occupancy_grid(ts, m, t: float, frame_id: str = WORLD_FRAME, epoch_ns: int = 0):
    """``nav_msgs/OccupancyGrid`` of an ``OccupancyMap``: -1/0/100, row 0 = lowest y (no flip needed)."""
    rows, cols = m.shape
    data = np.where(m.occ == 1, 100, m.occ).astype(np.int8).reshape(-1)
    info = message(ts, "nav_msgs/msg/MapMetaData", map_load_time=stamp(ts, t, epoch_ns),
                   resolution=float(m.resolution), width=cols, height=rows,
                   origin=pose(ts, m.origin[0], m.origin[1], 0.0))
    return message(ts, "nav_msgs/msg/OccupancyGrid", header=header(ts, t, frame_id, epoch_ns), info=info,
                   data=data)


def latched_qos():
    """The rosbag2 QoS a latched topic is offered with: reliable, transient-local, keep last 1 (map_server's)."""
    # lazy: optional (the ros extra)
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
    return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, never, never,
               QosLiveliness.AUTOMATIC, never, False)


class BagWriter:
    """Write messages to ``path``: ``*.bag`` (ROS1), ``*.mcap`` (one MCAP file, rosbag2 layout inside) or a
    folder (rosbag2, ``storage`` ``mcap`` or ``sqlite3``). The output appears only on ``close()`` without
    error (it is written beside ``path`` and renamed); ``path`` must not exist yet unless ``overwrite``
    (a folder is replaced only when it is a rosbag2 bag, with its ``metadata.yaml``).

    ``add(topic, msgtype, latched=False)`` once per topic, then ``write(topic, t_seconds, msg)``: the message's
    bag time is ``epoch_ns + round(t * 1e9)``.
    """

    def __init__(self, path, storage: str = "mcap", epoch_ns: int = 0, overwrite: bool = False):
        self.path = Path(path)
        self.ros1 = self.path.suffix == ".bag"
        self.bare_mcap = self.path.suffix == ".mcap"
        if storage not in ("mcap", "sqlite3"):
            raise InputError(f"storage must be mcap or sqlite3, got {storage!r}")
        self.epoch_ns = int(epoch_ns)
        if self.path.exists() and not overwrite:
            raise InputError("exists already; give a new name or --overwrite", self.path)
        if self.path.is_dir() and any(self.path.iterdir()) and not (self.path / "metadata.yaml").is_file():
            raise InputError("is a folder but not a rosbag2 bag (no metadata.yaml): not replaced", self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.ts = typestore(self.ros1)
        self._tmpdir = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        self._target = self._tmpdir / ("bag.bag" if self.ros1 else "bag")
        if self.ros1:
            # lazy: optional (the ros extra)
            from rosbags.rosbag1 import Writer

            self._writer = Writer(self._target)
        else:
            # lazy: optional (the ros extra)
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if (self.bare_mcap or storage == "mcap") else StoragePlugin.SQLITE3
            self._writer = Writer(self._target, version=9, storage_plugin=plugin)
        self._writer.open()
        self._conns: dict[str, object] = {}

    def add(self, topic: str, msgtype: str, latched: bool = False) -> None:
        if topic in self._conns:
            return
        if not latched:
            extra = {}
        elif self.ros1:
            extra = {"latching": 1}
        else:
            extra = {"offered_qos_profiles": [latched_qos()]}
        self._conns[topic] = (self._writer.add_connection(topic, msgtype, typestore=self.ts, **extra), msgtype)

    def write(self, topic: str, t: float, msg) -> None:
        conn, msgtype = self._conns[topic]
        raw = self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)
        self._writer.write(conn, self.epoch_ns + time_ns(t), raw)

    def close(self) -> None:
        try:
            self._writer.close()
            if self.ros1:
                self._target.replace(self.path)
            elif self.bare_mcap:
                (mcap,) = self._target.glob("*.mcap")
                mcap.replace(self.path)
            else:
                if self.path.is_dir():  # an earlier bag (checked in __init__), replaced under --overwrite
                    shutil.rmtree(self.path)
                self._target.replace(self.path)
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)

    def abort(self) -> None:
        try:
            self._writer.close()
        except Exception:
            pass
        shutil.rmtree(self._tmpdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
