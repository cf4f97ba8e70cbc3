"""An exploration episode (paper section IV's runs) as a ROS bag, to replay in Foxglove or rviz.

``export_episode(episode_dir, out)`` reads an episode folder written by ``sim.episode.run_episode`` (or by
``symexp run --rosbridge``) and writes a bag: a bare ``.mcap`` file, a ROS1 ``.bag``, or a rosbag2 folder
(MCAP or sqlite3 storage). Bag time is the episode's simulated time (t = 0 is the first sampling instant)
and every header stamp equals it. The topics (README, "ROS interop"):

===================  ==============================  ===========================================================
topic                type                            contents
===================  ==============================  ===========================================================
``/map``             nav_msgs/OccupancyGrid          the merged map at every decision (``decisions/NNNN/map.npz``,
                                                     or ``rounds/NNN/map.npz``) and ``final_map.yaml`` at the end
``/tf``              tf2_msgs/TFMessage              ``map`` -> ``<id>/base_link`` for every robot, every sample
``/<id>/odom``       nav_msgs/Odometry               the pose, and the body-frame velocity applied from it on
``/<id>/cmd_vel``    geometry_msgs/Twist             the input applied from that sample on (see below)
``/targets``         visualization_msgs/MarkerArray  at every decision, every robot's latest chosen T, S and F
                                                     boxes (line strips, ``ns`` = ``<id>/T`` ...; a
                                                     DELETEALL first; a decision may choose for some robots)
``/<id>/scan``       sensor_msgs/LaserScan           the robot's lidar re-cast on the true map at every sample
                                                     (``sim.sensing.cast_rays``, noise-free, ``inf`` = no return)
===================  ==============================  ===========================================================

Inputs: a unicycle's Twist is its recorded ``(v, omega)`` (``linear.x``, ``angular.z``). ``trajectory.csv``
keeps only an omni robot's speed, so its Twist is derived from consecutive poses, ``(p_{k+1} - p_k) / tau``
rotated into the body frame: the velocity actually achieved (disturbance and contact stops included), not
the command. The last sample of each robot has the zero Twist.

Per-decision artefacts: ``decisions/NNNN/`` (``decision.json`` with ``t`` and ``chosen`` {id: {rank, target,
T, S, F}}, ``map.npz``) is preferred; the older ``rounds/NNN/`` layout takes the round's start time from the
``"type": "round"`` events of ``events.jsonl``, the choice from ``round.json`` and the boxes from
``targets.json`` (the entry of the chosen rank). A planner that writes neither (the baselines) gives only
the final map.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fileio import read_json
from ..maps.map_files import load_map
from ..maps.occupancy import OccupancyMap
from ..sim.sensing import cast_rays, solid_cells
from .messages import BagWriter, header, message, occupancy_grid, pose, quaternion

GRID, TF, ODOM, TWIST = "nav_msgs/msg/OccupancyGrid", "tf2_msgs/msg/TFMessage", "nav_msgs/msg/Odometry", \
    "geometry_msgs/msg/Twist"
MARKERS, SCAN = "visualization_msgs/msg/MarkerArray", "sensor_msgs/msg/LaserScan"
BOX_COLOURS = {"T": (0.1, 0.7, 0.1), "S": (0.1, 0.3, 0.9), "F": (0.9, 0.5, 0.1)}


@dataclass
class Decision:
    """One planning decision: when, the merged map then, and per robot the chosen boxes."""

    index: int
    t: float
    map: OccupancyMap | None
    chosen: dict = field(default_factory=dict)   # id -> {"rank", "target", "T", "S", "F"}


@dataclass
class Episode:
    """What the bag is made of (``read_episode``)."""

    path: Path
    inputs: dict
    ids: list[str]
    tau: float
    samples: dict            # id -> float array (K, 6): t, x, y, theta, v, omega
    decisions: list[Decision]
    final_map: OccupancyMap | None


def body_frame(rid: str) -> str:
    return f"{rid}/base_link"


def read_episode(episode_dir) -> Episode:
    """Read an episode folder (``episode.json``, ``trajectory.csv``, ``events.jsonl``, decisions/rounds)."""
    folder = Path(episode_dir)
    if not folder.is_dir():
        raise InputError("not an episode folder", folder)
    if not (folder / "episode.json").is_file():
        raise InputError("no episode.json (not an episode folder, or the episode did not finish)", folder)
    doc = read_json(folder / "episode.json")
    inputs = doc.get("inputs")
    if not isinstance(inputs, dict) or "team" not in inputs:
        raise InputError("missing inputs.team", folder / "episode.json")
    robots = inputs["team"].get("robots") or {}
    tau = float(inputs.get("sampling_time_s") or 1.0)
    samples: dict[str, list] = {}
    traj = folder / "trajectory.csv"
    try:
        with traj.open(newline="") as fh:
            for n, row in enumerate(csv.DictReader(fh), start=2):
                try:
                    values = [float(row[k]) for k in ("t", "x", "y", "theta", "v", "omega")]
                except (KeyError, TypeError, ValueError):
                    raise InputError(f"line {n}: expected t,robot,x,y,theta,v,omega numbers", traj) from None
                samples.setdefault(row["robot"], []).append(values)
    except FileNotFoundError:
        raise InputError("file not found", traj) from None
    ids = [i for i in robots] or sorted(samples)
    ids = [i for i in ids if i in samples]
    arrays = {i: np.array(samples[i], dtype=float) for i in ids}
    final = folder / "final_map.yaml"
    final_map = load_map(final) if final.is_file() else None
    return Episode(folder, inputs, ids, tau, arrays, _decisions(folder), final_map)


def _decisions(folder: Path) -> list[Decision]:
    out = []
    if (folder / "decisions").is_dir():
        for d in sorted(p for p in (folder / "decisions").iterdir() if p.is_dir()):
            doc = read_json(d / "decision.json")
            try:
                t = float(doc["t"])
                index = int(doc.get("decision", len(out)))
            except (KeyError, TypeError, ValueError):
                raise InputError("expected decision and t", d / "decision.json") from None
            m = load_map(d / "map.npz") if (d / "map.npz").is_file() else None
            out.append(Decision(index, t, m, dict(doc.get("chosen") or {})))
        return out
    if not (folder / "rounds").is_dir():
        return out
    starts = {}
    events = folder / "events.jsonl"
    if events.is_file():
        for n, line in enumerate(events.read_text(encoding="utf-8").splitlines(), start=1):
            if not line.strip():
                continue
            try:
                ev = json.loads(line)
            except json.JSONDecodeError:
                raise InputError(f"line {n}: invalid JSON", events) from None
            if ev.get("type") == "round" and "round" in ev:
                starts.setdefault(int(ev["round"]), float(ev["t"]))
    for d in sorted(p for p in (folder / "rounds").iterdir() if p.is_dir() and (p / "round.json").is_file()):
        doc = read_json(d / "round.json")
        index = int(doc.get("round", int(d.name) if d.name.isdigit() else len(out) + 1))
        if index not in starts:
            raise InputError(f"no 'round' event for round {index} in events.jsonl", d / "round.json")
        targets = read_json(d / "targets.json").get("robots", {}) if (d / "targets.json").is_file() else {}
        chosen = {}
        for rid, c in (doc.get("chosen") or {}).items():
            entry = dict(c or {})
            ranked = [x for x in targets.get(rid, []) if x.get("rank") == entry.get("rank")]
            if ranked:
                entry.update({k: ranked[0][k] for k in ("T", "S", "F") if k in ranked[0]})
            chosen[rid] = entry
        m = load_map(d / "map.npz") if (d / "map.npz").is_file() else None
        out.append(Decision(index, starts[index], m, chosen))
    return out


def _world(ep: Episode, world_path=None):
    """The true map for the lidar, or ``None`` with the reason when it cannot be found."""
    world = ep.inputs.get("world") or {}
    candidates = [Path(world_path)] if world_path else []
    if not world_path and world.get("path"):
        p = Path(world["path"])
        candidates = [p] if p.is_absolute() else [p, ep.path / p, ep.path.parent / p]
    for p in candidates:
        if p.is_file():
            m = load_map(p)
            if world.get("digest") and m.digest != world["digest"]:
                raise InputError(f"digest {m.digest[:12]}... differs from the episode's true map "
                                 f"{world['digest'][:12]}...", p)
            return m, None
    if world_path:
        raise InputError("file not found", world_path)
    return None, f"true map {world.get('path')!r} not found (give --world)"


def _box_marker(ts, rid: str, kind: str, k: int, box, t: float):
    (x0, y0), (x1, y1) = box
    pts = [message(ts, "geometry_msgs/msg/Point", x=float(x), y=float(y))
           for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))]
    r, g, b = BOX_COLOURS[kind]
    return message(ts, "visualization_msgs/msg/Marker", header=header(ts, t), ns=f"{rid}/{kind}", id=k,
                   type=4, action=0, pose=pose(ts, 0.0, 0.0, 0.0),
                   scale=message(ts, "geometry_msgs/msg/Vector3", x=0.02),
                   color=message(ts, "std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=1.0), points=pts)


def _target_boxes(chosen: dict):
    for rid, c in chosen.items():
        for kind in ("T", "S", "F"):
            box = c.get(kind)
            if box is None and kind == "T" and c.get("target"):
                x0, x1, y0, y1 = c["target"]
                box = [[x0, y0], [x1, y1]]
            if box is not None:
                yield rid, kind, box


def body_twists(ep: Episode, rid: str) -> np.ndarray:
    """``(K, 3)``: per sample the Twist ``(linear.x, linear.y, angular.z)`` in the body frame (module doc)."""
    s = ep.samples[rid]
    model = ((ep.inputs["team"].get("robots") or {}).get(rid) or {}).get("model", "unicycle")
    out = np.zeros((len(s), 3))
    if model == "omni":
        d = np.diff(s[:, 1:3], axis=0) / ep.tau
        c, sn = np.cos(s[:-1, 3]), np.sin(s[:-1, 3])
        out[:-1, 0] = c * d[:, 0] + sn * d[:, 1]
        out[:-1, 1] = -sn * d[:, 0] + c * d[:, 1]
    else:
        out[:, 0] = s[:, 4]
        out[:, 2] = s[:, 5]
        out[-1] = 0.0
    return out


def export_episode(episode_dir, out, *, storage: str = "mcap", world_path=None, scans: bool = True) -> dict:
    """Write the bag of an episode; returns ``{"topics": {topic: count}, "duration_s", "scan"}``."""

    ep = read_episode(episode_dir)
    world, why = _world(ep, world_path) if scans else (None, "disabled")
    obstacle = solid_cells(world.occ) if world is not None else None
    robots = ep.inputs["team"].get("robots") or {}
    counts: dict[str, int] = {}
    with BagWriter(out, storage=storage) as bag:
        ts = bag.ts

        def put(topic, msgtype, t, msg):
            bag.add(topic, msgtype)
            bag.write(topic, t, msg)
            counts[topic] = counts.get(topic, 0) + 1

        events = []  # (t, order, fn) so messages go in time order
        current: dict = {}  # robot -> its latest choice: a decision may choose for some robots only
        for dec in ep.decisions:
            if dec.map is not None:
                events.append((dec.t, 0, lambda d=dec: put("/map", GRID, d.t, occupancy_grid(ts, d.map, d.t))))
            current.update(dec.chosen)
            markers = [message(ts, "visualization_msgs/msg/Marker", header=header(ts, dec.t), action=3)]
            for rid, kind, box in _target_boxes(current):
                k = 3 * ep.ids.index(rid) + "TSF".index(kind) if rid in ep.ids else len(markers)
                markers.append(_box_marker(ts, rid, kind, k, box, dec.t))
            events.append((dec.t, 1, lambda d=dec, mk=markers: put("/targets", MARKERS, d.t,
                                                                   message(ts, MARKERS, markers=mk))))
        end = max((float(s[-1, 0]) for s in ep.samples.values()), default=0.0)
        if ep.final_map is not None:
            events.append((end, 9, lambda: put("/map", GRID, end, occupancy_grid(ts, ep.final_map, end))))
        times = sorted({float(t) for s in ep.samples.values() for t in s[:, 0]})
        twists = {rid: body_twists(ep, rid) for rid in ep.ids}
        for t in times:
            events.append((t, 2, lambda t=t: _sample(put, ts, ep, t, twists, world, obstacle, robots, cast_rays)))
        for _, _, fn in sorted(events, key=lambda e: (e[0], e[1])):
            fn()
    return {"topics": counts, "duration_s": end, "scan": why or "re-cast on the true map"}


def _sample(put, ts, ep, t, twists, world, obstacle, robots, cast_rays):
    transforms = []
    for rid in ep.ids:
        s = ep.samples[rid]
        rows = np.nonzero(s[:, 0] == t)[0]
        if not len(rows):
            continue
        k = int(rows[0])
        _, x, y, th = s[k, :4]
        vx, vy, wz = twists[rid][k]
        transforms.append(message(
            ts, "geometry_msgs/msg/TransformStamped", header=header(ts, t), child_frame_id=body_frame(rid),
            transform=message(ts, "geometry_msgs/msg/Transform",
                              translation=message(ts, "geometry_msgs/msg/Vector3", x=x, y=y),
                              rotation=quaternion(ts, th))))
        twist = message(ts, TWIST, linear=message(ts, "geometry_msgs/msg/Vector3", x=vx, y=vy),
                        angular=message(ts, "geometry_msgs/msg/Vector3", z=wz))
        odom = message(ts, ODOM, header=header(ts, t), child_frame_id=body_frame(rid),
                       pose=message(ts, "geometry_msgs/msg/PoseWithCovariance", pose=pose(ts, x, y, th)),
                       twist=message(ts, "geometry_msgs/msg/TwistWithCovariance", twist=twist))
        put(f"/{rid}/odom", ODOM, t, odom)
        put(f"/{rid}/cmd_vel", TWIST, t, twist)
        sensor = (robots.get(rid) or {}).get("sensor")
        if world is not None and sensor:
            beams, rng = int(sensor.get("beams", 360)), float(sensor.get("range", 8.0))
            ranges = cast_rays(world.occ, world.resolution, world.origin, (x, y, th), beams, rng, obstacle=obstacle)
            inc = 2.0 * math.pi / beams
            put(f"/{rid}/scan", SCAN, t, message(
                ts, SCAN, header=header(ts, t, body_frame(rid)), angle_min=0.0, angle_max=inc * (beams - 1),
                angle_increment=inc, scan_time=float(ep.tau), range_min=0.0, range_max=rng,
                ranges=ranges.astype(np.float32)))
    if transforms:
        put("/tf", TF, t, message(ts, TF, transforms=transforms))
