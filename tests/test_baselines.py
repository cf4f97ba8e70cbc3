"""The baselines of section IV-B: costmap, A*, pure pursuit, frontier clusters, the RRT detector, mean shift,
information gain, and both planners exploring a bundled arena end to end (symexp_cli.baselines)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import check_time_breakdown
from symexp_cli.baselines.costmap import Costmap, cost_to_all, plan_path
from symexp_cli.baselines.follower import lookahead_point, pure_pursuit
from symexp_cli.baselines.frontier import FrontierPlanner
from symexp_cli.baselines.rrt import RRTPlanner, RRTTree, information_gain, mean_shift
from symexp_cli.cli import main
from symexp_cli.maps.map_files import load_map

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"
RES = 0.05


def room_with_wall():
    """4 m x 2 m free, border occupied, a wall at x in [2.0, 2.1) from y = 0 to 1.5 (gap above)."""
    occ = np.zeros((40, 80), dtype=np.int8)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1
    occ[:30, 40:42] = 1
    return occ


def test_costmap_lethal_zone_and_inflation():
    occ = room_with_wall()
    cm = Costmap(occ, RES, (0.0, 0.0), radius=0.113)
    lethal_clearance = 0.113 + 0.03 + RES * math.sqrt(0.5)
    assert not cm.traversable[cm.clearance < lethal_clearance].any()
    assert cm.traversable[(cm.clearance >= lethal_clearance) & (occ == 0)].all()
    assert cm.cost[cm.clearance > 0.55].max() == 0.0
    inflated = (cm.clearance >= lethal_clearance) & (cm.clearance < 0.4)
    assert cm.cost[inflated].min() > 0 and cm.multiplier.min() == 1.0


def test_astar_goes_around_the_wall_without_cutting_corners():
    cm = Costmap(room_with_wall(), RES, (0.0, 0.0), radius=0.113)
    start, goal = np.array([1.0, 0.5]), (10, 60)                    # goal (3.025, 0.525)
    path = plan_path(cm, start, goal)
    assert path is not None
    assert path[:, 1].max() > 1.5                                    # over the wall through the gap
    for a, b in zip(path[1:-1], path[2:]):
        assert cm.segment_free(a, b)
    dist = cost_to_all(cm, start)
    length = np.sum(np.hypot(*np.diff(path, axis=0).T))
    assert length <= dist[goal] + 1e-9                               # cost >= geometric length
    blocked = room_with_wall()
    blocked[30:, 40:42] = 1                                          # close the gap
    assert plan_path(Costmap(blocked, RES, (0.0, 0.0), radius=0.113), start, goal) is None


def test_escape_from_the_lethal_zone():
    cm = Costmap(room_with_wall(), RES, (0.0, 0.0), radius=0.113)
    near_wall = np.array([1.87, 0.6])                                # 0.13 m from the wall: lethal
    r, c = cm.cell(near_wall)
    assert not cm.traversable[r, c]
    assert plan_path(cm, near_wall, (10, 20)) is not None


def test_mean_shift_finds_the_blobs():
    rng = np.random.default_rng(0)
    a = rng.normal([1.0, 1.0], 0.05, (40, 2))
    b = rng.normal([3.0, 2.0], 0.05, (25, 2))
    centres = mean_shift(np.concatenate([a, b]), bandwidth=0.3)
    assert len(centres) == 2
    assert np.allclose(centres[0], a.mean(axis=0), atol=0.03)       # the bigger blob ranks first
    assert np.allclose(centres[1], b.mean(axis=0), atol=0.03)


def test_information_gain_counts_unknown_area():
    occ = np.zeros((40, 40), dtype=np.int8)
    occ[:, 20:] = -1
    gain = information_gain(occ, RES, (0.0, 0.0), np.array([[1.0, 1.0], [0.3, 1.0]]), radius=0.5)
    assert gain[0] == pytest.approx(math.pi * 0.25 / 2, rel=0.08)  # half the disc is unknown
    assert gain[1] == 0.0


@pytest.mark.parametrize("angle", [0.0, 0.3, -0.5, 2.5, -3.0])
def test_pure_pursuit_respects_the_input_bounds(angle):
    lower, upper = np.array([-0.22, -0.11]), np.array([0.22, 0.11])
    target = np.array([1.0 + 0.4 * math.cos(angle), 1.0 + 0.4 * math.sin(angle)])
    u, turning = pure_pursuit("unicycle", np.array([1.0, 1.0, 0.0]), target, 5.0, lower, upper, 1.0)
    assert np.all(u >= lower - 1e-12) and np.all(u <= upper + 1e-12)
    assert turning == (abs(angle) > math.pi / 4)
    if turning:
        assert u[0] == 0.0 and np.sign(u[1]) == np.sign(angle)
    else:
        assert u[0] > 0 and abs(u[1]) <= 0.11 + 1e-12
    lo, hi = np.array([-0.22, -0.22]), np.array([0.22, 0.22])
    v, _ = pure_pursuit("omni", np.array([1.0, 1.0]), target, 5.0, lo, hi, 1.0)
    assert np.all(np.abs(v) <= 0.22 + 1e-12) and np.abs(v).max() == pytest.approx(0.22)
    assert math.atan2(v[1], v[0]) == pytest.approx(math.atan2(*(target - 1.0)[::-1]))
    near, _ = pure_pursuit("omni", np.array([1.0, 1.0]), target, 0.05, lo, hi, 1.0)
    assert np.hypot(*near) == pytest.approx(0.05)                    # no overshoot of the goal


def test_lookahead_point_lies_on_the_path_at_the_lookahead():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    p, j = lookahead_point(path, 0, np.array([0.8, 0.1]), 0.5)
    assert j == 1 and p[0] == pytest.approx(1.0) and np.hypot(*(p - [0.8, 0.1])) == pytest.approx(0.5)
    end, _ = lookahead_point(path, 0, np.array([1.0, 0.9]), 0.5)
    assert np.allclose(end, [1.0, 1.0])


def test_rrt_detector_finds_the_frontier_and_local_trees_restart():
    occ = np.full((40, 40), -1, dtype=np.int8)
    occ[:, :20] = 0                               # x < 1 known free, x >= 1 unknown
    rng = np.random.default_rng(0)
    extent = (0.0, 2.0, 0.0, 2.0)
    samples = np.ascontiguousarray(rng.uniform(0.0, 2.0, (300, 2)))
    tree = RRTTree(np.array([0.5, 1.0]), extent, eta=0.5, bucket=0.1, local=False)
    found = tree.grow(occ, RES, (0.0, 0.0), samples)
    assert len(found) > 10 and np.all(np.abs(found[:, 0] - 1.0) < RES + 1e-9)
    assert tree.n > 10 and np.all(tree.V[:tree.n, 0] < 1.0)
    local = RRTTree(np.array([0.5, 1.0]), extent, eta=0.5, bucket=0.1, local=True)
    local.grow(occ, RES, (0.0, 0.0), samples, robot_xy=np.array([0.3, 0.3]))
    assert local.n < tree.n


def test_planner_parameters_are_checked_and_recorded():
    with pytest.raises(ValueError, match="unknown"):
        FrontierPlanner(lookahead=1.0)
    rrt = RRTPlanner(info_multiplier=3.0)
    assert rrt.params["info_radius_m"] == 1.0 and rrt.params["bandwidth_m"] == 0.3
    assert rrt.params["hysteresis_radius_m"] == 3.0 and rrt.params["hysteresis_gain"] == 2.0


@pytest.mark.parametrize("planner", ["frontier", "rrt"])
def test_baselines_explore_the_rooms_and_report_collisions(tmp_path, planner):
    out = tmp_path / planner
    result = CliRunner().invoke(main, ["simulate", str(ROOMS), "--team", str(PAPER3), "--planner", planner,
                                       "--seed", "1", "-o", str(out), "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["termination"] == "complete"
    episode = json.loads((out / "episode.json").read_text())
    m = episode["metrics"]
    assert m["explored_fraction"] > 0.97
    assert isinstance(m["robot_obstacle_collisions"], int) and isinstance(m["robot_robot_collisions"], int)
    assert summary["robot_robot_collisions"] == m["robot_robot_collisions"]
    assert m["rounds"] >= 1 and len(m["planning_s"]) == m["rounds"]
    assert set(m["path_length_m"]) == {"R1", "R2", "R3"} and min(m["path_length_m"].values()) > 0
    assert episode["inputs"]["planner"] == planner and episode["inputs"]["planner_params"]
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    collisions = [e for e in events if e["type"] == "collision"]
    assert len(collisions) == m["robot_obstacle_collisions"] + m["robot_robot_collisions"]
    assert any(e["type"] == "assignment" for e in events) and events[-1]["type"] == "termination"
    final = load_map(out / "final_map.yaml")
    assert (np.asarray(final.occ) == 0).sum() > 0.97 * 6914
    # The monitor never reports a footprint inside an obstacle: contacts stop robots where they begin.
    assert m["min_clearance_m"] >= -1e-9 and m["min_separation_m"] >= 0.226 - 1e-9
    check_time_breakdown(out, exact=False)
    assert m["time_breakdown_mean_s"]["waiting"] == 0 and episode["inputs"]["stopping_rule"]["min_frontier_m"] == 0.5
