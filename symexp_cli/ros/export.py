"""An exploration episode (paper section IV's runs) as a ROS bag, to replay in Foxglove or rviz.

``export_episode(episode_dir, out)`` reads an episode folder written by ``sim.episode.run_episode`` (or by
``symexp run --rosbridge``) and writes a bag: a bare ``.mcap`` file, a ROS1 ``.bag``, or a rosbag2 folder
(MCAP or sqlite3 storage). Every stamp is ``start_time + t`` (``t`` the episode's simulated time, 0 at the
first sampling instant); ``start_time`` defaults to the episode's wall-clock start (episode.json
``timing.started_unix_s``; for older episodes the file's modification time less ``timing.wall_s``), and
``/clock`` carries it, so ``ros2 bag play --clock`` / rviz with ``use_sim_time`` replay it. The topics
(README, "ROS interop"), frames as explore_lite/nav2 expect (``map`` -> ``<id>/odom`` -> ``<id>/base_link``):

========================  ==============================  =================================================
topic                     type                            contents
========================  ==============================  =================================================
``/map`` (latched)        nav_msgs/OccupancyGrid          the team's merged map (``map_history.npz``): at
                                                          most every ``map_period`` s while it changes, and
                                                          at the end; older episodes: ``final_map`` only
``/planner/map``          nav_msgs/OccupancyGrid          what the planner planned on at each decision
                                                          (``decisions/NNNN/map.npz``: exhausted unknown
                                                          cells marked occupied, coarsened), when it changed
``/frontiers``            visualization_msgs/MarkerArray  the frontier cells of each ``/map`` message
``/targets``              visualization_msgs/MarkerArray  at every decision, each robot's latest chosen T, S
                                                          and F boxes (``ns`` ``<id>/T`` ...)
``/tubes``                visualization_msgs/MarkerArray  at every decision, each robot's plan tube from
                                                          ``joint.npz``: per step the box of its hulls
``/clock``                rosgraph_msgs/Clock             every sampling instant
``/tf_static`` (latched)  tf2_msgs/TFMessage              ``map`` -> ``<id>/odom`` (the identity: the
                                                          simulator's odometry does not drift)
``/tf``                   tf2_msgs/TFMessage              ``<id>/odom`` -> ``<id>/base_link``, every sample
``/<id>/odom``            nav_msgs/Odometry               the pose, with the achieved velocity as its twist
``/<id>/cmd_vel``         geometry_msgs/Twist             the command applied from that sample on
``/<id>/achieved_vel``    geometry_msgs/TwistStamped      the velocity achieved over that period
``/<id>/scan``            sensor_msgs/LaserScan           the robot's lidar re-cast on the true map at every
                                                          sample (``sim.sensing.cast_rays``, noise-free),
                                                          its beams ending at the people (``person_ranges``)
``/people``               visualization_msgs/MarkerArray  with ``people.csv``: every person at every sample,
                                                          a cylinder of its radius, 1.7 m high (``ns`` its id)
========================  ==============================  =================================================

Every MarkerArray starts with a DELETEALL marker, so a player shows only the latest set. Colours are the
pictures' (``viz.pictures``): each robot's own, the windows as in the paper's Fig. 1.

Velocities are in the body frame at the sample. The command is a unicycle's recorded ``(v, omega)``, and
an omni robot's ``vx, vy`` of ``trajectory.csv`` (the commanded map-frame velocity) rotated into it; episodes
without those columns (older ones, ``run --rosbridge``) give no ``cmd_vel`` for an omni robot. The achieved
velocity is ``(p_{k+1} - p_k) / tau`` rotated into the body frame at ``k`` (disturbance and contact stops
included) and the heading change over ``tau``; the last sample has the zero twist on both topics.

Per-decision artefacts: ``decisions/NNNN/`` (``decision.json`` with ``t`` and ``chosen`` {id: {rank, target,
T, S, F}}, ``map.npz``, ``joint.npz``) is preferred; the older ``rounds/NNN/`` layout takes the round's start
time from the ``"type": "round"`` events of ``events.jsonl``, the choice from ``round.json`` and the boxes
from ``targets.json`` (the entry of the chosen rank). The baselines write neither.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fileio import read_json
from ..formats.plan_file import FORMAT as PLANS_FORMAT
from ..formats.plan_file import load_plans
from ..maps.frontiers import frontier_cells
from ..maps.map_files import load_map
from ..maps.map_history import MapHistory, history_of
from ..maps.occupancy import OccupancyMap
from ..sim.sensing import cast_rays, person_ranges, solid_cells
from ..viz.animation import read_people
from ..viz.pictures import FRONTIER_COLOUR, WINDOW_COLOURS, robot_colour
from .markers import CUBE_LIST, DELETEALL, LINE_LIST, MARKER, MARKERS, box_segments, marker, people_markers, point
from .messages import BagWriter, header, message, occupancy_grid, pose, quaternion

GRID, TF, ODOM, TWIST = "nav_msgs/msg/OccupancyGrid", "tf2_msgs/msg/TFMessage", "nav_msgs/msg/Odometry", \
    "geometry_msgs/msg/Twist"
TWIST_STAMPED, CLOCK = "geometry_msgs/msg/TwistStamped", "rosgraph_msgs/msg/Clock"
SCAN = "sensor_msgs/msg/LaserScan"
MAP_PERIOD_S = 5.0  # gmapping's map_update_interval: a merged map at most this often while it changes


@dataclass
class Decision:
    """One planning decision: when, the planner's working map then, its choice per robot, its plans."""

    index: int
    t: float
    map: OccupancyMap | None
    chosen: dict = field(default_factory=dict)   # id -> {"rank", "target", "T", "S", "F"}
    plans: Path | None = None                     # joint.npz (symexp-joint/2) when present


