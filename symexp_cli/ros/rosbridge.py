"""The exploration planner as a live ROS controller over rosbridge (paper section III's loop on real robots).

``run_live`` connects to a rosbridge v2 server (``roslibpy``, the ``ros`` extra; no ROS install on this
side), subscribes to ``/map`` (``nav_msgs/OccupancyGrid``) and every robot's ``/<id>/odom``
(``nav_msgs/Odometry``), and at every sampling instant hands the merged map and the poses to a planner
(``experiments.planners.get_planner``; the interface in ``sim.episode``'s docstring) and publishes each robot's input
as ``geometry_msgs/Twist`` on ``/<id>/cmd_vel``, held by the robot for one sampling period.

Conventions: a unicycle's input ``(v, omega)`` is ``linear.x``, ``angular.z``; an omni robot's ``(vx, vy)``
is a world-frame velocity, published rotated into the body frame by the odometry heading (``linear.x``,
``linear.y``). Inputs are clipped to the robot's bounds (an actuator limit, logged as ``saturated``).
``/map`` values are classified like ``symexp ingest BAG`` (map_saver's thresholds, ``ros.bags``).

Safety: the robots are stopped (a zero Twist to every robot) whenever the loop ends, and it ends on any
sign that the guarantee no longer holds: the planner raises (the symbolic planner raises when a robot left
its controller's domain) or returns a malformed input (``planner_error``); a robot's odometry is older than
``stale_s`` seconds when an input is due, i.e. no pose stamped one sampling period after the robot's latest
stamp when the last input went out has arrived (``stale_odometry``; odometry stamps must follow the
robots' clock, simulated or real); the map's frame (shape, resolution, origin)
changes, which voids every controller (``map_frame_changed``); a robot's odometry lies outside the map,
beyond every controller's domain (``outside_map``); the websocket closes
(``connection_lost``: the zero Twist is queued and sent when roslibpy reconnects, within ``reconnect_s``;
a robot must still time out its own cmd_vel, as nothing can reach it over a dead link). ``max_time`` and
``complete`` end it normally. A command is meant for one sampling period: the next goes out one ``period``
after it (never sooner), and when planning (a new round's synthesis) outlasts that, every robot gets the
zero Twist ``hold_slack_s`` after the period ends, until the next input (event ``hold_expired``); a robot
at rest stays put, the model's own assumption for parking.

The episode folder is ``simulate``'s (``episode.json`` written last, ``trajectory.csv``, ``events.jsonl``,
``final_map.yaml``), with the rosbridge URL in ``inputs.world.source``; time is ``step * tau``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from ..errors import InputError, SymexpFailure
from ..fileio import write_json, write_text
from ..maps.occupancy import FREE, OccupancyMap
from ..maps.ros_yaml import save_ros_map
from ..provenance import versions
from ..sim.episode_files import EPISODE_FORMAT, jsonable, prepare_episode_dir
from ..sim.interface import WorldInfo
from .bags import classify_grid, message_resolution

GRID, ODOM, TWIST = "nav_msgs/OccupancyGrid", "nav_msgs/Odometry", "geometry_msgs/Twist"
NORMAL_ENDS = ("complete", "max_time")


def parse_url(url: str) -> tuple[str, int, bool]:
    """``(host, port, secure)`` of ``ws://HOST:PORT`` (port 9090 by default, rosbridge's)."""
    parsed = urlparse(url)
    if parsed.scheme not in ("ws", "wss") or not parsed.hostname:
        raise InputError(f"expected ws://HOST:PORT, got {url!r}", None, "--rosbridge")
    try:
        port = parsed.port or 9090
    except ValueError:
        raise InputError(f"bad port in {url!r}", None, "--rosbridge") from None
    return parsed.hostname, port, parsed.scheme == "wss"


def grid_from_json(msg: dict) -> OccupancyMap:
    """An ``OccupancyMap`` from rosbridge's JSON of a ``nav_msgs/OccupancyGrid`` (data row 0 = lowest y)."""
    info = msg["info"]
    width, height = int(info["width"]), int(info["height"])
    data = np.asarray(msg["data"], dtype=np.int16)
    if data.size != width * height or width < 1 or height < 1:
        raise ValueError(f"OccupancyGrid data has {data.size} values for {width} x {height}")
    pos = info["origin"]["position"]
    return OccupancyMap(classify_grid(data.reshape(height, width)), message_resolution(info["resolution"]),
                        (float(pos["x"]), float(pos["y"])))


