"""A minimal rosbridge v2 server for tests, and a robot side driven by symexp's Simulator.

Why our own: the maintained rosbridge server (``rosbridge_suite``'s ``rosbridge_server``) is a ROS package
(rclpy or rospy) that does not install from PyPI; ``rosbridge-server-rs`` on PyPI is a ROS 2 node too.
This server speaks the part of the rosbridge v2 protocol a controller uses, over real websockets
(``websockets``) on 127.0.0.1:

* ops ``advertise``, ``unadvertise``, ``publish``, ``subscribe``, ``unsubscribe`` (JSON text frames);
  a server-to-client message is ``{"op": "publish", "topic", "msg"}``;
* a topic has one type: advertising or subscribing it with another type is an error ``status``; a
  ``publish`` without ``advertise`` registers the client as a publisher of the topic's known type, as
  rosbridge_server does;
* every published message is checked against its ROS 2 type (rosbags' humble definitions): an object with
  an unknown field, or a field of the wrong JSON kind, is refused with an error ``status`` and counted in
  ``errors``; missing fields take their defaults (rosbridge fills them the same way);
* type names ``pkg/Type`` and ``pkg/msg/Type`` are the same type.

The "ROS side" of a test is in-process: ``server.publish(topic, type, msg)`` plays a ROS node publishing,
``server.on_publish(topic, callback)`` hears what clients publish, ``server.drop()`` cuts every client's
connection (transport abort, no close handshake).
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time

import numpy as np
from rosbags.typesys import Stores, get_typestore

from symexp_cli.sim.world import Simulator

_TS = get_typestore(Stores.ROS2_HUMBLE)


def full_type(name: str) -> str:
    pkg, _, rest = name.partition("/")
    return name if rest.startswith("msg/") else f"{pkg}/msg/{rest}"


def check_message(name: str, msg, where="msg") -> None:
    """Raise ``ValueError`` when the JSON ``msg`` does not fit ROS type ``name``."""
    name = full_type(name)
    if name not in _TS.fielddefs:
        raise ValueError(f"unknown type {name}")
    if not isinstance(msg, dict):
        raise ValueError(f"{where}: expected an object for {name}")
    fields = dict(_TS.fielddefs[name][1])
    for key, value in msg.items():
        if key not in fields:
            raise ValueError(f"{where}: {name} has no field {key!r}")
        _check_node(fields[key], value, f"{where}.{key}")


def _check_node(node, value, where):
    kind, desc = int(node[0]), node[1]
    if kind == 1:
        base = desc[0]
        ok = (isinstance(value, str) if base == "string" else isinstance(value, bool) if base == "bool"
              else isinstance(value, (int, float)) and not isinstance(value, bool)
              and (base.startswith("float") or float(value).is_integer()))
        if not ok:
            raise ValueError(f"{where}: expected {base}, got {value!r:.40}")
    elif kind == 2:
        check_message(desc, value, where)
    else:
        if not isinstance(value, list) or (kind == 3 and len(value) != desc[1]):
            raise ValueError(f"{where}: expected an array")
        for k, item in enumerate(value):
            _check_node(desc[0], item, f"{where}[{k}]")


class RosbridgeServer:
    """Run with ``with RosbridgeServer() as server: ... server.url``."""

    def __init__(self):
        self.types: dict[str, str] = {}
        self.subs: dict[str, set] = {}
        self.clients: set = set()
        self.callbacks: dict[str, list] = {}
        self.errors: list[str] = []
        self.connections = 0
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self):
        self._thread.start()
        assert self._ready.wait(10), "rosbridge test server did not start"
        return self

    def __exit__(self, *exc):
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)

    def _run(self):
        from websockets.asyncio.server import serve

        async def main():
            self._stop = asyncio.Event()
            async with serve(self._handle, "127.0.0.1", 0) as server:
                self.port = server.sockets[0].getsockname()[1]
                self._ready.set()
                await self._stop.wait()

        self._loop.run_until_complete(main())

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    # ------------------------------------------------------------------ protocol
    def _register(self, topic, type_, ws, op_id):
        if not type_:
            return True
        type_ = full_type(type_)
        known = self.types.setdefault(topic, type_)
        if known != type_:
            self._status(ws, op_id, f"topic {topic} has type {known}, not {type_}")
            return False
        return True

    def _status(self, ws, op_id, text):
        self.errors.append(text)
        self._send(ws, json.dumps({"op": "status", "level": "error", "id": op_id, "msg": text}))

    @staticmethod
    def _send(ws, text):
        async def send():
            try:
                await ws.send(text)
            except Exception:  # the client went away meanwhile: rosbridge drops the message too
                pass
        asyncio.ensure_future(send())

    async def _handle(self, ws):
        self.clients.add(ws)
        self.connections += 1
        try:
            async for frame in ws:
                try:
                    op = json.loads(frame)
                    kind, topic, op_id = op["op"], op.get("topic"), op.get("id")
                except (ValueError, KeyError, TypeError):
                    self._status(ws, None, f"not a rosbridge operation: {str(frame)[:60]}")
                    continue
                if kind == "advertise":
                    self._register(topic, op.get("type"), ws, op_id)
                elif kind == "subscribe":
                    if self._register(topic, op.get("type"), ws, op_id):
                        self.subs.setdefault(topic, set()).add(ws)
                elif kind == "unsubscribe":
                    self.subs.get(topic, set()).discard(ws)
                elif kind == "unadvertise":
                    pass
                elif kind == "publish":
                    type_ = self.types.get(topic)
                    if type_ is None:
                        self._status(ws, op_id, f"publish to {topic} of unknown type (advertise it first)")
                        continue
                    try:
                        check_message(type_, op.get("msg"))
                    except ValueError as exc:
                        self._status(ws, op_id, f"{topic}: {exc}")
                        continue
                    self._deliver(topic, op["msg"], source=ws)
                else:
                    self._status(ws, op_id, f"unsupported op {kind!r}")
        except Exception:  # a dropped connection ends the handler
            pass
        finally:
            self.clients.discard(ws)
            for subs in self.subs.values():
                subs.discard(ws)

    def _deliver(self, topic, msg, source=None):
        text = json.dumps({"op": "publish", "topic": topic, "msg": msg})
        for ws in list(self.subs.get(topic, ())):
            if ws is not source:
                self._send(ws, text)
        for cb in self.callbacks.get(topic, ()):
            cb(msg)

    # ------------------------------------------------------------------ the ROS side
    def publish(self, topic: str, type_: str, msg: dict) -> None:
        check_message(type_, msg)
        self.types.setdefault(topic, full_type(type_))
        self._loop.call_soon_threadsafe(self._deliver, topic, msg)

    def on_publish(self, topic: str, callback) -> None:
        self.callbacks.setdefault(topic, []).append(callback)

    def drop(self) -> None:
        def cut():
            for ws in list(self.clients):
                ws.transport.abort()
        self._loop.call_soon_threadsafe(cut)


# ---------------------------------------------------------------------- the robots, simulated
def _stamp(t):
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class SimulatedRobots:
    """The team on a true map behind the server: publishes ``/map`` (merged map of the robots' scans) and
    ``/<id>/odom`` at 20 Hz, and advances the Simulator one sampling period each time every robot has got a
    new ``/<id>/cmd_vel`` (a robot holds a command for one period). Odometry stamps are simulated time."""

    def __init__(self, server: RosbridgeServer, world, team, seed=0, drop_after: int | None = None):
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2)]
        self.server, self.team = server, team
        self.sim = Simulator(world, team, None, rngs[0], rngs[1])
        self.ids = list(team.ids)
        self.models = [e.robot.model.name for e in team.robots]
        self.pending: dict = {}
        self.twists: dict = {r: [] for r in self.ids}   # (wall time, twist) as received
        self.steps = 0
        self.collisions = 0
        self.drop_after = drop_after
        self.freeze_after = None   # stop stepping (and so the odometry stamps) after this many steps
        self.teleport_after = None  # from this step on, the first robot's odometry reads 100 m further east
        self.dropped_at = None
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.sim.sense()
        for rid in self.ids:
            server.on_publish(f"/{rid}/cmd_vel", lambda msg, rid=rid: self._command(rid, msg))
        self._thread = threading.Thread(target=self._publish_loop, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5)

    def _command(self, rid, msg):
        with self.lock:
            self.twists[rid].append((time.monotonic(), msg))
            self.pending[rid] = msg
            frozen = self.freeze_after is not None and self.steps >= self.freeze_after
            if len(self.pending) < len(self.ids) or self.dropped_at is not None or frozen:
                return
            inputs = []
            for i, r in enumerate(self.ids):
                tw, th = self.pending[r], self.sim.poses[i, 2]
                if self.models[i] == "unicycle":
                    inputs.append(np.array([tw["linear"]["x"], tw["angular"]["z"]]))
                else:  # body-frame twist back to the world-frame (vx, vy) of the omni model
                    bx, by = tw["linear"]["x"], tw["linear"]["y"]
                    inputs.append(np.array([math.cos(th) * bx - math.sin(th) * by,
                                            math.sin(th) * bx + math.cos(th) * by]))
            self.pending = {}
            inputs, _ = self.sim.saturate(inputs)
            out = self.sim.step(inputs)
            self.collisions += len(out.obstacle_events) + len(out.pair_events)
            self.sim.sense()
            self.steps += 1
            self._publish_state()
            if self.drop_after is not None and self.steps == self.drop_after:
                self.dropped_at = time.monotonic()
                self.server.drop()

    def _publish_state(self):
        t = self.steps * self.sim.tau
        merged = self.sim.merged_map()
        data = np.where(merged.occ == 1, 100, merged.occ).astype(int).reshape(-1).tolist()
        rows, cols = merged.shape
        origin = {"position": {"x": merged.origin[0], "y": merged.origin[1], "z": 0.0},
                  "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        self.server.publish("/map", "nav_msgs/OccupancyGrid", {
            "header": {"stamp": _stamp(t), "frame_id": "map"},
            "info": {"map_load_time": _stamp(t), "resolution": float(np.float32(merged.resolution)),
                     "width": cols, "height": rows, "origin": origin}, "data": data})
        for i, rid in enumerate(self.ids):
            x, y, th = (float(v) for v in self.sim.poses[i])
            if i == 0 and self.teleport_after is not None and self.steps >= self.teleport_after:
                x += 100.0
            self.server.publish(f"/{rid}/odom", "nav_msgs/Odometry", {
                "header": {"stamp": _stamp(t), "frame_id": "map"}, "child_frame_id": f"{rid}/base_link",
                "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0},
                                  "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(th / 2), "w": math.cos(th / 2)}},
                         "covariance": [0.0] * 36}})

    def _publish_loop(self):
        while not self._stop.wait(0.05):
            with self.lock:
                self._publish_state()