@dataclass
class Episode:
    """What the bag is made of (``read_episode``)."""

    path: Path
    inputs: dict
    ids: list[str]
    tau: float
    samples: dict            # id -> float array (K, 8): t, x, y, theta, v, omega, vx, vy (NaN: not recorded)
    decisions: list[Decision]
    final_map: OccupancyMap | None
    history: MapHistory | None
    started_unix_s: float
    people: dict = field(default_factory=dict)   # id -> (t (K,), xy (K, 2)), from people.csv
    people_radii: dict = field(default_factory=dict)


def odom_frame(rid: str) -> str:
    return f"{rid}/odom"


def body_frame(rid: str) -> str:
    return f"{rid}/base_link"


def read_episode(episode_dir) -> Episode:
    """Read an episode folder (``episode.json``, ``trajectory.csv``, ``events.jsonl``, decisions/rounds,
    ``map_history.npz``)."""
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
                    values += [float(row[k]) if row.get(k) not in (None, "") else math.nan for k in ("vx", "vy")]
                except (KeyError, TypeError, ValueError):
                    raise InputError(f"line {n}: expected t,robot,x,y,theta,v,omega[,vx,vy] numbers", traj) from None
                samples.setdefault(row["robot"], []).append(values)
    except FileNotFoundError:
        raise InputError("file not found", traj) from None
    ids = [i for i in robots] or sorted(samples)
    ids = [i for i in ids if i in samples]
    arrays = {i: np.array(samples[i], dtype=float) for i in ids}
    final = folder / "final_map.yaml"
    final_map = load_map(final) if final.is_file() else None
    radii = {str(p.get("id")): float(p.get("radius", 0.25))
             for p in ((inputs.get("people") or {}).get("contents") or []) if isinstance(p, dict)}
    return Episode(folder, inputs, ids, tau, arrays, _decisions(folder), final_map, history_of(folder),
                   _started(doc, folder / "episode.json"), read_people(folder), radii)


def _started(doc: dict, path: Path) -> float:
    """The episode's wall-clock start (module docstring)."""
    timing = doc.get("timing") or {}
    started = timing.get("started_unix_s")
    if isinstance(started, (int, float)) and not isinstance(started, bool) and math.isfinite(started):
        return float(started)
    wall = timing.get("wall_s")
    wall = float(wall) if isinstance(wall, (int, float)) and math.isfinite(wall) else 0.0
    return max(0.0, path.stat().st_mtime - wall)


def parse_start_time(text: str) -> float:
    """``--start-time``: seconds since 1970 (``1700000000.5``) or an ISO 8601 time (``2026-01-31T12:00:00Z``;
    without a zone it is UTC). ``InputError`` otherwise."""
    try:
        value = float(text)
    except ValueError:
        try:
            when = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
        except ValueError:
            raise InputError(f"expected seconds since 1970 or an ISO 8601 time, got {text!r}",
                             key="--start-time") from None
        value = (when if when.tzinfo else when.replace(tzinfo=timezone.utc)).timestamp()
    if not (math.isfinite(value) and 0 <= value < 2 ** 32):
        raise InputError(f"must be between 1970 and 2106, got {text!r}", key="--start-time")
    return value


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
            plans = d / "joint.npz" if (d / "joint.npz").is_file() else None
            out.append(Decision(index, t, m, dict(doc.get("chosen") or {}), plans))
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