def pose_from_odom(msg: dict) -> np.ndarray:
    """``(x, y, theta)`` of rosbridge's JSON of a ``nav_msgs/Odometry``."""
    p = msg["pose"]["pose"]
    q = p["orientation"]
    theta = math.atan2(2.0 * (q["w"] * q["z"] + q["x"] * q["y"]), 1.0 - 2.0 * (q["y"] ** 2 + q["z"] ** 2))
    return np.array([float(p["position"]["x"]), float(p["position"]["y"]), theta])


def stamp_of(msg: dict) -> float:
    """Header stamp (s) of a message's JSON: ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``."""
    st = msg["header"]["stamp"]
    return int(st.get("sec", st.get("secs", 0))) + int(st.get("nanosec", st.get("nsecs", 0))) * 1e-9


def twist_json(model_name: str, u, theta: float) -> dict:
    """The ``geometry_msgs/Twist`` JSON of an input (module docstring for the conventions)."""
    u = [float(v) for v in u]
    if model_name == "unicycle":
        lin, ang = (u[0], 0.0), u[1]
    else:
        c, s = math.cos(theta), math.sin(theta)
        lin, ang = (c * u[0] + s * u[1], -s * u[0] + c * u[1]), 0.0
    return {"linear": {"x": lin[0], "y": lin[1], "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": ang}}


