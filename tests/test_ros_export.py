"""`symexp export`: simulate -> export -> read back with rosbags gives the same trajectory and maps."""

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

from symexp_cli.cli import main  # noqa: E402
from symexp_cli.maps.map_files import load_map, save_npz  # noqa: E402
from symexp_cli.maps.occupancy import OccupancyMap  # noqa: E402
from symexp_cli.ros.bags import message_resolution, read_grid_map  # noqa: E402
from symexp_cli.ros.messages import yaw_of  # noqa: E402
from symexp_cli.sim.sensing import cast_rays  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ROOMS = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
DUO = REPO / "configs" / "teams" / "duo.yaml"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "ep"
    result = run("simulate", ROOMS, "--team", DUO, "--planner", "frontier", "--max-time", "12", "-o", out)
    assert result.exit_code == 0, result.output
    return out


def read_bag(path):
    """{topic: [(t_ns, msg)]} of a bag, and the message types."""
    out, types = {}, {}
    with AnyReader([Path(path)]) as reader:
        for c in reader.connections:
            types[c.topic] = c.msgtype
        for c, t, raw in reader.messages():
            out.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
    return out, types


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


@pytest.mark.parametrize("name", ["ep.mcap", "ep_dir", "ep.bag"])
def test_round_trip_trajectory_and_final_map(episode, tmp_path, name):
    out = tmp_path / name
    result = run("export", episode, "-o", out, "--json")
    assert result.exit_code == 0, result.output
    assert out.is_dir() == (name == "ep_dir")
    bag, types = read_bag(out)
    traj = trajectory(episode)
    assert set(traj) == {"R1", "R2"}
    assert types["/map"] == "nav_msgs/msg/OccupancyGrid" and types["/tf"] == "tf2_msgs/msg/TFMessage"
    assert types["/R1/scan"] == "sensor_msgs/msg/LaserScan" and types["/R2/cmd_vel"] == "geometry_msgs/msg/Twist"
    for rid, s in traj.items():
        odom = bag[f"/{rid}/odom"]
        assert len(odom) == len(s)
        got = np.array([[t / 1e9, m.pose.pose.position.x, m.pose.pose.position.y, yaw_of(m.pose.pose.orientation)]
                        for t, m in odom])
        assert np.array_equal(got[:, :3], s[:, :3])
        assert np.allclose(np.angle(np.exp(1j * (got[:, 3] - s[:, 3]))), 0.0, atol=1e-12)
        assert all(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 == pytest.approx(t / 1e9) for t, m in odom)
        cmd = np.array([[m.linear.x, m.linear.y, m.angular.z] for _, m in bag[f"/{rid}/cmd_vel"]])
        if rid == "R1":  # unicycle: the recorded input
            assert np.array_equal(cmd[:, 0], s[:, 4]) and np.array_equal(cmd[:, 2], s[:, 5])
        else:  # omni: the achieved velocity, whose norm the trajectory records as v (no contact here)
            assert np.allclose(np.hypot(cmd[:-1, 0], cmd[:-1, 1]), s[:-1, 4], atol=0.011)
            assert np.allclose((s[1:, 1:3] - s[:-1, 1:3]), cmd[:-1, :2], atol=1e-12)
        assert np.all(cmd[-1] == 0)
    tf = bag["/tf"]
    assert len(tf) == len(traj["R1"]) and {x.child_frame_id for x in tf[-1][1].transforms} == {"R1/base_link",
                                                                                              "R2/base_link"}
    final_t, final = bag["/map"][-1]
    assert final_t / 1e9 == traj["R1"][-1, 0]
    assert grid_of(final) == load_map(episode / "final_map.yaml")
    # the lidar: re-cast on the true map at the recorded pose; no return closer than the robot's radius
    world = load_map(ROOMS)
    t, scan = bag["/R1/scan"][3]
    s = traj["R1"][3]
    expect = cast_rays(world.occ, world.resolution, world.origin, s[1:4], 360, 8.0).astype(np.float32)
    assert np.array_equal(np.asarray(scan.ranges), expect) and scan.header.frame_id == "R1/base_link"
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360) and np.nanmin(expect) > 0.113