# ------------------------------------------------------------------------------------------- velocities
def _rotate_into_body(vx, vy, theta) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(theta), np.sin(theta)
    return c * vx + s * vy, -s * vx + c * vy


def commanded_twists(ep: Episode, rid: str) -> np.ndarray | None:
    """``(K, 3)``: per sample the command ``(linear.x, linear.y, angular.z)`` in the body frame, or None when
    the episode did not record an omni robot's command (module docstring)."""
    s = ep.samples[rid]
    out = np.zeros((len(s), 3))
    if _model(ep, rid) != "omni":
        out[:, 0], out[:, 2] = s[:, 4], s[:, 5]
    elif np.all(np.isfinite(s[:, 6:8])):
        out[:, 0], out[:, 1] = _rotate_into_body(s[:, 6], s[:, 7], s[:, 3])
    else:
        return None
    return out


def achieved_twists(ep: Episode, rid: str) -> np.ndarray:
    """``(K, 3)``: per sample the velocity achieved over the next period, body frame (module docstring)."""
    s = ep.samples[rid]
    out = np.zeros((len(s), 3))
    d = np.diff(s[:, 1:3], axis=0) / ep.tau
    out[:-1, 0], out[:-1, 1] = _rotate_into_body(d[:, 0], d[:, 1], s[:-1, 3])
    out[:-1, 2] = np.angle(np.exp(1j * np.diff(s[:, 3]))) / ep.tau
    return out


def _model(ep: Episode, rid: str) -> str:
    return ((ep.inputs["team"].get("robots") or {}).get(rid) or {}).get("model", "unicycle")


# --------------------------------------------------------------------------------------------- markers
def _window_boxes(chosen: dict):
    """``(rid, window, [xmin, xmax, ymin, ymax])`` of every chosen T, S, F box (a round's bare target as T)."""
    for rid, c in chosen.items():
        for kind in ("T", "S", "F"):
            box = c.get(kind)
            if box is None and kind == "T" and c.get("target"):
                yield rid, kind, [float(v) for v in c["target"]]
            elif box is not None:
                (x0, y0), (x1, y1) = box
                yield rid, kind, [x0, x1, y0, y1]


def tube_boxes(plans_path: Path) -> dict:
    """``{id: (K + 1, 4)}``: per plan step ``k = 0..K`` the box (xmin, xmax, ymin, ymax) of every hull a
    robot's rows may use then (``formats.plan_file``); robots of other joint formats give nothing."""
    with np.load(plans_path, allow_pickle=False) as data:
        if str(data["format"]) != PLANS_FORMAT:
            return {}
    plans = load_plans(plans_path)
    out = {}
    for rid in plans.ids:
        t = plans.table(rid)
        if not len(t.k):
            continue
        steps = np.arange(int(t.k.max()) + 1)
        lo = np.full((len(steps), 2), np.inf)
        hi = np.full((len(steps), 2), -np.inf)
        np.minimum.at(lo, t.k, t.hull[:, [0, 2]])
        np.maximum.at(hi, t.k, t.hull[:, [1, 3]])
        out[rid] = np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1)
    return out


# ---------------------------------------------------------------------------------------------- export
def map_steps(ep: Episode, map_period: float) -> list[int]:
    """The sampling instants at which ``/map`` is published: the first, then the first change at least
    ``map_period`` seconds after the last one published, and the last instant."""
    if ep.history is None:
        return []
    end = int(round(max((float(s[-1, 0]) for s in ep.samples.values()), default=0.0) / ep.tau))
    every = max(1, int(round(map_period / ep.tau)))
    out: list[int] = []
    for k in ep.history.change_steps():
        if not out or k - out[-1] >= every:
            out.append(int(k))
    if not out or out[-1] != end:
        out.append(end)
    return out


