"""`symexp ingest BAG`: an OccupancyGrid from a ROS1 bag, a rosbag2 folder (sqlite3, MCAP) or a bare .mcap
gives the same map (digest) as the YAML + PGM that ROS1 map_saver writes from the same message."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rosbags")

from symexp_cli.cli import main  # noqa: E402
from symexp_cli.maps.map_files import load_map  # noqa: E402
from symexp_cli.ros.bags import classify_grid  # noqa: E402
from symexp_cli.ros.messages import BagWriter, header, message, stamp  # noqa: E402

GRID = "nav_msgs/msg/OccupancyGrid"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def sample_grid(rows=23, cols=31, seed=3) -> np.ndarray:
    """OccupancyGrid data (row 0 = lowest y) with every value class: -1, 0, 100 and costs in between."""
    rng = np.random.default_rng(seed)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(rows, cols), p=[0.3, 0.5, 0.2])
    data[0, :8] = [1, 24, 25, 26, 64, 65, 99, -7]
    data[-1, 0] = 100  # top-left: checks the row order against the image
    return data


def grid_msg(ts, data, t, resolution=0.05, origin=(-3.2, 1.5), yaw=0.0):
    rows, cols = data.shape
    q = message(ts, "geometry_msgs/msg/Quaternion", z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    pose = message(ts, "geometry_msgs/msg/Pose",
                   position=message(ts, "geometry_msgs/msg/Point", x=origin[0], y=origin[1]), orientation=q)
    info = message(ts, "nav_msgs/msg/MapMetaData", map_load_time=stamp(ts, t), resolution=resolution,
                   width=cols, height=rows, origin=pose)
    return message(ts, GRID, header=header(ts, t), info=info, data=data.reshape(-1).astype(np.int8))


def write_bag(path, grids, topic="/map", storage="mcap", extra=()):
    with BagWriter(path, storage=storage) as bag:
        bag.add(topic, GRID)
        for t, data, kw in grids:
            bag.write(topic, t, grid_msg(bag.ts, data, t, **kw))
        for name, msgtype, msg_fn in extra:
            bag.add(name, msgtype)
            bag.write(name, 0.5, msg_fn(bag.ts))


def map_saver(data, resolution, origin, yaw, stem):
    """What ROS1 noetic map_saver (map_server/src/map_saver.cpp) writes, defaults --occ 65 --free 25:
    P5 with 254 for 0 <= v <= 25, 0 for v >= 65, else 205, top image row = highest y; the YAML printed
    with %f and thresholds 0.65 / 0.196."""
    rows, cols = data.shape
    res32 = float(np.float32(resolution))
    pixels = np.full(data.shape, 205, dtype=np.uint8)
    pixels[(data >= 0) & (data <= 25)] = 254
    pixels[data >= 65] = 0
    stem.with_suffix(".pgm").write_bytes(
        b"P5\n# CREATOR: map_saver.cpp %.3f m/pix\n%d %d\n255\n" % (res32, cols, rows) + pixels[::-1].tobytes())
    stem.with_suffix(".yaml").write_text(
        "image: %s\nresolution: %f\norigin: [%f, %f, %f]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n\n"
        % (stem.name + ".pgm", res32, origin[0], origin[1], yaw))
    return stem.with_suffix(".yaml")


def digest_of(*args):
    result = run("ingest", *args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)["digest"]


@pytest.mark.parametrize("name,storage", [("run.bag", "mcap"), ("run.mcap", "mcap"), ("run2", "mcap"),
                                          ("run3", "sqlite3")])
def test_bag_digest_equals_map_saver_yaml(tmp_path, name, storage):
    data = sample_grid()
    bag = tmp_path / name
    write_bag(bag, [(1.0, data, {})], storage=storage)
    saved = map_saver(data, 0.05, (-3.2, 1.5), 0.0, tmp_path / "saved")
    d_bag = digest_of(bag, "--topic", "/map", "-o", tmp_path / "bag.npz")
    d_yaml = digest_of(saved, "-o", tmp_path / "yaml.npz")
    assert d_bag == d_yaml
    m = load_map(tmp_path / "bag.npz")
    assert m == load_map(saved)
    assert m.resolution == 0.05 and m.origin == (-3.2, 1.5)
    assert m.occ[-1, 0] == 1 and m.occ[0, :8].tolist() == [0, 0, 0, -1, -1, 1, 1, -1]
    # either threshold rule of the YAML path reads map_saver's image the same way
    assert digest_of(saved, "--threshold-rule", "nav2", "-o", tmp_path / "n.npz") == d_bag


def test_classify_matches_map_saver_then_map_server_for_every_value(tmp_path):
    values = np.arange(-128, 128, dtype=np.int16).astype(np.int8).reshape(16, 16)
    saved = map_saver(values, 0.1, (0.0, 0.0), 0.0, tmp_path / "all")
    assert np.array_equal(classify_grid(values), load_map(saved).occ)


def test_choose_message_by_time_or_last_and_list(tmp_path):
    a, b = sample_grid(seed=1), sample_grid(seed=2)
    bag = tmp_path / "two.mcap"
    write_bag(bag, [(10.0, a, {}), (20.0, b, {})])
    out = run("ingest", bag, "--list", "--json")
    assert out.exit_code == 0, out.output
    assert json.loads(out.stdout)["topics"] == [{"topic": "/map", "type": GRID, "count": 2}]
    assert run("ingest", bag, "--list").stdout == "/map\t2\n"
    one = run("ingest", bag, "-o", tmp_path / "x.npz")
    assert one.exit_code == 2 and "2 messages on '/map'" in one.output
    assert run("ingest", bag, "--last", "-o", tmp_path / "last.npz").exit_code == 0
    assert np.array_equal(load_map(tmp_path / "last.npz").occ, classify_grid(b))
    assert run("ingest", bag, "--time", "9.5", "-o", tmp_path / "t.npz").exit_code == 0   # 0 = first message
    assert np.array_equal(load_map(tmp_path / "t.npz").occ, classify_grid(a))
    assert run("ingest", bag, "--time", "10", "-o", tmp_path / "t2.npz").exit_code == 0
    assert np.array_equal(load_map(tmp_path / "t2.npz").occ, classify_grid(b))


def test_yaw_refused_like_the_yaml_path(tmp_path):
    bag = tmp_path / "yaw.mcap"
    write_bag(bag, [(1.0, sample_grid(), {"yaw": 0.3})])
    refused = run("ingest", bag, "-o", tmp_path / "m.npz")
    assert refused.exit_code == 2 and "yaw" in refused.output and str(bag) in refused.output
    assert not (tmp_path / "m.npz").exists()
    assert run("ingest", bag, "--ignore-yaw", "-o", tmp_path / "m.npz").exit_code == 0


def one_line_error(result, path):
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0], result.output
    return lines[0]


def test_bad_bags_exit_2_with_one_line(tmp_path):
    bag = tmp_path / "good.bag"
    twist = ("/cmd_vel", "geometry_msgs/msg/Twist", lambda ts: message(ts, "geometry_msgs/msg/Twist"))
    write_bag(bag, [(1.0, sample_grid(), {})], extra=[twist])
    raw = bag.read_bytes()
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(raw[: len(raw) // 2])
    assert "cannot read bag" in one_line_error(run("ingest", truncated, "-o", tmp_path / "a.npz"), truncated)
    mcap = tmp_path / "good.mcap"
    write_bag(mcap, [(1.0, sample_grid(), {})])
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[:300])
    one_line_error(run("ingest", cut, "-o", tmp_path / "b.npz"), cut)
    line = one_line_error(run("ingest", bag, "--topic", "/nope", "-o", tmp_path / "c.npz"), bag)
    assert "no topic '/nope'" in line and "/map" in line
    line = one_line_error(run("ingest", bag, "--topic", "/cmd_vel", "-o", tmp_path / "d.npz"), bag)
    assert "geometry_msgs/msg/Twist" in line
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"not a bag at all\n" * 10)
    one_line_error(run("ingest", garbage, "-o", tmp_path / "e.npz"), garbage)
    assert not any(p.suffix == ".npz" for p in tmp_path.iterdir())