def test_decisions_layout_maps_and_targets(episode, tmp_path):
    ep = tmp_path / "ep"
    shutil.copytree(episode, ep)
    final = load_map(ep / "final_map.yaml")
    maps = []
    for k, (step, t) in enumerate([(0, 0.0), (4, 4.0)]):
        occ = final.occ.copy()
        occ[: 10 * (k + 1)] = -1
        m = OccupancyMap(occ, final.resolution, final.origin)
        maps.append(m)
        d = ep / "decisions" / f"{k:04d}"
        d.mkdir(parents=True)
        save_npz(m, d / "map.npz")
        chosen = {"R1": {"rank": 1, "target": [1.0, 1.2, 2.0, 2.2], "T": [[1.0, 2.0], [1.2, 2.2]],
                         "S": [[0.8, 1.8], [1.4, 2.4]], "F": [[0.5, 1.5], [1.7, 2.7]]}} if k == 0 else \
            {"R2": {"rank": None, "target": [3.0, 3.2, 1.0, 1.2]}}   # the second decision is for R2 only
        (d / "decision.json").write_text(json.dumps({"decision": k, "step": step, "t": t, "robots": list(chosen),
                                                     "chosen": chosen}))
        (d / "targets.json").write_text("{}")
    out = tmp_path / "d.mcap"
    assert run("export", ep, "-o", out).exit_code == 0
    bag, _ = read_bag(out)
    grids = bag["/map"]
    assert [t for t, _ in grids[:2]] == [0, 4_000_000_000]
    assert [grid_of(g) for _, g in grids[:2]] == maps
    assert read_grid_map(out, "/map", time_s=0.5) == maps[0]     # and ingest reads the exported bag back
    markers = bag["/targets"]
    assert [t for t, _ in markers] == [0, 4_000_000_000]
    assert sorted(m.ns for m in markers[0][1].markers[1:]) == ["R1/F", "R1/S", "R1/T"]
    ms = markers[1][1].markers
    assert ms[0].action == 3  # DELETEALL, then one line strip per box of every robot's latest choice
    assert sorted(m.ns for m in ms[1:]) == ["R1/F", "R1/S", "R1/T", "R2/T"]
    t_box = next(m for m in ms if m.ns == "R1/T")
    assert [(p.x, p.y) for p in t_box.points] == [(1.0, 2.0), (1.2, 2.0), (1.2, 2.2), (1.0, 2.2), (1.0, 2.0)]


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
    assert run("export", ep, "-o", out, "--no-scan").exit_code == 0
    bag, types = read_bag(out)
    assert "/R1/scan" not in types
    assert [t / 1e9 for t, _ in bag["/targets"]] == [starts[n] for n in sorted(starts)[:2]]
    f_box = next(m for m in bag["/targets"][0][1].markers if m.ns == "R1/F")
    assert (f_box.points[0].x, f_box.points[2].y) == (-2.0, 3.0)


def test_bad_episode_and_existing_output(episode, tmp_path):
    result = run("export", tmp_path, "-o", tmp_path / "x.mcap")
    assert result.exit_code == 2 and "episode.json" in result.output
    (tmp_path / "x.mcap").write_text("")
    result = run("export", episode, "-o", tmp_path / "x.mcap")
    assert result.exit_code == 2 and "exists already" in result.output
    assert [p.name for p in tmp_path.iterdir()] == ["x.mcap"]


def test_symbolic_episode_decisions_round_trip(tmp_path):
    """The symbolic planner's own decisions/NNNN/ folders: one /map and one /targets per decision, at its t."""
    ep = tmp_path / "sym"
    result = run("simulate", ROOMS, "--team", DUO, "--planner", "symbolic", "--max-time", "6", "-o", ep)
    assert result.exit_code == 0, result.output
    folders = sorted((ep / "decisions").iterdir())
    assert folders, "the symbolic planner wrote no decisions/"
    decisions = [json.loads((d / "decision.json").read_text()) for d in folders]
    out = tmp_path / "sym.mcap"
    assert run("export", ep, "-o", out).exit_code == 0
    bag, _ = read_bag(out)
    assert [t for t, _ in bag["/targets"]] == [round(d["t"] * 1e9) for d in decisions]
    grids = [grid_of(g) for _, g in bag["/map"]]
    assert grids[:-1] == [load_map(d / "map.npz") for d in folders]
    assert grids[-1] == load_map(ep / "final_map.yaml")
    last = {m.ns for m in bag["/targets"][-1][1].markers[1:]}
    assert {f"{rid}/T" for d in decisions for rid in d["chosen"]} <= last