def export_episode(episode_dir, out, *, storage: str = "mcap", world_path=None, scans: bool = True,
                   start_time: float | None = None, map_period: float = MAP_PERIOD_S,
                   overwrite: bool = False) -> dict:
    """Write the bag of an episode (module docstring); returns ``{"topics": {topic: count}, "duration_s",
    "start_time", "scan", "notes"}``."""

    ep = read_episode(episode_dir)
    world, why = _world(ep, world_path) if scans else (None, "disabled")
    start = ep.started_unix_s if start_time is None else float(start_time)
    epoch_ns = int(round(start * 1e6)) * 1000  # microseconds: exact in a float for times since 1970
    notes = [] if ep.history is not None else ["no map_history.npz (an older episode): /map is the final map only"]
    counts: dict[str, int] = {}
    with BagWriter(out, storage=storage, epoch_ns=epoch_ns, overwrite=overwrite) as bag:
        ts = bag.ts

        def put(topic, msgtype, t, msg, latched=False):
            bag.add(topic, msgtype, latched)
            bag.write(topic, t, msg)
            counts[topic] = counts.get(topic, 0) + 1

        def hdr(t, frame="map"):
            return header(ts, t, frame, epoch_ns)

        events = []  # (t, order, fn): messages go out in time order
        end = max((float(s[-1, 0]) for s in ep.samples.values()), default=0.0)
        events.append((0.0, 0, lambda: put("/tf_static", TF, 0.0, message(ts, TF, transforms=[
            _transform(ts, hdr(0.0), odom_frame(rid), 0.0, 0.0, 0.0) for rid in ep.ids]), latched=True)))
        for k, t, m in _merged_maps(ep, map_period):
            events.append((t, 1, lambda t=t, m=m: _put_map(put, ts, hdr, epoch_ns, t, m)))
        _decision_events(events, put, ts, hdr, ep, epoch_ns)
        twists = {rid: (commanded_twists(ep, rid), achieved_twists(ep, rid)) for rid in ep.ids}
        notes += [f"/{rid}/cmd_vel left out: the episode did not record {rid}'s omni command"
                  for rid, (cmd, _) in twists.items() if cmd is None]
        obstacle = solid_cells(world.occ) if world is not None else None
        for t in sorted({float(t) for s in ep.samples.values() for t in s[:, 0]}):
            events.append((t, 5, lambda t=t: _sample(put, ts, hdr, ep, t, twists, world, obstacle)))
        for _, _, fn in sorted(events, key=lambda e: (e[0], e[1])):
            fn()
    return {"topics": counts, "duration_s": end, "start_time": start, "scan": why or "re-cast on the true map",
            "notes": notes}


def _merged_maps(ep: Episode, map_period: float):
    """``(k, t, OccupancyMap)`` of every ``/map`` message."""
    if ep.history is None:
        if ep.final_map is not None:
            end = max((float(s[-1, 0]) for s in ep.samples.values()), default=0.0)
            yield int(round(end / ep.tau)), end, ep.final_map
        return
    for k, occ in ep.history.maps_at(map_steps(ep, map_period)):
        yield k, k * ep.tau, ep.history.occupancy_map(occ)


def _put_map(put, ts, hdr, epoch_ns, t, m: OccupancyMap) -> None:
    put("/map", GRID, t, occupancy_grid(ts, m, t, epoch_ns=epoch_ns), latched=True)
    rows, cols = np.nonzero(frontier_cells(np.asarray(m.occ)))
    xs, ys = m.cell_center(rows, cols)
    h = hdr(t)
    cubes = marker(ts, h, "frontiers", 0, CUBE_LIST, FRONTIER_COLOUR, float(m.resolution),
                    [point(ts, x, y) for x, y in zip(np.atleast_1d(xs), np.atleast_1d(ys))])
    put("/frontiers", MARKERS, t, message(ts, MARKERS, markers=[message(ts, MARKER, header=h, action=DELETEALL),
                                                                cubes]))


def _decision_events(events, put, ts, hdr, ep: Episode, epoch_ns) -> None:
    """The ``/planner/map``, ``/targets`` and ``/tubes`` messages of every decision."""
    current: dict = {}  # robot -> its latest choice: a decision may choose for some robots only
    last_digest = None
    for dec in ep.decisions:
        t = dec.t
        if dec.map is not None and dec.map.digest != last_digest:
            last_digest = dec.map.digest
            events.append((t, 2, lambda t=t, m=dec.map: put("/planner/map", GRID, t,
                                                            occupancy_grid(ts, m, t, epoch_ns=epoch_ns))))
        current.update(dec.chosen)
        h = hdr(t)
        markers = [message(ts, MARKER, header=h, action=DELETEALL)]
        for k, (rid, kind, box) in enumerate(_window_boxes(current)):
            markers.append(marker(ts, h, f"{rid}/{kind}", k, LINE_LIST, WINDOW_COLOURS[kind], 0.02,
                                   box_segments(ts, [box])))
        events.append((t, 3, lambda t=t, mk=markers: put("/targets", MARKERS, t, message(ts, MARKERS, markers=mk))))
        if dec.plans is not None:
            tubes = [message(ts, MARKER, header=h, action=DELETEALL)]
            for rid, boxes in tube_boxes(dec.plans).items():
                i = ep.ids.index(rid) if rid in ep.ids else len(tubes)
                tubes.append(marker(ts, h, f"{rid}/tube", i, LINE_LIST, robot_colour(i), 0.01,
                                     box_segments(ts, boxes), alpha=0.6))
            events.append((t, 4, lambda t=t, mk=tubes: put("/tubes", MARKERS, t, message(ts, MARKERS, markers=mk))))


