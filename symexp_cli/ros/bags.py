"""Occupancy maps from ROS bags: ``nav_msgs/OccupancyGrid`` messages read without a ROS install.

The map of paper section II-D usually reaches a user as a SLAM run recorded in a bag. This module reads a
ROS1 bag (``.bag``), a rosbag2 folder (sqlite3 or MCAP storage) or a bare ``.mcap``/``.db3`` file through
the pure-Python ``rosbags`` library (the ``ros`` extra) and turns one OccupancyGrid message into the
ternary ``OccupancyMap`` with the semantics of ``symexp ingest MAP.yaml`` on the map that ROS1
``map_saver`` would write from that message (``maps/FORMAT.md``, "OccupancyGrid messages"):

* ``data`` is row-major from the origin, row 0 at the lowest y: exactly symexp's ``occ`` layout, so no
  flip (map_saver flips it into the image, map_server flips it back).
* Each value ``v`` is classified with map_saver's integer thresholds (ROS1 ``--free 25 --occ 65``, nav2's
  ``free_thresh 0.25 / occupied_thresh 0.65`` give the same comparisons): ``0 <= v <= free`` free,
  ``v >= occ`` occupied, anything else (-1, other negatives, ``free < v < occ``) unknown. The YAML that
  ROS1 map_saver writes beside its image (254/0/205, ``free_thresh 0.196``, ``occupied_thresh 0.65``)
  loads back to exactly these classes, with either threshold rule of ``maps.ros_yaml.load_ros_map``.
* ``info.resolution`` is a float32 in the message: it is read as the shortest decimal that round-trips in
  float32 (``0.05f`` -> 0.05, what the publisher meant and what map_saver's ``%f`` writes). The origin is
  ``info.origin.position.x/y`` (float64). Its yaw (from the quaternion) must be zero like the YAML path's
  (``ignore_yaw`` drops it); a yaw below 5e-7 rad, which map_saver writes as ``0.000000``, counts as zero.

Every problem with a bag (missing, truncated, not a bag, no such topic, a topic of another type, a grid
whose data does not fill width x height) is one ``InputError`` naming the bag.

Example::

    >>> topics = list_grid_topics("run.mcap")                      # doctest: +SKIP
    >>> m = read_grid_map("run.mcap", "/map", last=True)           # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..maps.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap

GRID_TYPE = "nav_msgs/msg/OccupancyGrid"
SAVER_FREE_VALUE, SAVER_OCCUPIED_VALUE = 25, 65   # ROS1 map_saver's --free / --occ defaults
YAW_ZERO = 5e-7                                   # below this map_saver's "%f" writes 0.000000


def _rosbags():
    try:
        # lazy: optional (the ros extra)
        from rosbags.highlevel import AnyReader

        # lazy: optional (the ros extra)
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("reading bags needs the 'ros' extra: pip install 'symexp[ros]'") from None
    return AnyReader, Stores, get_typestore


@dataclass(frozen=True)
class GridMessage:
    """One OccupancyGrid as read from a bag. ``data``: int8 ``(height, width)``, row 0 = lowest y."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float]
    yaw: float
    frame_id: str
    stamp_s: float        # header stamp, seconds
    log_time_s: float     # time the bag recorded it, seconds since the epoch


def _open(path: Path):
    AnyReader, Stores, get_typestore = _rosbags()
    if not path.exists():
        raise InputError("file not found", path)
    # rosbags picks the reader by suffix: a ROS1 bag must end in .bag, a rosbag2 file in .mcap or .db3.
    if path.is_file() and path.suffix not in (".bag", ".mcap", ".db3"):
        raise InputError("not a bag (expected a .bag, .mcap or .db3 file or a rosbag2 folder)", path)
    reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
    try:
        reader.open()
    except Exception as exc:  # rosbags raises many kinds for damaged files (ReaderError, struct, KeyError, ...)
        raise InputError(f"cannot read bag: {_reason(exc)}", path) from None
    return reader


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def list_grid_topics(path) -> list[dict]:
    """The OccupancyGrid topics of a bag: ``[{"topic", "type", "count"}]`` sorted by topic."""
    path = Path(path)
    reader = _open(path)
    try:
        counts: dict[str, int] = {}
        for c in reader.connections:
            if c.msgtype == GRID_TYPE:
                counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
    finally:
        reader.close()
    return [{"topic": t, "type": GRID_TYPE, "count": n} for t, n in sorted(counts.items())]


