"""`symexp export`: simulate -> export -> read back with rosbags, checked against the episode's own files and
against physics (the disturbance bound), as rviz / Foxglove / ``ros2 bag play`` would see the bag."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability  # noqa: E402

from symexp_cli.cli import main  # noqa: E402
from symexp_cli.maps.frontiers import frontier_cells  # noqa: E402
from symexp_cli.maps.map_files import load_map, save_npz  # noqa: E402
from symexp_cli.maps.occupancy import OccupancyMap  # noqa: E402
from symexp_cli.ros.bags import message_resolution, read_grid_map  # noqa: E402
from symexp_cli.ros.messages import yaw_of  # noqa: E402
from symexp_cli.sim.sensing import cast_rays  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ROOMS = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
DUO = REPO / "configs" / "teams" / "duo.yaml"
START = "2026-01-01T00:00:00Z"
START_NS = 1767225600 * 10 ** 9


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "ep"
    result = run("simulate", ROOMS, "--team", DUO, "--planner", "frontier", "--max-time", "12", "-o", out)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def symbolic(tmp_path_factory):
    """A short symbolic episode (its decisions/NNNN/ with map.npz, decision.json, joint.npz) and its bag."""
    ep = tmp_path_factory.mktemp("sym") / "sym"
    result = run("simulate", ROOMS, "--team", DUO, "--planner", "symbolic", "--max-time", "8", "-o", ep)
    assert result.exit_code == 0, result.output
    out = ep.parent / "sym.mcap"
    assert run("export", ep, "-o", out, "--start-time", START, "--no-scan").exit_code == 0
    return ep, out


def read_bag(path):
    """({topic: [(t_ns, msg)]}, {topic: msgtype}, {topic: connection}) of a bag."""
    out, types, conns = {}, {}, {}
    with AnyReader([Path(path)]) as reader:
        for c in reader.connections:
            types[c.topic], conns[c.topic] = c.msgtype, c
        for c, t, raw in reader.messages():
            out.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
    return out, types, conns


def trajectory(ep):
    with (ep / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for r in rows:
        out.setdefault(r["robot"], []).append([float(r[k]) for k in ("t", "x", "y", "theta", "v", "omega")])
    return {k: np.array(v) for k, v in out.items()}


def grid_of(msg):
    data = np.asarray(msg.data).reshape(msg.info.height, msg.info.width)
    occ = np.where(data == 100, 1, data).astype(np.int8)
    return OccupancyMap(occ, message_resolution(msg.info.resolution),
                        (msg.info.origin.position.x, msg.info.origin.position.y))


def ns_of(stamp) -> int:
    return stamp.sec * 10 ** 9 + stamp.nanosec


def latched(conn) -> bool:
    """A map_server-like offer: transient-local QoS (rosbag2, MCAP) or ``latching=1`` (ROS1)."""
    if hasattr(conn.ext, "offered_qos_profiles"):
        return any(q.durability == QosDurability.TRANSIENT_LOCAL for q in conn.ext.offered_qos_profiles)
    return bool(conn.ext.latching)


@pytest.mark.parametrize("name", ["ep.mcap", "ep_dir", "ep.bag"])
def test_round_trip_stamps_frames_velocities_and_scans(episode, tmp_path, name):
    out = tmp_path / name
    result = run("export", episode, "-o", out, "--start-time", START, "--json")
    assert result.exit_code == 0, result.output
    assert f"wrote {out}" in result.stderr
    assert out.is_dir() == (name == "ep_dir")
    bag, types, conns = read_bag(out)
    traj = trajectory(episode)
    assert set(traj) == {"R1", "R2"}
    assert types["/map"] == "nav_msgs/msg/OccupancyGrid" and types["/tf"] == "tf2_msgs/msg/TFMessage"
    assert types["/R2/cmd_vel"] == "geometry_msgs/msg/Twist"
    assert types["/R2/achieved_vel"] == "geometry_msgs/msg/TwistStamped"
    assert latched(conns["/map"]) and latched(conns["/tf_static"]) and not latched(conns["/R1/odom"])
    robots = json.loads((episode / "episode.json").read_text())["inputs"]["team"]["robots"]
    times = traj["R1"][:, 0]
    # stamps: --start-time plus simulated time, on the bag, the headers and /clock alike
    assert [t for t, _ in bag["/clock"]] == [START_NS + round(t * 1e9) for t in times]
    assert all(ns_of(m.clock) == t for t, m in bag["/clock"])
    # TF: map -> <id>/odom once (static, latched), <id>/odom -> <id>/base_link at every sample
    (t_static, static), = bag["/tf_static"]
    assert t_static == START_NS
    assert {(x.header.frame_id, x.child_frame_id) for x in static.transforms} == {("map", "R1/odom"),
                                                                                ("map", "R2/odom")}
    assert len(bag["/tf"]) == len(times)
    assert {(x.header.frame_id, x.child_frame_id) for x in bag["/tf"][-1][1].transforms} == {
        ("R1/odom", "R1/base_link"), ("R2/odom", "R2/base_link")}
    for rid, s in traj.items():
        odom = bag[f"/{rid}/odom"]
        got = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, yaw_of(m.pose.pose.orientation)]
                        for _, m in odom])
        assert np.array_equal(got[:, :2], s[:, 1:3])
        assert np.allclose(np.angle(np.exp(1j * (got[:, 2] - s[:, 3]))), 0.0, atol=1e-12)
        assert all(ns_of(m.header.stamp) == t for t, m in odom)
        assert {(m.header.frame_id, m.child_frame_id) for _, m in odom} == {(f"{rid}/odom", f"{rid}/base_link")}
        cmd = np.array([[m.linear.x, m.linear.y, m.angular.z] for _, m in bag[f"/{rid}/cmd_vel"]])
        achieved = np.array([[m.twist.linear.x, m.twist.linear.y, m.twist.angular.z]
                             for _, m in bag[f"/{rid}/achieved_vel"]])
        assert np.all(np.abs(cmd[:, :2]) <= 0.22 + 1e-9) and np.all(cmd[-1] == 0) and np.all(achieved[-1] == 0)
        if rid == "R1":  # unicycle: the recorded (v, omega), no sideways command
            assert np.allclose(cmd[:, 0], s[:, 4], atol=1e-6) and np.allclose(cmd[:, 2], s[:, 5], atol=1e-6)
            assert np.all(cmd[:, 1] == 0)
        else:  # omni: the command, and what the robot achieved differs from it by the disturbance at most
            w = np.asarray(robots[rid]["disturbance"], dtype=float)
            assert np.all(np.hypot(*(achieved[:-1, :2] - cmd[:-1, :2]).T) <= np.hypot(*w) / 1.0 + 1e-6)
            assert np.abs(achieved[:-1, :2] - cmd[:-1, :2]).max() > 1e-4  # the two topics are not one
            assert np.allclose(np.hypot(cmd[:-1, 0], cmd[:-1, 1]), s[:-1, 4], atol=1e-6)
    final_t, final = bag["/map"][-1]
    assert final_t == START_NS + round(times[-1] * 1e9)
    assert grid_of(final) == load_map(episode / "final_map.yaml")
    # the lidar: re-cast on the true map at the recorded pose; no return closer than the robot's radius
    world = load_map(ROOMS)
    _, scan = bag["/R1/scan"][3]
    s = traj["R1"][3]
    expect = cast_rays(world.occ, world.resolution, world.origin, s[1:4], 360, 8.0).astype(np.float32)
    assert np.array_equal(np.asarray(scan.ranges), expect) and scan.header.frame_id == "R1/base_link"
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360) and np.nanmin(expect) > 0.113


def test_map_is_the_merged_map_growing_with_its_frontiers(episode, tmp_path):
    out = tmp_path / "m.mcap"
    assert run("export", episode, "-o", out, "--map-period", "3", "--no-scan").exit_code == 0
    bag, _, _ = read_bag(out)
    maps = [(t, grid_of(m)) for t, m in bag["/map"]]
    start = json.loads((episode / "episode.json").read_text())["timing"]["started_unix_s"]
    epoch = round(start * 1e6) * 1000
    times = [(t - epoch) / 1e9 for t, _ in maps]
    assert times[0] == 0.0 and times[-1] == 12.0
    assert all(b - a >= 3.0 - 1e-9 for a, b in zip(times[:-2], times[1:-1])), times
    assert maps[-1][1] == load_map(episode / "final_map.yaml")
    for (_, a), (_, b) in zip(maps, maps[1:]):  # the merged map only grows: nothing known is forgotten
        assert not np.any((a.occ != -1) & (b.occ == -1)) and not np.any((a.occ == 1) & (b.occ != 1))
    assert len(bag["/frontiers"]) == len(maps)
    for (_, m), (_, markers) in zip(maps, bag["/frontiers"]):
        assert markers.markers[0].action == 3  # DELETEALL
        cubes = markers.markers[1]
        got = {(round((p.x - m.origin[0]) / m.resolution - 0.5), round((p.y - m.origin[1]) / m.resolution - 0.5))
               for p in cubes.points}
        r, c = np.nonzero(frontier_cells(m.occ))
        assert got == set(zip(c.tolist(), r.tolist())) and cubes.scale.x == pytest.approx(m.resolution)
    assert read_grid_map(out, "/map", last=True) == maps[-1][1]  # and ingest reads the exported bag back


def test_symbolic_decisions_give_the_working_map_targets_and_tubes(symbolic):
    ep, out = symbolic
    bag, types, conns = read_bag(out)
    folders = sorted((ep / "decisions").iterdir())
    assert folders, "the symbolic planner wrote no decisions/"
    decisions = [json.loads((d / "decision.json").read_text()) for d in folders]
    # the planner's working map on its own topic, one message per distinct map; /map stays the merged map
    working = [grid_of(m) for _, m in bag["/planner/map"]]
    distinct = []
    for d in folders:
        m = load_map(d / "map.npz")
        if not distinct or m != distinct[-1]:
            distinct.append(m)
    assert working == distinct and not latched(conns["/planner/map"])
    assert grid_of(bag["/map"][-1][1]) == load_map(ep / "final_map.yaml")
    assert [t for t, _ in bag["/targets"]] == [START_NS + round(d["t"] * 1e9) for d in decisions]
    last = {m.ns for m in bag["/targets"][-1][1].markers[1:]}
    assert {f"{rid}/{w}" for d in decisions for rid in d["chosen"] for w in "TF"} <= last
    # tubes: the robot is inside its step-k box at t_decision + k tau, until it is planned again
    traj = trajectory(ep)
    assert types["/tubes"] == "visualization_msgs/msg/MarkerArray" and len(bag["/tubes"]) == len(decisions)
    checked = 0
    for n, (d, (_, tubes)) in enumerate(zip(decisions, bag["/tubes"])):
        for marker in tubes.markers[1:]:
            rid = marker.ns.split("/")[0]
            pts = np.array([(p.x, p.y) for p in marker.points]).reshape(-1, 8, 2)  # 4 segments per box
            boxes = np.stack([pts[..., 0].min(1), pts[..., 0].max(1), pts[..., 1].min(1), pts[..., 1].max(1)], 1)
            later = [e["t"] for e in decisions[n + 1:] if rid in e["robots"]]
            s = traj[rid]
            for k, box in enumerate(boxes):
                t = d["t"] + k
                if later and t >= later[0] or t > s[-1, 0]:
                    break
                x, y = s[np.searchsorted(s[:, 0], t), 1:3]
                assert box[0] - 1e-9 <= x <= box[1] + 1e-9 and box[2] - 1e-9 <= y <= box[3] + 1e-9, (rid, k)
                checked += 1
    assert checked >= 4


def test_rounds_layout_times_from_events(episode, tmp_path):
    ep = tmp_path / "ep"
    shutil.copytree(episode, ep)
    rounds = [json.loads(x) for x in (ep / "events.jsonl").read_text().splitlines()]
    starts = {e["round"]: e["t"] for e in rounds if e["type"] == "round"}
    assert len(starts) >= 2
    final = load_map(ep / "final_map.yaml")
    for n in sorted(starts)[:2]:
        d = ep / "rounds" / f"{n:03d}"
        d.mkdir(parents=True, exist_ok=True)
        save_npz(final, d / "map.npz")
        (d / "round.json").write_text(json.dumps({"round": n, "chosen": {"R1": {"rank": 2, "target": [0, 1, 0, 1]}}}))
        (d / "targets.json").write_text(json.dumps({"robots": {"R1": [
            {"rank": 1, "T": [[5, 5], [6, 6]], "S": [[5, 5], [6, 6]], "F": [[5, 5], [6, 6]]},
            {"rank": 2, "T": [[0, 0], [1, 1]], "S": [[-1, -1], [2, 2]], "F": [[-2, -2], [3, 3]]}]}}))
    out = tmp_path / "r.mcap"
    assert run("export", ep, "-o", out, "--no-scan", "--start-time", "0").exit_code == 0
    bag, types, _ = read_bag(out)
    assert "/R1/scan" not in types
    assert [t / 1e9 for t, _ in bag["/targets"]] == [starts[n] for n in sorted(starts)[:2]]
    f_box = next(m for m in bag["/targets"][0][1].markers if m.ns == "R1/F")
    xs, ys = [p.x for p in f_box.points], [p.y for p in f_box.points]
    assert (min(xs), max(ys)) == (-2.0, 3.0) and f_box.type == 5


def test_bad_episode_existing_output_and_overwrite(episode, tmp_path):
    result = run("export", tmp_path, "-o", tmp_path / "x.mcap")
    assert result.exit_code == 2 and "episode.json" in result.output
    (tmp_path / "x.mcap").write_text("")
    result = run("export", episode, "-o", tmp_path / "x.mcap")
    assert result.exit_code == 2 and "exists already" in result.stderr and "--overwrite" in result.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["x.mcap"]
    result = run("export", episode, "-o", tmp_path / "x.mcap", "--start-time", "yesterday")
    assert result.exit_code == 2 and "--start-time" in result.stderr
    assert run("export", episode, "-o", tmp_path / "x.mcap", "--overwrite", "--no-scan").exit_code == 0
    assert (tmp_path / "x.mcap").stat().st_size > 0
    bagdir = tmp_path / "bagdir"
    assert run("export", episode, "-o", bagdir, "--no-scan").exit_code == 0
    assert run("export", episode, "-o", bagdir, "--no-scan", "--overwrite").exit_code == 0
    assert read_bag(bagdir)[0]["/map"]
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "keep.txt").write_text("mine")
    result = run("export", episode, "-o", tmp_path / "notabag", "--overwrite")
    assert result.exit_code == 2 and "not a rosbag2 bag" in result.stderr
    assert (tmp_path / "notabag" / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bagdir", "notabag", "x.mcap"]