def _transform(ts, hdr, child: str, x: float, y: float, th: float):
    return message(ts, "geometry_msgs/msg/TransformStamped", header=hdr, child_frame_id=child,
                   transform=message(ts, "geometry_msgs/msg/Transform",
                                     translation=message(ts, "geometry_msgs/msg/Vector3", x=x, y=y),
                                     rotation=quaternion(ts, th)))


def _twist(ts, v):
    return message(ts, TWIST, linear=message(ts, "geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1])),
                   angular=message(ts, "geometry_msgs/msg/Vector3", z=float(v[2])))


def _people_at(ep: Episode, t) -> tuple[list, np.ndarray, np.ndarray]:
    """The people's ids, centres ``(P, 2)`` and radii ``(P,)`` recorded at time ``t``."""
    ids, xy = [], []
    for pid, (times, pos) in ep.people.items():
        rows = np.nonzero(np.isclose(times, t, rtol=0.0, atol=1e-6))[0]
        if len(rows):
            ids.append(pid)
            xy.append(pos[rows[0]])
    return ids, np.array(xy, dtype=float).reshape(-1, 2), np.array([ep.people_radii.get(p, 0.25) for p in ids])


def _sample(put, ts, hdr, ep: Episode, t, twists, world, obstacle) -> None:
    put("/clock", CLOCK, t, message(ts, CLOCK, clock=hdr(t).stamp))
    people, centres, radii = _people_at(ep, t)
    if ep.people:
        put("/people", MARKERS, t, people_markers(ts, hdr(t), people, centres, radii))
    transforms = []
    robots = ep.inputs["team"].get("robots") or {}
    for rid in ep.ids:
        s = ep.samples[rid]
        rows = np.nonzero(s[:, 0] == t)[0]
        if not len(rows):
            continue
        k = int(rows[0])
        _, x, y, th = s[k, :4]
        command, achieved = twists[rid]
        transforms.append(_transform(ts, hdr(t, odom_frame(rid)), body_frame(rid), x, y, th))
        odom = message(ts, ODOM, header=hdr(t, odom_frame(rid)), child_frame_id=body_frame(rid),
                       pose=message(ts, "geometry_msgs/msg/PoseWithCovariance", pose=pose(ts, x, y, th)),
                       twist=message(ts, "geometry_msgs/msg/TwistWithCovariance", twist=_twist(ts, achieved[k])))
        put(f"/{rid}/odom", ODOM, t, odom)
        if command is not None:
            put(f"/{rid}/cmd_vel", TWIST, t, _twist(ts, command[k]))
        put(f"/{rid}/achieved_vel", TWIST_STAMPED, t,
            message(ts, TWIST_STAMPED, header=hdr(t, body_frame(rid)), twist=_twist(ts, achieved[k])))
        sensor = (robots.get(rid) or {}).get("sensor")
        if world is not None and sensor:
            beams, rng = int(sensor.get("beams", 360)), float(sensor.get("range", 8.0))
            ranges = cast_rays(world.occ, world.resolution, world.origin, (x, y, th), beams, rng, obstacle=obstacle)
            if len(people):
                at_person = person_ranges((x, y, th), beams, centres, radii)[0]
                ranges = np.where(at_person < np.minimum(ranges, rng), at_person, ranges)
            inc = 2.0 * math.pi / beams
            put(f"/{rid}/scan", SCAN, t, message(
                ts, SCAN, header=hdr(t, body_frame(rid)), angle_min=0.0, angle_max=inc * (beams - 1),
                angle_increment=inc, scan_time=float(ep.tau), range_min=0.0, range_max=rng,
                ranges=ranges.astype(np.float32)))
    if transforms:
        put("/tf", TF, t, message(ts, TF, transforms=transforms))