def read_grid_message(path, topic: str, time_s: float | None = None, last: bool = False) -> GridMessage:
    """One OccupancyGrid message of ``topic``.

    Which one: ``last`` -> the last recorded; ``time_s`` -> the last one recorded at or before ``time_s``
    seconds after the bag's first message (any topic); neither -> the topic must hold exactly one message.
    """
    path = Path(path)
    if last and time_s is not None:
        raise InputError("give --time or --last, not both", path)
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            grids = sorted({c.topic for c in reader.connections if c.msgtype == GRID_TYPE})
            hint = f"OccupancyGrid topics: {', '.join(grids)}" if grids else "the bag has no OccupancyGrid topic"
            raise InputError(f"no topic {topic!r} ({hint})", path)
        wrong = [c.msgtype for c in conns if c.msgtype != GRID_TYPE]
        if wrong:
            raise InputError(f"topic {topic!r} has type {wrong[0]}, expected {GRID_TYPE}", path)
        try:
            stamps = [ts for _, ts, _ in reader.messages(connections=conns)]
        except Exception as exc:
            raise InputError(f"cannot read bag: {_reason(exc)}", path) from None
        if not stamps:
            raise InputError(f"topic {topic!r} has no messages", path)
        if last:
            chosen = max(stamps)
        elif time_s is not None:
            start = reader.start_time
            limit = start + int(round(float(time_s) * 1e9))
            before = [ts for ts in stamps if ts <= limit]
            if not before:
                first = (min(stamps) - start) / 1e9
                raise InputError(f"no message on {topic!r} at or before --time {time_s:g} s "
                                 f"(the first is at {first:g} s)", path)
            chosen = max(before)
        else:
            if len(stamps) != 1:
                raise InputError(f"{len(stamps)} messages on {topic!r}: choose one with --time T or --last", path)
            chosen = stamps[0]
        try:
            for conn, ts, raw in reader.messages(connections=conns, start=chosen, stop=chosen + 1):
                msg = reader.deserialize(raw, conn.msgtype)
                break
            else:  # pragma: no cover - the stamp was just read
                raise InputError(f"message at {chosen} ns vanished", path)
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"cannot decode the {topic!r} message: {_reason(exc)}", path) from None
    finally:
        reader.close()
    return _grid_message(msg, ts, path)


def _grid_message(msg, log_time_ns: int, path) -> GridMessage:
    info = msg.info
    width, height = int(info.width), int(info.height)
    data = np.asarray(msg.data).astype(np.int8, copy=False).reshape(-1)
    if width < 1 or height < 1:
        raise InputError(f"OccupancyGrid is empty ({width} x {height})", path)
    if data.size != width * height:
        raise InputError(f"OccupancyGrid data has {data.size} values, width x height = {width} x {height} "
                         f"needs {width * height}", path)
    q = info.origin.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    stamp = msg.header.stamp
    return GridMessage(
        data=data.reshape(height, width),
        resolution=message_resolution(info.resolution),
        origin=(float(info.origin.position.x), float(info.origin.position.y)),
        yaw=yaw,
        frame_id=str(msg.header.frame_id),
        stamp_s=int(stamp.sec) + int(stamp.nanosec) * 1e-9,
        log_time_s=log_time_ns * 1e-9,
    )


def message_resolution(value) -> float:
    """The resolution a float32 ``info.resolution`` means: its shortest float32 round-trip decimal
    (``message_resolution(np.float32(0.05)) == 0.05``)."""
    return float(np.format_float_positional(np.float32(value), unique=True, trim="-"))


def classify_grid(data: np.ndarray, free: int = SAVER_FREE_VALUE, occupied: int = SAVER_OCCUPIED_VALUE) -> np.ndarray:
    """symexp's classes (int8 -1/0/1) from OccupancyGrid values, with map_saver's comparisons.

    ``0 <= v <= free`` -> free, ``v >= occupied`` -> occupied, else unknown (ROS1 map_saver writes 254, 0,
    205 for these, which map_server loads back as free, occupied, unknown).

    >>> classify_grid(np.array([[-1, 0, 25, 26, 64, 65, 100]])).tolist()
    [[-1, 0, 0, -1, -1, 1, 1]]
    """
    if not 0 <= free < occupied <= 100:
        raise InputError(f"thresholds must satisfy 0 <= free < occupied <= 100, got free {free}, occupied {occupied}")
    v = np.asarray(data).astype(np.int16)
    out = np.full(v.shape, UNKNOWN, dtype=np.int8)
    out[(v >= 0) & (v <= free)] = FREE
    out[v >= occupied] = OCCUPIED
    return out


def grid_to_map(grid: GridMessage, *, free: int = SAVER_FREE_VALUE, occupied: int = SAVER_OCCUPIED_VALUE,
                ignore_yaw: bool = False, path=None) -> OccupancyMap:
    """The ``OccupancyMap`` of a grid message; a non-zero origin yaw is refused unless ``ignore_yaw``."""
    if abs(grid.yaw) >= YAW_ZERO and not ignore_yaw:
        raise InputError(f"origin yaw {grid.yaw:g} rad is not supported: symexp works in an axis-aligned map "
                         "frame; pass --ignore-yaw to use the map in its own frame", path, "origin")
    return OccupancyMap(classify_grid(grid.data, free, occupied), grid.resolution, grid.origin)


def read_grid_map(path, topic: str = "/map", *, time_s: float | None = None, last: bool = False,
                  free: int = SAVER_FREE_VALUE, occupied: int = SAVER_OCCUPIED_VALUE,
                  ignore_yaw: bool = False) -> OccupancyMap:
    """``read_grid_message`` then ``grid_to_map``: the map a bag's OccupancyGrid means."""
    grid = read_grid_message(path, topic, time_s=time_s, last=last)
    return grid_to_map(grid, free=free, occupied=occupied, ignore_yaw=ignore_yaw, path=path)


def is_bag(path) -> bool:
    """True for what ``ingest`` reads as a bag: a ``.bag``/``.mcap``/``.db3`` file or a rosbag2 folder."""
    path = Path(path)
    return path.suffix.lower() in (".bag", ".mcap", ".db3") or (path.is_dir() and (path / "metadata.yaml").exists())
