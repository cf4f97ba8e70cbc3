"""The simulator: lidar and map update, true dynamics, contacts and their counting, the safety monitor,
determinism, the episode folder and start validation (symexp_cli.sensing, symexp_cli.simulation)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.errors import InputError
from symexp_cli.experiments.planners import PLANNERS, get_planner
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.maps.raster import distance_to_obstacles
from symexp_cli.robots.team import load_team, team_from_dict
from symexp_cli.sim.episode import run_episode
from symexp_cli.sim.episode_files import prepare_episode_dir
from symexp_cli.sim.monitor import SafetyMonitor
from symexp_cli.sim.sensing import cast_rays, measure, solid_cells, update_map
from symexp_cli.sim.starts import validate_starts
from symexp_cli.sim.world import Simulator

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"


def box_world(width=4.0, height=3.0, res=0.05, origin=(0.0, 0.0)):
    """A free rectangle with a one-cell occupied border."""
    rows, cols = int(round(height / res)), int(round(width / res))
    occ = np.zeros((rows, cols), dtype=np.int8)
    occ[0, :] = occ[-1, :] = 1
    occ[:, 0] = occ[:, -1] = 1
    return OccupancyMap(occ, res, origin)


def robot_file(tmp_path, name, disturbance=None, **changes):
    data = yaml.safe_load((ROBOTS / name).read_text())
    if disturbance is not None:
        data["disturbance"] = disturbance
    data.update(changes)
    path = tmp_path / f"{Path(name).stem}_{len(list(tmp_path.iterdir()))}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def make_team(tmp_path, starts, still=True, names=None):
    """A team of omni robots (or the given robot files) at ``starts``; ``still``: no disturbance."""
    names = names or ["r2_omni.yaml"] * len(starts)
    robots = []
    for k, (name, start) in enumerate(zip(names, starts)):
        n = 3 if "unicycle" in name else 2
        f = robot_file(tmp_path, name, disturbance=[0.0] * n if still else None)
        robots.append({"id": f"R{k + 1}", "robot": f, "start": list(start)})
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump({"robots": robots}))
    return load_team(path)


class Scripted:
    """A planner replaying ``script(step, poses) -> inputs or None`` (None: done)."""

    name = "scripted"

    def __init__(self, script):
        self.script = script

    def reset(self, team, world, rng, episode_dir):
        self.world = world

    def act(self, step, merged_map, poses):
        inputs = self.script(step, poses)
        if inputs is None:
            return [np.zeros(2)] * len(poses), True, {}
        return inputs, False, {"round": 1 + step // 10, "planning_s": 0.0}


# --------------------------------------------------------------------------------------------------- sensing
@pytest.mark.parametrize("origin", [(0.0, 0.0), (-1.3, 2.05)])
def test_ray_in_empty_box_hits_wall_at_the_right_distance(origin):
    world = box_world(origin=origin)
    ox, oy = origin
    pose = (ox + 1.02, oy + 1.51, 0.0)
    r = cast_rays(world.occ, world.resolution, world.origin, pose, beams=8, max_range=8.0)
    # Inner faces of the border: x = ox + 0.05 and ox + 3.95, y = oy + 0.05 and oy + 2.95.
    assert r[0] == pytest.approx(3.95 - 1.02, abs=1e-9)      # +x
    assert r[2] == pytest.approx(2.95 - 1.51, abs=1e-9)      # +y
    assert r[4] == pytest.approx(1.02 - 0.05, abs=1e-9)      # -x
    assert r[6] == pytest.approx(1.51 - 0.05, abs=1e-9)      # -y
    # 45 degrees: the +y face (1.44 m away) comes first, at 1.44 * sqrt(2).
    assert r[1] == pytest.approx(1.44 * math.sqrt(2), abs=1e-9)


def test_rays_respect_range_and_row_zero_is_lowest_y():
    res = 0.1
    occ = np.zeros((30, 10), dtype=np.int8)
    occ[25, :] = 1                      # a wall at y in [2.5, 2.6): near the *top* of the image, row 25
    r = cast_rays(occ, res, (0.0, 0.0), (0.55, 0.55, 0.0), beams=4, max_range=8.0)
    assert r[1] == pytest.approx(2.5 - 0.55)           # +y beam hits row 25
    assert math.isinf(r[3])                            # -y beam leaves the grid: no hit
    short = cast_rays(occ, res, (0.0, 0.0), (0.55, 0.55, 0.0), beams=4, max_range=1.0)
    assert math.isinf(short[1])
    own = np.full(occ.shape, -1, dtype=np.int8)
    ranges, hits = measure(short, 0.0, 1.0, None)
    update_map(own, res, (0.0, 0.0), (0.55, 0.55, 0.0), ranges, hits)
    column = own[:, 5]
    assert np.all(column[5:15] == 0) and np.all(column[16:] == -1)  # free up to 1 m, nothing beyond


def test_map_update_marks_free_then_occupied_and_nothing_beyond():
    res = 0.1
    true = np.zeros((10, 20), dtype=np.int8)
    true[:, 12] = 1
    true[:, 16] = 1
    own = np.full(true.shape, -1, dtype=np.int8)
    pose = (0.35, 0.55, 0.0)
    r = cast_rays(true, res, (0.0, 0.0), pose, beams=1, max_range=8.0)
    ranges, hits = measure(r, 0.0, 8.0, None)
    assert hits[0] and r[0] == pytest.approx(1.2 - 0.35)
    update_map(own, res, (0.0, 0.0), pose, ranges, hits)
    row = own[5]
    assert np.all(row[3:12] == 0)        # free along the ray
    assert row[12] == 1                   # occupied at the hit cell
    assert np.all(row[13:] == -1)         # nothing beyond
    assert np.all(row[:3] == -1)          # nothing behind the sensor
    # Free wins: an occupied mark (a noisy reading's, maybe) gives way to a ray that certainly crossed the
    # cell, and a free cell stays free where a later reading would put a hit.
    own[5, 8] = 1
    own[5, 12] = 0
    update_map(own, res, (0.0, 0.0), pose, ranges, hits)
    assert own[5, 8] == 0 and own[5, 12] == 0


def test_unknown_cells_of_the_true_map_reflect_and_noise_is_seeded():
    true = np.zeros((10, 20), dtype=np.int8)
    true[:, 10] = -1
    r = cast_rays(true, 0.1, (0.0, 0.0), (0.25, 0.55, 0.0), beams=1)
    assert r[0] == pytest.approx(0.75)
    a = measure(np.full(50, 2.0), 0.05, 8.0, np.random.default_rng(1))[0]
    b = measure(np.full(50, 2.0), 0.05, 8.0, np.random.default_rng(1))[0]
    assert np.array_equal(a, b) and 0.0 < np.std(a) < 0.1


def test_monitor_and_collision_distance_agree():
    world = load_map(ROOMS)
    monitor = SafetyMonitor(world)
    obstacle = solid_cells(world.occ)
    rng = np.random.default_rng(7)
    pts = np.stack([rng.uniform(-0.2, 5.2, 3000), rng.uniform(-0.2, 4.2, 3000)], axis=1)
    exact = monitor.distance(pts)
    fast = distance_to_obstacles(obstacle, world.resolution, world.origin, pts, window=5.0)
    assert np.allclose(exact, fast, atol=1e-12)
    # Spot check against brute force over every obstacle square.
    rows, cols = np.nonzero(obstacle)
    lo = np.stack([world.origin[0] + cols * world.resolution, world.origin[1] + rows * world.resolution], 1)
    for p in pts[:50]:
        d = np.maximum(np.maximum(lo - p, 0.0), p - (lo + world.resolution))
        inside = world.extent[0] < p[0] < world.extent[1] and world.extent[2] < p[1] < world.extent[3]
        brute = min(np.sqrt((d ** 2).sum(axis=1)).min(), min(p[0] - world.extent[0], world.extent[1] - p[0],
                                                            p[1] - world.extent[2], world.extent[3] - p[1]))
        assert monitor.distance(p[None])[0] == pytest.approx(max(brute, 0.0) if inside else 0.0, abs=1e-12)


# -------------------------------------------------------------------------------------------------- dynamics
def test_disturbance_stays_within_its_bound(tmp_path):
    team = make_team(tmp_path, [(2.0, 1.5, 0.3)], still=False, names=["r1_unicycle.yaml"])
    world = box_world(20.0, 20.0)
    rng = np.random.default_rng(3)
    sim = Simulator(world, team, None, rng, rng)
    robot = team.robots[0].robot
    u = np.array([0.2, 0.1])
    errs = []
    for _ in range(300):
        sim.poses = np.array([[10.0, 10.0, rng.uniform(-3, 3)]])
        nominal = robot.model.post(sim.poses[:, :3], u[None], robot.sampling_time)[0]
        errs.append(sim.propose([u])[0] - nominal)
    errs = np.array(errs)
    errs[:, 2] = (errs[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.all(np.abs(errs) <= robot.disturbance + 1e-12)
    assert np.all(np.abs(errs).max(axis=0) > 0.8 * robot.disturbance)  # uniform: it does use the bound


# ------------------------------------------------------------------------------------------------ collisions
def test_robot_driven_into_a_wall_stops_and_counts_once_per_contact(tmp_path):
    world = box_world()
    team = make_team(tmp_path, [(3.5, 1.5)])
    rng = np.random.default_rng(0)
    sim = Simulator(world, team, None, rng, rng)
    push, back = [np.array([0.22, 0.0])], [np.array([-0.22, 0.0])]
    events = 0
    for _ in range(8):
        out = sim.step(push)
        events += len(out.obstacle_events)
    r = team.robots[0].radius
    assert events == 1
    assert sim.poses[0, 0] == pytest.approx(3.95 - r, abs=1e-4) and sim.poses[0, 0] <= 3.95 - r
    assert out.min_clearance[0] >= 0.0
    for _ in range(2):                # back off well beyond the release distance, then hit again
        sim.step(back)
    for _ in range(4):
        events += len(sim.step(push).obstacle_events)
    assert events == 2


def test_two_robots_driven_into_each_other_count_one_event(tmp_path):
    world = box_world()
    team = make_team(tmp_path, [(1.5, 1.5), (2.5, 1.5)])
    rng = np.random.default_rng(0)
    sim = Simulator(world, team, None, rng, rng)
    pair_events, obstacle_events, seps = 0, 0, []
    for _ in range(6):
        out = sim.step([np.array([0.22, 0.0]), np.array([-0.22, 0.0])])
        pair_events += len(out.pair_events)
        obstacle_events += len(out.obstacle_events)
        seps.append(out.min_separation)
    contact = 2 * team.robots[0].radius
    assert pair_events == 1 and obstacle_events == 0
    assert min(seps) >= contact - 1e-12 and min(seps) == pytest.approx(contact, abs=1e-4)
    assert sim.poses[0, 0] == pytest.approx(2.0 - contact / 2, abs=1e-4)


def test_episode_counts_collisions_and_monitors_separation(tmp_path):
    world = box_world()
    team = make_team(tmp_path, [(1.5, 1.5), (2.5, 1.5)])
    planner = Scripted(lambda k, poses: None if k >= 12 else [np.array([0.22, 0.0]), np.array([-0.22, 0.02])])
    ep = prepare_episode_dir(tmp_path / "ep")
    out = run_episode(world, team, planner, ep, seed=0)
    m = out["metrics"]
    assert m["termination"] == "complete" and m["exploration_time_s"] == 12.0
    assert m["robot_robot_collisions"] == 1 and m["robot_obstacle_collisions"] == 0
    assert m["min_separation_m"] == pytest.approx(0.226, abs=1e-4)
    assert m["min_separation_inf_m"] <= m["min_separation_m"] + 1e-12
    assert m["rounds"] == 2 and len(m["synthesis_s"]) == 2
    kinds = [json.loads(line).get("kind") for line in (ep / "events.jsonl").read_text().splitlines()]
    assert kinds.count("robot_robot") == 1


# ------------------------------------------------------------------------------------- episodes and starts
def test_same_seed_same_episode_and_the_folder_is_complete(tmp_path):
    world = load_map(ROOMS)
    team = load_team(PAPER3)
    first = prepare_episode_dir(tmp_path / "a")
    second = prepare_episode_dir(tmp_path / "b")
    third = prepare_episode_dir(tmp_path / "c")
    run_episode(world, team, get_planner("frontier"), first, seed=4, max_time=40.0, world_path=ROOMS)
    run_episode(world, team, get_planner("frontier"), second, seed=4, max_time=40.0, world_path=ROOMS)
    run_episode(world, team, get_planner("frontier"), third, seed=5, max_time=40.0, world_path=ROOMS)
    for name in ("trajectory.csv", "final_map.pgm", "final_map.yaml"):
        assert (first / name).read_bytes() == (second / name).read_bytes(), name

    def events(folder):  # the same but for the wall-clock fields (a decision's latency)
        return [{k: v for k, v in json.loads(line).items() if k not in ("latency_s", "planning_s")}
                for line in (folder / "events.jsonl").read_text().splitlines()]
    assert events(first) == events(second) and any("latency_s" in line for line in
                                                   (first / "events.jsonl").read_text().splitlines())
    assert (first / "trajectory.csv").read_bytes() != (third / "trajectory.csv").read_bytes()
    for name in ("episode.json", "trajectory.csv", "events.jsonl", "final_map.yaml", "final_map.pgm", "episode.png"):
        assert (first / name).is_file(), name
    assert not (first / "decisions").exists()  # the frontier planner writes no decisions
    assert (first / "episode.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (first / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,robot,x,y,theta,v,omega,vx,vy"
    final = load_map(first / "final_map.yaml")
    assert final.shape == world.shape and final.origin == world.origin
    episode = json.loads((first / "episode.json").read_text())
    assert episode["inputs"]["world"]["digest"] == world.digest and episode["inputs"]["seed"] == 4
    assert episode["inputs"]["team"]["contents"]["robots"][0]["id"] == "R1"
    assert {"symexp", "numpy"} <= set(episode["versions"])
    m = episode["metrics"]
    for key in ("exploration_time_s", "explored_fraction", "explored_area_m2", "coverage_over_time",
                "robot_obstacle_collisions", "robot_robot_collisions", "min_clearance_m", "min_separation_m",
                "min_separation_inf_m", "path_length_m", "rounds", "synthesis_s", "termination"):
        assert key in m, key
    fractions = [f for _, f in m["coverage_over_time"]]
    assert fractions == sorted(fractions) and 0.0 < fractions[-1] <= 1.0
    assert m["explored_area_m2"] == pytest.approx(m["explored_fraction"] * 6914 * 0.05 ** 2, rel=1e-6)


def test_start_validation_errors(tmp_path):
    world = box_world()
    team = make_team(tmp_path, [(1.0, 1.0), (2.0, 1.0)])
    with pytest.raises(InputError, match="inside an obstacle"):
        validate_starts(world, team, {"R1": np.array([0.12, 1.0, 0.0]), "R2": np.array([2.0, 1.0, 0.0])}, "p.yaml")
    with pytest.raises(InputError, match="inside an obstacle"):
        validate_starts(world, team, {"R1": np.array([-1.0, 1.0, 0.0]), "R2": np.array([2.0, 1.0, 0.0])}, "p.yaml")
    with pytest.raises(InputError, match=r"closer than d_ij"):
        validate_starts(world, team, {"R1": np.array([1.0, 1.0, 0.0]), "R2": np.array([1.2, 1.3, 0.0])}, "p.yaml")
    validate_starts(world, team, team.start_poses(), "team.yaml")


def test_robots_must_share_a_sampling_time(tmp_path):
    slow = robot_file(tmp_path, "r2_omni.yaml", sampling_time=0.5)
    fast = robot_file(tmp_path, "r3_omni.yaml")
    team = team_from_dict({"robots": [{"id": "A", "robot": slow, "start": [1.0, 1.0]},
                                      {"id": "B", "robot": fast, "start": [2.0, 1.0]}]}, tmp_path / "t.yaml")
    with pytest.raises(InputError, match="one sampling time"):
        validate_starts(box_world(), team, team.start_poses(), "t.yaml")


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_cli_start_errors_exit_2_naming_the_file(tmp_path):
    bad = tmp_path / "starts.yaml"
    bad.write_text("R1: [0.05, 1.0]\nR2: [3.0, 1.0]\nR3: [3.0, 3.0]\n")
    result = run_cli("simulate", ROOMS, "--team", PAPER3, "--planner", "frontier", "--starts", bad,
                     "-o", tmp_path / "ep")
    assert result.exit_code == 2 and "starts.yaml" in result.stderr and "inside an obstacle" in result.stderr
    close = tmp_path / "close.json"
    close.write_text(json.dumps({"R1": [1.0, 1.0], "R2": [1.2, 1.1], "R3": [3.0, 3.0]}))
    result = run_cli("simulate", ROOMS, "--team", PAPER3, "--planner", "rrt", "--starts", close,
                     "-o", tmp_path / "ep")
    assert result.exit_code == 2 and "close.json" in result.stderr and "d_ij" in result.stderr
    assert not (tmp_path / "ep").exists()


def test_cli_refuses_a_missing_planner_and_a_used_folder(tmp_path):
    if "symbolic" not in PLANNERS:
        result = run_cli("simulate", ROOMS, "--team", PAPER3, "--planner", "symbolic", "-o", tmp_path / "s")
        assert result.exit_code == 2 and "planner 'symbolic' is not available" in result.stderr
    used = tmp_path / "used"
    used.mkdir()
    (used / "something").write_text("x")
    result = run_cli("simulate", ROOMS, "--team", PAPER3, "--planner", "frontier", "-o", used)
    assert result.exit_code == 2 and "exists already" in result.stderr


@pytest.mark.parametrize("name, expected", [("unicycle", (0.2, -0.1)), ("unicycle_euler", (0.2, -0.1)),
                                            ("omni", (math.hypot(0.2, -0.1), 0.0))])
def test_trajectory_rows_record_speed_and_turn_rate_by_the_models_inputs(name, expected):
    """Both unicycle models record their (v, omega); an omni robot its speed and no turn rate."""
    from types import SimpleNamespace

    from symexp_cli.robots.models import MODELS
    from symexp_cli.sim.episode_files import Recorder

    model = MODELS[name]()
    recorder = Recorder(["R1"], 0.5)
    recorder.trajectory(0.0, np.zeros((1, model.n)), [np.array([0.2, -0.1])], [SimpleNamespace(model=model)])
    assert recorder.rows[0][-4:-2] == pytest.approx(expected)  # (t, robot, *pose, v, omega, vx, vy)