ZERO_TWIST = {"linear": {"x": 0.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


class Link:
    """The rosbridge connection: the latest map and odometry (with their arrival times), cmd_vel publishers,
    and whether the websocket is up. Callbacks run in roslibpy's thread; readers take ``lock``."""

    def __init__(self, url: str, ids, map_topic: str = "/map"):
        # lazy: optional (the ros extra)
        import roslibpy

        host, port, secure = parse_url(url)
        self.url = url
        self.ids = list(ids)
        self.lock = threading.Condition()
        self.map_msg = None
        self.map_error = None
        self.odom: dict = {}
        self.lost = False
        self.generation = 0      # commands sent so far
        self.expired = 0         # holds that ran out before the next command (zero Twists sent)
        self.stopped = False
        self.send_lock = threading.Lock()
        self.ros = roslibpy.Ros(host=host, port=port, is_secure=secure)
        factory = self.ros.factory
        if hasattr(factory, "initialDelay"):  # twisted's ReconnectingClientFactory: retry fast to deliver stops
            factory.initialDelay = factory.delay = 0.2
            factory.maxDelay = 2.0
        self.ros.on("close", self._closed)
        self.map_topic = roslibpy.Topic(self.ros, map_topic, GRID)
        self.odom_topics = {rid: roslibpy.Topic(self.ros, f"/{rid}/odom", ODOM) for rid in self.ids}
        self.cmd_topics = {rid: roslibpy.Topic(self.ros, f"/{rid}/cmd_vel", TWIST) for rid in self.ids}
        self._message = roslibpy.Message

    def start(self, timeout: float) -> None:
        try:
            self.ros.run(timeout=timeout)
        except Exception as exc:
            raise SymexpFailure(f"cannot connect to rosbridge at {self.url}: {exc}") from None
        self.map_topic.subscribe(self._on_map)
        for rid, topic in self.odom_topics.items():
            topic.subscribe(lambda msg, rid=rid: self._on_odom(rid, msg))
        for topic in self.cmd_topics.values():
            topic.advertise()

    def _closed(self, *_):
        with self.lock:
            self.lost = True
            self.lock.notify_all()

    def _on_map(self, msg):
        with self.lock:
            self.map_msg = (msg, time.monotonic())
            self.lock.notify_all()

    def _on_odom(self, rid, msg):
        try:
            pose, stamp = pose_from_odom(msg), stamp_of(msg)
        except (KeyError, TypeError, ValueError):
            return
        with self.lock:
            self.odom[rid] = (pose, time.monotonic(), stamp)
            self.lock.notify_all()

    def wait(self, predicate, timeout: float) -> bool:
        with self.lock:
            return self.lock.wait_for(predicate, timeout=timeout)

    def publish(self, rid: str, twist: dict) -> None:
        self.cmd_topics[rid].publish(self._message(twist))

    def command(self, twists: dict, hold_s: float) -> None:
        """Publish one input per robot, and the zero Twist ``hold_s`` seconds later unless newer commands
        went out by then (a command is meant for one sampling period, not for as long as planning takes).
        Returns whether the previous command's hold had expired (zeros went out) and, per robot, its latest
        odometry stamp, both taken atomically with the send."""
        # One lock orders commands and the watchdog's zeros: a zero decided for an old command can never
        # reach a robot after the command that replaced it.
        with self.send_lock:
            with self.lock:
                self.generation += 1
                gen = self.generation
                expired, self.expired = self.expired > 0, 0
                latest = {rid: self.odom[rid][2] for rid in twists}
            for rid, twist in twists.items():
                self.publish(rid, twist)

        def expire():
            with self.send_lock:
                with self.lock:
                    if self.generation != gen or self.stopped:
                        return
                    self.expired += 1
                for rid in twists:
                    self.publish(rid, ZERO_TWIST)

        timer = threading.Timer(hold_s, expire)
        timer.daemon = True
        timer.start()
        return expired, latest

    def stop_all(self, reconnect_s: float) -> bool:
        """Publish the zero Twist to every robot; after a drop, wait up to ``reconnect_s`` for roslibpy to
        reconnect so the queued messages go out. Returns whether the link was up to send them."""
        with self.send_lock, self.lock:
            self.stopped = True
            self.generation += 1
        up = self.ros.is_connected or self.wait_connected(reconnect_s)
        for rid in self.ids:
            self.publish(rid, ZERO_TWIST)
        if up:
            time.sleep(0.2)  # roslibpy sends from its reactor thread; let the messages leave
        return bool(up)

    def wait_connected(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.ros.is_connected:
                time.sleep(0.3)  # roslibpy re-advertises on reconnection; zero Twists follow those
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        try:
            self.ros.close()
        except Exception:
            pass


def run_live(url: str, team, planner, episode_dir, *, planner_name: str | None = None, team_path=None,
             period: float | None = None, max_time: float = 1800.0, stale_s: float = 2.0,
             connect_timeout: float = 10.0, reconnect_s: float = 5.0, hold_slack_s: float = 0.02, seed: int = 0,
             map_topic: str = "/map", log=None, overwrite: bool = False) -> dict:
    """Run the planner live against rosbridge at ``url`` and write the episode folder; returns
    ``episode.json``'s content. ``period``: wall seconds per sampling instant (default: the team's sampling
    time; shorter only against a simulator that steps on each command). A stop other than ``complete`` or
    ``max_time`` raises ``SymexpFailure`` after the folder is written. ``overwrite``: replace an earlier
    episode in ``episode_dir`` (``sim.episode_files.prepare_episode_dir``)."""

    episode_dir = prepare_episode_dir(episode_dir, overwrite=overwrite)
    say = log or (lambda message: None)
    planner_name = planner_name or getattr(planner, "name", type(planner).__name__)
    robots = [e.robot for e in team.robots]
    ids = list(team.ids)
    taus = {r.sampling_time for r in robots}
    if len(taus) != 1:
        raise InputError(f"all robots must share one sampling time, got {sorted(taus)}", team.path, "robots")
    tau = float(taus.pop())
    period = tau if period is None else float(period)
    if not (period > 0 and stale_s > 0 and max_time > 0 and hold_slack_s >= 0):
        raise InputError("--period, --stale and --max-time must be positive, --hold-slack not negative")
    lower = [np.array([ax.min() for ax in r.input_axes]) for r in robots]
    upper = [np.array([ax.max() for ax in r.input_axes]) for r in robots]

    rows, events = [], []
    wall0 = time.perf_counter()

    def event(step, payload):
        events.append({"t": round(step * tau, 9), "step": int(step), **payload})

    link = Link(url, ids, map_topic)
    link.start(connect_timeout)
    say(f"connected to {url}; waiting for {map_topic} and odometry of {', '.join(ids)}")
    have_all = link.wait(lambda: link.map_msg is not None and all(r in link.odom for r in ids), connect_timeout)
    termination, step, world, merged, detail = None, 0, None, None, None
    starts, targets, rounds, current_round = {}, {}, [], None
    if not have_all:
        missing = ([map_topic] if link.map_msg is None else []) + [f"/{r}/odom" for r in ids if r not in link.odom]
        termination, detail = "no_data", f"nothing received on {', '.join(missing)} in {connect_timeout:g} s"
    else:
        try:
            merged = grid_from_json(link.map_msg[0])
        except (KeyError, TypeError, ValueError) as exc:
            termination, detail = "bad_map", f"{map_topic}: {exc}"
    if termination is None:
        world = merged
        starts = {r: link.odom[r][0].copy() for r in ids}
        seeds = np.random.SeedSequence(int(seed)).spawn(3)
        planner.reset(team, WorldInfo(shape=tuple(world.shape), resolution=world.resolution,
                                      origin=tuple(world.origin), sampling_time=tau, max_time_s=float(max_time),
                                      ids=tuple(ids)), np.random.default_rng(seeds[2]), episode_dir)
    max_steps = int(math.ceil(max_time / tau - 1e-9))
    t0 = time.monotonic()
    sent_at = t0
    due = {r: -math.inf for r in ids}
    min_sep, min_sep_inf = math.inf, math.inf
    path_length = {r: 0.0 for r in ids}
    last_poses = None
    while termination is None:
        tick = t0 if step == 0 else sent_at + period   # never sooner than one period after the last command
        time.sleep(max(0.0, tick - time.monotonic()))
        if step > 0:  # every robot must report a pose one sampling period newer than its latest one when
            # the last command went out (so the pose reflects that command), by stale_s after the tick
            def fresh_odom():
                return all(link.odom[r][2] >= due[r] - 1e-6 for r in ids)

            fresh = link.wait(lambda: link.lost or fresh_odom(), max(0.0, tick + stale_s - time.monotonic()))
            if link.lost:
                termination, detail = "connection_lost", f"websocket to {url} closed"
                break
            if not fresh:
                old = [r for r in ids if link.odom[r][2] < due[r] - 1e-6]
                termination, detail = "stale_odometry", f"no odometry from {', '.join(old)} for {stale_s:g} s"
                break
        with link.lock:
            poses = [link.odom[r][0].copy() for r in ids]
            map_msg = link.map_msg[0]
        try:
            merged = grid_from_json(map_msg)
        except (KeyError, TypeError, ValueError) as exc:
            termination, detail = "bad_map", f"{map_topic}: {exc}"
            break
        if (merged.shape, merged.resolution, merged.origin) != (world.shape, world.resolution, world.origin):
            termination, detail = "map_frame_changed", (f"{map_topic} is now {merged.shape} at {merged.resolution} "
                                                        f"from {merged.origin}, was {world.shape} at "
                                                        f"{world.resolution} from {world.origin}")
            break
        pts = np.array([p[:2] for p in poses])
        xmin, xmax, ymin, ymax = world.extent
        outside = [r for r, (x, y) in zip(ids, pts) if not (xmin <= x < xmax and ymin <= y < ymax)]
        if outside:  # no controller's domain reaches beyond the map
            termination, detail = "outside_map", f"{', '.join(outside)} outside the map {world.extent}"
            break
        for a in range(len(ids)):
            for b in range(a + 1, len(ids)):
                d = pts[a] - pts[b]
                min_sep, min_sep_inf = min(min_sep, float(np.hypot(*d))), min(min_sep_inf, float(np.abs(d).max()))
        if last_poses is not None:
            for i, r in enumerate(ids):
                path_length[r] += float(np.hypot(*(pts[i] - last_poses[i])))
        last_poses = pts
        if step >= max_steps:
            termination = "max_time"
            break
        try:
            inputs, done, info = planner.act(step, merged, [p.copy() for p in poses])
            info = info or {}
            if not done:
                inputs = [np.asarray(u, dtype=float).reshape(-1) for u in inputs]
                if len(inputs) != len(ids) or any(u.shape != (r.model.m,) or not np.all(np.isfinite(u))
                                                  for u, r in zip(inputs, robots)):
                    raise ValueError(f"malformed inputs {inputs!r}")
        except Exception as exc:  # any planner failure voids the guarantee: stop
            termination, detail = "planner_error", f"{type(exc).__name__}: {exc}"
            break
        rnd = info.get("round")
        if rnd is not None and rnd != current_round:
            current_round = rnd
            rounds.append(rnd)
            event(step, {"type": "round", "round": int(rnd)})
        if info.get("targets") is not None:
            clean = {str(k): [round(float(v), 6) for v in box] for k, box in info["targets"].items()}
            if clean != targets:
                event(step, {"type": "targets", "targets": clean})
            targets = clean
        for ev in info.get("events", ()) or ():
            event(step, {"type": "planner", **jsonable(ev)})
        if done:
            termination = info.get("termination", "complete")
            break
        clipped = [np.clip(u, lo, hi) for u, lo, hi in zip(inputs, lower, upper)]
        sat = [ids[i] for i, (u, c) in enumerate(zip(inputs, clipped)) if np.any(np.abs(u - c) > 1e-9)]
        if sat:
            event(step, {"type": "saturated", "robots": sat})
        sent_at = time.monotonic()
        expired, latest = link.command({r: twist_json(robots[i].model.name, clipped[i], poses[i][2])
                                        for i, r in enumerate(ids)}, period + hold_slack_s)
        if expired:
            event(step, {"type": "hold_expired", "detail": "planning outlasted the sampling period: the robots "
                         "got the zero Twist until this input"})
        # The pose that shows this command is stamped a period after the robot's latest one, or, after a zero
        # hold (itself at least a period long), a period after that hold ended.
        due = {r: max(latest[r], due[r] + tau if expired else -math.inf) + tau for r in ids}
        for i, r in enumerate(ids):
            v, om = (clipped[i][0], clipped[i][1]) if robots[i].model.name == "unicycle" else \
                (float(np.hypot(*clipped[i][:2])), 0.0)
            rows.append((step * tau, r, *poses[i], v, om))
        step += 1

    sent = link.stop_all(reconnect_s)
    say(f"{termination}: sent the zero Twist to {', '.join(ids)}" + ("" if sent else " (link down, queued only)"))
    link.close()
    with link.lock:
        final = {r: link.odom[r][0].copy() for r in link.odom}
    for r in ids:
        if r in final:
            rows.append((step * tau, r, *final[r], 0.0, 0.0))
    event(step, {"type": "termination", "termination": termination, **({"detail": detail} if detail else {}),
                 "zero_twist_sent": sent})
    episode = {
        "format": EPISODE_FORMAT,
        "inputs": {
            "world": {"path": None, "source": url, "topic": map_topic, "digest": None,  # no true map here
                      "first_map_digest": None if world is None else world.digest,
                      "shape": None if world is None else list(world.shape),
                      "resolution": None if world is None else world.resolution,
                      "origin": None if world is None else list(world.origin)},
            "team": {"path": None if team_path is None else str(team_path), "contents": team.source,
                     "robots": {e.id: e.robot.source for e in team.robots},
                     "d_ij": {f"{a}-{b}": team.d_ij(a, b) for ai, a in enumerate(ids) for b in ids[ai + 1:]}},
            "starts": {r: [float(v) for v in p] for r, p in starts.items()},
            "planner": planner_name, "planner_params": jsonable(getattr(planner, "params", {})),
            "seed": int(seed), "max_time_s": float(max_time), "sampling_time_s": tau, "period_s": period,
            "stale_s": stale_s, "hold_slack_s": hold_slack_s, "runtime": "rosbridge",
        },
        "versions": versions(),
        "metrics": {
            "exploration_time_s": round(step * tau, 9), "steps": step, "termination": termination,
            "known_free_area_m2": None if merged is None else
            round(int(np.count_nonzero(merged.occ == FREE)) * merged.resolution ** 2, 6),
            "min_separation_m": None if not math.isfinite(min_sep) else min_sep,
            "min_separation_inf_m": None if not math.isfinite(min_sep_inf) else min_sep_inf,
            "path_length_m": {r: round(d, 6) for r, d in path_length.items()}, "rounds": len(set(rounds)),
        },
        "timing": {"wall_s": round(time.perf_counter() - wall0, 6)},
        "files": {"trajectory": "trajectory.csv", "events": "events.jsonl", "final_map": "final_map.yaml"},
    }
    _write(episode_dir, episode, rows, events, merged)
    if termination not in NORMAL_ENDS:
        raise SymexpFailure(f"stopped the robots: {termination}" + (f" ({detail})" if detail else "")
                            + f"; wrote {episode_dir}")
    return episode


def _write(episode_dir: Path, episode: dict, rows, events, merged) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["t", "robot", "x", "y", "theta", "v", "omega"])
    for t, rid, x, y, th, v, om in rows:
        writer.writerow([f"{t:.6f}", rid, f"{x:.6f}", f"{y:.6f}", f"{th:.6f}", f"{v:.6f}", f"{om:.6f}"])
    write_text(episode_dir / "trajectory.csv", buf.getvalue())
    write_text(episode_dir / "events.jsonl", "".join(json.dumps(e) + "\n" for e in events))
    if merged is not None:
        save_ros_map(merged, episode_dir / "final_map.yaml")
    write_json(episode_dir / "episode.json", episode)
