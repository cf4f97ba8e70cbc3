"""The symbolic exploration loop end to end on the true dynamics (paper section III; coordination by
reservations, no round barrier), decision replays through the CLI, and the narrow-passage and honest
termination cases (generated maps)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from conftest import check_decision_log, check_handover, check_time_breakdown
from symexp_cli.cli import main
from symexp_cli.experiments.planners import get_planner
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.map_history import history_of
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.team import load_team
from symexp_cli.sim.episode import run_episode

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"
# Two start sets: the team file's (one robot per room) and the paper sweep's "west": three robots in a row
# 0.5 m apart, which the paper's composition could not solve.
STARTS = [None, {"R1": [0.5, 0.5, 0.0], "R2": [1.0, 0.5, 0.0], "R3": [1.5, 0.5, 0.0]}]


@pytest.fixture(scope="module")
def world():
    return load_map(ROOMS)


@pytest.fixture(scope="module")
def team():
    return load_team(PAPER3)


def _check_safe(episode, team):
    m = episode["metrics"]
    assert m["robot_obstacle_collisions"] == 0 and m["robot_robot_collisions"] == 0
    assert m["min_clearance_m"] > 0
    d_min = min((team.d_ij(a, b) for a in team.ids for b in team.ids if a < b), default=0.0)
    assert m["min_separation_inf_m"] is None or m["min_separation_inf_m"] >= d_min - 1e-9


@pytest.mark.parametrize("seed", [0, 1, pytest.param(2, marks=pytest.mark.long), pytest.param(3, marks=pytest.mark.long)])
def test_symbolic_episodes_are_safe_and_complete(tmp_path, world, team, seed):
    """Seeded episodes, disturbances always at their bound: no collision of any kind, the inter-robot
    distance never below d_ij (the simulator's independent monitor, between samples too), every reachable
    frontier explored and the episode honestly `complete`. Seeds 0 and 1 cover both start sets; 2 and 3 run
    under ``make check-long``."""
    starts = STARTS[seed % 2]
    starts = None if starts is None else {k: np.asarray(v, float) for k, v in starts.items()}
    episode = run_episode(world, team, get_planner("symbolic"), tmp_path / "ep", seed=seed, max_time=400, starts=starts,
                          disturbance="extreme")
    m = episode["metrics"]
    _check_safe(episode, team)
    assert m["termination"] == "complete", m.get("stuck_reason")
    assert m["explored_fraction_reachable"] >= 0.99
    assert m["rounds"] >= 3 and len(list((tmp_path / "ep" / "decisions").iterdir())) >= 3
    check_time_breakdown(tmp_path / "ep")
    assert check_decision_log(tmp_path / "ep")["decision_count"] >= 3
    assert episode["inputs"]["stopping_rule"] == {"min_frontier_m": 0.5, "min_gain_m2": 0.1}


def test_a_decision_replays_stage_by_stage_through_the_cli(tmp_path, world, team):
    """decisions/NNNN/ holds the stand-alone commands' files: targets, synth and compose from them give the
    same results, and every joint file passes the independent verifier. Hand-overs (a robot driving through
    its target into its next decision) are decisions too: the verifier certifies their controller and plan,
    and the controller wins from every cell the previous plan could end in (read from the files alone)."""
    starts = {k: np.asarray(v, float) for k, v in STARTS[1].items()}
    episode_dir = tmp_path / "ep"
    run_episode(world, team, get_planner("symbolic"), episode_dir, seed=3, max_time=25, starts=starts)
    runner = CliRunner()

    def cli(*args):
        result = runner.invoke(main, [str(a) for a in args], catch_exceptions=False)
        assert result.exit_code == 0, result.output
        return result

    folders = sorted((episode_dir / "decisions").iterdir())
    assert folders
    records = {f: json.loads((f / "decision.json").read_text()) for f in folders}
    for folder in folders:
        cli("verify", folder / "joint.npz", "--map", folder / "map.npz", "--team", PAPER3)
    handovers = [f for f in folders if records[f]["kind"] == "handover"]
    assert handovers
    for folder in handovers:
        rid = records[folder]["robots"][0]
        box = ",".join(repr(v) for v in records[folder]["chosen"][rid]["target"])
        cli("verify", folder / f"{rid}.npz", "--map", folder / "map.npz", "--team", PAPER3, "--id", rid,
            f"--target={box}")
        check_handover(episode_dir / "decisions", folder, records[folder])
    record = folder = None
    for folder in folders:  # a decision after the first round, made against driving robots
        record = records[folder]
        if record["step"] > 0 and len(record["robots"]) == 1 and record["kind"] == "target":
            break
    rid = record["robots"][0]
    absent = [a for rid_ in record["absent"] for a in ("--absent", rid_)]
    cli("targets", folder / "map.npz", "--team", PAPER3, "--poses", folder / "poses.json", "--per-robot",
        record["targets_per_robot"], "--informative", record["informative"], *absent, "-o", tmp_path / "t.json")
    assert json.loads((tmp_path / "t.json").read_text())["robots"] == json.loads(
        (folder / "targets.json").read_text())["robots"]
    pose = json.loads((folder / "poses.json").read_text())[rid]
    box = ",".join(repr(v) for v in record["chosen"][rid]["target"])
    robot = team.entry(rid).path
    eta = ",".join(repr(e) for e in record["eta"]) + (",0.09973310011396169" if len(pose) == 3 else "")
    cli("synth", folder / "map.npz", "--robot", robot, f"--target={box}", "--start", ",".join(map(repr, pose)),
        "--eta", eta, "--window-margin", record["window_margin"], "-o", tmp_path / f"{rid}.npz")
    with np.load(tmp_path / f"{rid}.npz") as new, np.load(folder / f"{rid}.npz") as old:
        np.testing.assert_array_equal(new["value"], old["value"])
    speed = [] if record["first_speed"] is None else ["--first-speed", record["first_speed"]]
    cli("compose", tmp_path / f"{rid}.npz", "--team", PAPER3, "--poses", folder / "poses.json", "--map",
        folder / "map.npz", "--reserved", folder / "reserved.npz", *speed, "-o", tmp_path / "joint.npz")
    with np.load(tmp_path / "joint.npz") as new, np.load(folder / "joint.npz") as old:
        q = [str(i) for i in old["ids"]].index(rid)
        for key in ("k", "cell", "value", "action", "hull"):
            np.testing.assert_array_equal(new[f"r{q}_{key}"], old[f"r{q}_{key}"], err_msg=key)


def test_the_paper_coordination_is_still_available(tmp_path, world, team):
    """`--coordination paper`: the paper's rounds with the distance-function composition, collision-free."""
    episode = run_episode(world, team, get_planner("symbolic", coordination="paper"), tmp_path / "ep", seed=1,
                          max_time=200, planner_name="symbolic")
    _check_safe(episode, team)
    assert (tmp_path / "ep" / "rounds" / "001" / "joint.npz").is_file()


# ------------------------------------------------------------------------------- narrow places, honesty
def _team_file(tmp_path, ids=("R2",), sensor_range=1.5):
    """A team of the bundled robots with a short lidar (so exploring takes driving)."""
    robots = []
    for rid in ids:
        src = ROOT / "configs" / "robots" / ("r1_unicycle.yaml" if rid == "R1" else "r2_omni.yaml")
        cfg = yaml.safe_load(src.read_text())
        cfg["sensor"] = {**cfg.get("sensor", {}), "range": sensor_range}
        path = tmp_path / f"{rid}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        robots.append({"id": rid, "robot": str(path), "start": [0.5, 0.5, 0.0]})
    team = tmp_path / "team.yaml"
    team.write_text(yaml.safe_dump({"robots": robots}))
    return load_team(team)


def _two_rooms(gap: float, res=0.05) -> OccupancyMap:
    """Two 2 m x 2 m rooms side by side, joined by a door ``gap`` metres wide in the middle wall."""
    occ = np.ones((int(2.4 / res), int(4.6 / res)), np.int8)
    occ[4:-4, 4:44] = 0
    occ[4:-4, 48:-4] = 0
    half = int(round(gap / res / 2))
    mid = occ.shape[0] // 2
    occ[mid - half:mid + half, 44:48] = 0
    return OccupancyMap(occ, res, (0.0, 0.0))


@pytest.mark.parametrize("rid", ["R1", "R2"])
def test_robots_pass_a_half_metre_door(tmp_path, rid):
    """A 0.5 m door (a TurtleBot3 is 0.226 m across): the unicycle and the omni robot both go through and
    explore the second room (its cells need the robot there: the lidar reaches 1.5 m)."""
    team = _team_file(tmp_path, (rid,))
    episode = run_episode(_two_rooms(0.5), team, get_planner("symbolic"), tmp_path / "ep", seed=0, max_time=400,
                          starts={rid: np.array([0.6, 1.2, 0.0])})
    m = episode["metrics"]
    _check_safe(episode, team)
    assert m["termination"] == "complete" and m["explored_fraction_reachable"] >= 0.99
    xs = [float(line.split(",")[2]) for line in (tmp_path / "ep" / "trajectory.csv").read_text().splitlines()[1:]]
    assert max(xs) > 2.6  # it was in the second room


def test_a_passage_narrower_than_the_footprint_is_unreachable_and_the_episode_complete(tmp_path):
    team = _team_file(tmp_path)
    episode = run_episode(_two_rooms(0.2), team, get_planner("symbolic"), tmp_path / "ep", seed=0, max_time=300,
                          starts={"R2": np.array([0.6, 1.2, 0.0])})
    m = episode["metrics"]
    assert m["termination"] == "complete"
    assert m["explored_fraction"] < 0.8 and m["explored_fraction_reachable"] >= 0.99


def test_a_reachable_frontier_no_controller_reaches_ends_stuck(tmp_path):
    """A 0.3 m gap: the footprint fits (0.226 m), no certified controller does, even at a quarter of the
    quantization: the episode says `stuck` with the reason and the frontier area left, never `complete`."""
    team = _team_file(tmp_path)
    episode = run_episode(_two_rooms(0.3), team, get_planner("symbolic"), tmp_path / "ep", seed=0, max_time=300,
                          starts={"R2": np.array([0.6, 1.2, 0.0])})
    m = episode["metrics"]
    _check_safe(episode, team)
    assert m["termination"] == "stuck"
    assert m["stuck_reason"] in ("no_winning_controller", "no_safe_target") and m["reachable_frontier_m2"] > 0
    events = [json.loads(line) for line in (tmp_path / "ep" / "events.jsonl").read_text().splitlines()]
    assert any(e.get("type") == "stuck" and e.get("reason") == m["stuck_reason"] for e in events)


def _pillar_hall(gap=0.6, pillar=0.4, res=0.05) -> OccupancyMap:
    """A square hall with a 3 x 3 grid of square pillars, ``gap`` metres between them and the walls."""
    n = 3
    side = n * pillar + (n + 1) * gap
    cells = int(round((side + 0.4) / res))
    occ = np.ones((cells, cells), np.int8)
    w = int(round(0.2 / res))
    occ[w:-w, w:-w] = 0
    for a in range(n):
        for b in range(n):
            x0 = w + int(round((gap + a * (pillar + gap)) / res))
            y0 = w + int(round((gap + b * (pillar + gap)) / res))
            p = int(round(pillar / res))
            occ[y0:y0 + p, x0:x0 + p] = 1
    return OccupancyMap(occ, res, (0.0, 0.0))


def test_a_pillar_hall_with_0_6_m_gaps_is_explored(tmp_path):
    team = _team_file(tmp_path)
    episode = run_episode(_pillar_hall(), team, get_planner("symbolic"), tmp_path / "ep", seed=0, max_time=600,
                          starts={"R2": np.array([0.5, 0.5, 0.0])})
    m = episode["metrics"]
    _check_safe(episode, team)
    assert m["termination"] == "complete" and m["explored_fraction_reachable"] >= 0.99


def test_a_fine_map_is_planned_coarsened_and_the_plans_hold_on_the_fine_map(tmp_path):
    """A 0.025 m scan (two rooms, 0.6 m door; each 0.05 m cell split in four): the planner works on the map
    coarsened to 0.05 m (decisions' map.npz), the room behind the door is explored, and every decision's joint
    file passes the independent verifier against the *fine* ground truth."""
    coarse = _two_rooms(0.6)
    fine = OccupancyMap(np.kron(coarse.occ, np.ones((2, 2), np.int8)), 0.025, (0.0, 0.0))
    team = _team_file(tmp_path)
    episode = run_episode(fine, team, get_planner("symbolic"), tmp_path / "ep", seed=0, max_time=400,
                          starts={"R2": np.array([0.6, 1.2, 0.0])})
    m = episode["metrics"]
    _check_safe(episode, team)
    assert m["termination"] == "complete" and m["explored_fraction_reachable"] >= 0.99
    from symexp_cli.formats.plan_file import JointPlans
    from symexp_cli.verify.plans import verify_plans

    folders = sorted((tmp_path / "ep" / "decisions").iterdir())
    assert folders
    for folder in folders:
        assert load_map(folder / "map.npz").resolution == pytest.approx(0.05)
        with np.load(folder / "joint.npz") as arrays:
            verdict = verify_plans(JointPlans(dict(arrays)), fine, team, check_digest=False)
        assert verdict.ok, f"{folder.name}: {verdict.message}"


# ------------------------------------------------------------------------------------- targets for the team
def test_team_assignment_leaves_a_target_to_the_robot_that_gets_there_sooner():
    """Two frontier targets in a 6 m corridor: the west one would reveal more. Alone the deciding robot (in
    the middle) takes it; with a teammate standing next to it, the teammate does, and the deciding robot
    gets the east one."""
    from symexp_cli.exploration.candidates import Teammate, assign
    from symexp_cli.maps.geodesic import geodesic_from

    occ = np.ones((20, 140), np.int8)
    occ[1:-1, 1:-1] = 0
    occ[1:-1, 1:6] = -1      # a wide unknown area at the west end
    occ[1:-1, 134:139] = -1  # a narrower one at the east end
    occ[1:8, 134:139] = 1
    known = OccupancyMap(occ, 0.05, (0.0, 0.0))
    me = geodesic_from(known, 0.1, np.array([[3.5, 0.5]]))
    items = [{"label": name, "rank": q, "center": (x, 0.5), "rc": (10, int(x / 0.05)),
              "geodesic_m": float(me[10, int(x / 0.05)])} for q, (name, x) in enumerate((("west", 0.5), ("east", 6.5)))]
    claimed = np.zeros(occ.shape, bool)
    alone = assign(known, items, claimed, 3.0, 5.0, [], 8.0)
    assert alone[0]["label"] == "west" and len(alone) == 2
    mate = Teammate(start=(0.6, 0.5), delay_s=0.0, pace=5.0, dist=geodesic_from(known, 0.1, np.array([[0.6, 0.5]])))
    shared = assign(known, items, claimed, 3.0, 5.0, [mate], 8.0)
    assert [it["label"] for it in shared] == ["east"]


def test_a_waiting_robots_re_plan_is_recorded_on_the_map_of_its_instant(tmp_path):
    """A robot that waits for another's reservation is re-planned with the controller of its decision, made on
    an earlier map; the re-plan is recorded on the map of its own instant (the merged map's history,
    ``map_history.npz``, an independent record of what the team knew), where every other robot's plan was made
    or after, so the joint file verifies there. Recorded on the robot's older map, a teammate's newer plan
    crossed cells still unknown in it (a 10-robot warehouse episode had 2 of 70 decisions fail that way)."""
    out = tmp_path / "ep"
    res = CliRunner().invoke(main, ["simulate", str(ROOT / "maps/arena_corridor/arena_corridor.yaml"), "--team",
                                    str(PAPER3), "--planner", "symbolic", "--starts", "auto", "--max-time", "60",
                                    "--disturbance", "extreme", "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    folders = sorted((out / "decisions").iterdir())
    records = [json.loads((d / "decision.json").read_text()) for d in folders]
    replans = [(d, r) for d, r in zip(folders, records) if r["kind"] == "replan"]
    assert len(replans) >= 2
    known = dict(history_of(out).maps_at(sorted({r["step"] for r in records})))
    for d, r in zip(folders, records):
        assert np.array_equal(np.asarray(load_map(d / "map.npz").occ) == 0, np.asarray(known[r["step"]]) == 0), d.name
    for d, _ in replans:
        verified = CliRunner().invoke(main, ["verify", str(d / "joint.npz"), "--map", str(d / "map.npz"),
                                             "--team", str(PAPER3)])
        assert verified.exit_code == 0, (d.name, verified.output)
