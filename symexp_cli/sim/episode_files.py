"""The episode folder (README, "Exploration episodes"; after evo: results that describe themselves).

``episode.json`` (written last: the folder is complete once it exists): ``inputs`` (world path, digest,
shape, resolution, origin; the team file's contents and every robot's model; starts; planner and its
``params``; seed, max_time_s, stall_limit_s, disturbance and localization modes, sampling_time_s),
``versions`` (symexp, numpy, scipy, numba, python), ``metrics``, ``timing`` (wall clock: ``wall_s``,
``planning_wall_s``). ``trajectory.csv``: ``t,robot,x,y,theta,v,omega,vx,vy`` at every sampling instant, the
true pose with the (saturated) input applied from that instant on: ``vx, vy`` the commanded velocity in the
map frame at that instant (a unicycle's ``v (cos theta, sin theta)``); for an omni robot ``v`` is the speed
``hypot(vx, vy)``, ``omega`` is 0 and ``theta`` its fixed start heading; the last row of each robot has zero
input. ``estimates.csv`` (only when some robot's ``localization`` bound is non-zero): ``t,robot,x,y,theta``,
the pose estimate the planner saw and the scans were registered at, at the same instants. With people
(``simulate --people``): ``people.csv``, ``t,person,x,y`` (the true centres at every sampling instant), and
``detections.csv``, ``t,robot,person,x,y,error`` (what each robot's people tracker reported at that instant,
``sim.interface.Detection``).
``map_history.npz``: the merged map at every sampling instant as a change log (``maps.map_history``).
``events.jsonl``: one JSON object per line with ``t``, ``step``, ``type`` (``collision`` with ``kind``
robot_obstacle / robot_robot / robot_person, the last with ``person`` and ``robot_moving``), ``round``, ``targets``, ``saturated``, ``termination``, and whatever the
planner reports). ``decisions/NNNN/`` (or ``rounds/NNN/``): the planner's. ``final_map.yaml/.pgm``: the
merged map at the end (ROS map_saver format). ``episode.png``: the picture (``viz.episode_picture``).

An episode's arena is named in episode.json (``arena_name``): map_saver names every map ``map.yaml``, so the
file name alone is never an identity."""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..fileio import write_bytes, write_text
from ..maps.ros_yaml import save_ros_map
from ..viz.episode_picture import episode_title, no_plan_marks, render_episode

# map_saver (ROS1 map_server and nav2) writes map.yaml + map.pgm unless told otherwise, so held-out maps are
# often all called "map": their folder is the better name.
DEFAULT_MAP_STEMS = ("map",)


def arena_name(map_path) -> str:
    """The arena's name for ``map_path``: the file's stem (``maps/arena_rooms/arena_rooms.yaml`` ->
    ``arena_rooms``), or its folder's name when the stem is map_saver's default ``map``
    (``held_out/office_3/map.yaml`` -> ``office_3``); ``"map"`` when there is no path or no folder."""
    if map_path is None:
        return "map"
    p = Path(map_path)
    if p.stem.lower() in DEFAULT_MAP_STEMS:
        parent = p.resolve().parent.name if not p.parent.name else p.parent.name
        return parent or p.stem
    return p.stem


EPISODE_FORMAT = "symexp-episode-1"


# --------------------------------------------------------------------------------------------- episode
def prepare_episode_dir(path, overwrite: bool = False) -> Path:
    """Create the episode folder. A non-empty folder is refused unless ``overwrite``, which removes what an
    earlier episode wrote there (``episode.json`` first, so the folder never looks complete meanwhile)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a folder", path)
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            raise InputError("episode folder exists and is not empty (give a new folder or --overwrite)", path)
        for name in ("episode.json", "trajectory.csv", "estimates.csv", "people.csv", "detections.csv",
                     "events.jsonl", "final_map.yaml",
                     "final_map.pgm", "episode.png", "map_history.npz", "episode.gif", "episode.mp4"):
            (path / name).unlink(missing_ok=True)
        shutil.rmtree(path / "rounds", ignore_errors=True)
        shutil.rmtree(path / "decisions", ignore_errors=True)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the episode folder: {exc.strerror or exc}", path) from None
    return path


def json_float(x: float):
    """JSON has no infinity: unbounded values are written as null."""
    return None if x is None or not math.isfinite(x) else float(x)


def jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


class Recorder:
    """Collects what the episode writes: trajectory rows, events, rounds, coverage, targets."""

    def __init__(self, ids, tau):
        self.ids = ids
        self.tau = tau
        self.rows: list[tuple] = []
        self.estimate_rows: list[tuple] = []
        self.events: list[dict] = []
        self.rounds: dict = {}
        self.current_round = None
        self.coverage: list = []
        self.targets: dict = {}
        self.collisions: list = []
        self.trails = [[] for _ in ids]
        self.people_rows: list[tuple] = []
        self.detection_rows: list[tuple] = []
        self.people_trails: dict = {}   # person id -> [(x, y)] one per sampling instant
        self.map_history = None  # a maps.map_history.MapHistory, recorded by the episode loop

    def event(self, step, t, payload: dict) -> None:
        self.events.append({"t": round(float(t), 9), "step": int(step), **payload})

    def trajectory(self, t, poses, inputs, robots) -> None:
        for i, (rid, robot) in enumerate(zip(self.ids, robots)):
            u = np.asarray(inputs[i], dtype=float)
            if robot.model.input_names == ("v", "omega"):  # unicycle models (exact arc or Euler)
                v, omega = float(u[0]), float(u[1])
                vx, vy = v * math.cos(poses[i, 2]), v * math.sin(poses[i, 2])
            else:  # omni: speed of the commanded velocity, no turn rate (documented in the episode format)
                v, omega = float(np.hypot(*u[:2])), 0.0
                vx, vy = float(u[0]), float(u[1])
            self.rows.append((t, rid, *poses[i], v, omega, vx, vy))
            self.trails[i].append(poses[i, :2].copy())

    def estimate(self, t, estimates) -> None:
        """The pose estimates ``(N, 3)`` at time ``t`` (``estimates.csv``)."""
        self.estimate_rows.extend((t, rid, *est) for rid, est in zip(self.ids, estimates))

    def people_at(self, t, ids, positions, detections) -> None:
        """The people's positions ``(P, 2)`` and the robots' ``interface.Detection`` at time ``t``
        (``people.csv``, ``detections.csv``)."""
        for pid, xy in zip(ids, positions):
            self.people_rows.append((t, pid, float(xy[0]), float(xy[1])))
            self.people_trails.setdefault(pid, []).append(np.asarray(xy, dtype=float).copy())
        for d in detections:
            self.detection_rows.append((t, d.robot, d.person, d.x, d.y, d.error))

    def planner_info(self, step, t, info: dict, wall: float) -> None:
        rnd = info.get("round")
        if rnd is not None:
            rnd = int(rnd)
            if rnd not in self.rounds:
                self.rounds[rnd] = {"planning_s": 0.0, "synthesis_s": 0.0, "reported_synthesis": False}
                self.event(step, t, {"type": "round", "round": rnd})
            self.current_round = rnd
            entry = self.rounds[rnd]
            entry["planning_s"] += float(info.get("planning_s", wall))
            if "synthesis_s" in info:
                entry["reported_synthesis"] = True
                entry["synthesis_s"] += float(info["synthesis_s"])
            elif not entry["reported_synthesis"]:
                entry["synthesis_s"] = entry["planning_s"]
        targets = info.get("targets")
        if targets is not None:
            clean = {str(k): [round(float(v), 6) for v in box] for k, box in targets.items()}
            if clean != self.targets:
                self.event(step, t, {"type": "targets", "targets": clean})
            self.targets = clean
        for ev in info.get("events", ()) or ():
            payload = {"type": "planner", **jsonable(ev)}
            self.event(step, t, payload)


def csv_text(header, rows) -> str:
    """Rows ``(t, robot, numbers...)`` as CSV text under ``header``, numbers with 6 decimals."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for t, rid, *values in rows:
        writer.writerow([f"{t:.6f}", rid, *(f"{v:.6f}" for v in values)])
    return buf.getvalue()


def detections_text(rows) -> str:
    """``detections.csv``: ``t,robot,person,x,y,error`` rows (``interface.Detection``), 6 decimals."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["t", "robot", "person", "x", "y", "error"])
    for t, rid, pid, *values in rows:
        writer.writerow([f"{t:.6f}", rid, pid, *(f"{v:.6f}" for v in values)])
    return buf.getvalue()


def write_episode(episode_dir: Path, episode: dict, rec: Recorder, world, merged, sim) -> None:
    write_text(episode_dir / "trajectory.csv",
               csv_text(["t", "robot", "x", "y", "theta", "v", "omega", "vx", "vy"], rec.rows))
    if rec.estimate_rows:
        write_text(episode_dir / "estimates.csv", csv_text(["t", "robot", "x", "y", "theta"], rec.estimate_rows))
    if rec.people_rows:
        write_text(episode_dir / "people.csv", csv_text(["t", "person", "x", "y"], rec.people_rows))
        write_text(episode_dir / "detections.csv", detections_text(rec.detection_rows))
    if rec.map_history is not None:
        rec.map_history.save(episode_dir / "map_history.npz")
    write_text(episode_dir / "events.jsonl", "".join(json.dumps(e, sort_keys=False) + "\n" for e in rec.events))
    save_ros_map(merged, episode_dir / "final_map.yaml")

    trails = [np.array(tr) for tr in rec.trails]
    people = None if sim.people is None else (
        {pid: np.array(tr) for pid, tr in rec.people_trails.items()}, dict(zip(sim.people.ids, sim.people.radii)))
    image = render_episode(world, merged, trails, sim.radii, rec.targets, rec.collisions, sim.ids,
                           title=episode_title(episode), marks=no_plan_marks(rec.events, trails, sim.ids),
                           people=people)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("cv2 could not encode episode.png")
    write_bytes(episode_dir / "episode.png", png.tobytes())
