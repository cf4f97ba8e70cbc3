"""People in the building (issue 24, the planner): the team file's ``people`` block, the guard's pure functions
(exploration.people_guard), a person stopping a driving symbolic robot, passive safety checked from an
episode's files alone, and ``symexp verify`` of the people a decision was planned against (verify.people)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.errors import InputError
from symexp_cli.experiments.planners import get_planner
from symexp_cli.exploration.people_guard import (box_gaps, cascade, clear_of_cells, latest_tracks, moving_allowed,
                                                 observed_cells, possible_people, tube_boxes)
from symexp_cli.maps.occupancy import OCCUPIED, OccupancyMap
from symexp_cli.robots.team import load_team, team_from_dict
from symexp_cli.sim.episode import run_episode
from symexp_cli.sim.interface import Detection
from symexp_cli.sim.people import Person

ROOT = Path(__file__).resolve().parents[1]
OMNI = ROOT / "configs" / "robots" / "lds01" / "r2_omni.yaml"
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"


# --------------------------------------------------------------------------------------------- team file
def test_the_team_files_people_block_its_defaults_and_its_refusals(tmp_path):
    robots = [{"id": "R1", "robot": str(OMNI), "start": [0.4, 0.6]}]
    assert team_from_dict({"robots": robots}).people is None
    people = team_from_dict({"robots": robots, "people": {"max_speed": 1.0}}).people
    assert (people.max_speed, people.radius, people.assume, people.plan_steps) == (1.0, 0.25, "seen", 3)
    for bad, key in (({"max_speed": 1.0, "speed": 2}, "speed"), ({"max_speed": 1.0, "assume": "all"}, "assume"),
                     ({"radius": 0.3}, "max_speed"), ({"max_speed": -1.0}, "max_speed")):
        (tmp_path / "team.yaml").write_text(yaml.safe_dump({"robots": robots, "people": bad}))
        with pytest.raises(InputError) as err:
            load_team(tmp_path / "team.yaml")
        assert "team.yaml" in str(err.value) and key in str(err.value) and "\n" not in str(err.value)


# ------------------------------------------------------------------------------------------- the guard
def detection(person, x, y, t, error=0.0, radius=0.25):
    return Detection(person=person, x=x, y=y, t=t, error=error, robot="R1", radius=radius)


def test_tracks_keep_the_latest_detection_and_tubes_grow_with_the_bound():
    tracks = latest_tracks({}, [detection("P", 1.0, 1.0, 0.0, 0.2), detection("P", 1.1, 1.0, 0.0, 0.05)])
    assert tracks["P"].error == 0.05                                   # one instant: the tighter report
    tracks = latest_tracks(tracks, [detection("P", 2.0, 1.0, 1.0, 0.1)])
    assert (tracks["P"].x, tracks["P"].t) == (2.0, 1.0)
    assert latest_tracks(tracks, [detection("P", 0.0, 0.0, 0.5)])["P"].x == 2.0   # older: ignored
    box = tube_boxes([[2.0, 1.0]], [0.1], [1.0], 3.0, 0.5)[0]
    assert np.allclose(box, [0.9, 3.1, -0.1, 2.1])                    # 0.1 + 0.5 m/s * 2 s


def test_the_guard_lets_a_robot_move_only_at_the_full_gap_from_every_tube():
    hull = [[0.0, 1.0, 0.0, 1.0]]
    r, R = 0.1, 0.25
    at_gap = [[1.35, 2.0, 0.0, 1.0]]                                    # exactly r + R to the east
    assert moving_allowed(hull, [r], at_gap, [R]).tolist() == [True]
    assert moving_allowed(hull, [r], [[1.34, 2.0, 0.0, 1.0]], [R]).tolist() == [False]
    diagonal = [[1.2, 2.0, 1.2, 2.0]]                                   # 0.2 m in x and y: inf-norm 0.2 < 0.35
    assert moving_allowed(hull, [r], diagonal, [R]).tolist() == [False]
    assert moving_allowed(hull, [r], diagonal, [0.05]).tolist() == [True]
    assert moving_allowed(hull, [r], np.zeros((0, 4)), np.zeros(0)).tolist() == [True]
    assert box_gaps(hull, [[0.5, 0.6, 0.5, 0.6]]).tolist() == [[0.0]]  # inside: no gap


def test_the_cascade_stops_whoever_relied_on_a_stopped_robots_tube_and_no_one_else():
    rest = {"A": [0.0, 0.1, 0.0, 0.1], "B": [1.0, 1.1, 0.0, 0.1], "C": [3.0, 3.1, 0.0, 0.1], "D": [0, 0.1, 5, 5.1]}
    future = {"B": [[1.0, 1.1, 0.0, 0.1], [0.3, 1.1, 0.0, 0.1]],     # B's later step passes 0.2 m from A
              "C": [[1.3, 3.1, 0.0, 0.1]],                            # C would come 0.2 m close to where B rests
              "D": [[0.0, 0.1, 5.0, 5.1]]}                            # D stays 4.9 m away
    assert cascade({"A"}, rest, future, lambda i, j: 0.25) == {"A", "B", "C"}
    assert cascade({"A"}, rest, future, lambda i, j: 0.15) == {"A"}


def test_unobserved_space_is_what_no_robot_sees_and_people_walk_out_of_it_through_open_cells_only():
    res = 0.1
    occ = np.zeros((20, 40), np.int8)                                  # 4 m x 2 m, origin (0, 0), walled
    occ[0] = occ[-1] = occ[:, 0] = occ[:, -1] = OCCUPIED
    occ[:, 20] = OCCUPIED                                              # a wall at x = 2.0 .. 2.1 ...
    occ[1:4, 20] = 0                                                   # ... with a doorway at y in [0.1, 0.4]
    occ[1:-1, 35:-1] = -1                                              # unknown beyond x = 3.5
    seen = observed_cells(occ, res, (0.0, 0.0), [[1.0, 1.5]], [8.0], beams=720, shrink=1)
    assert seen[15, 5] and seen[15, 19] and not seen[15, 25] and not seen[4:, 20].any()
    hidden = observed_cells(occ, res, (0.0, 0.0), [[1.0, 1.5]], [8.0], occluders=[[1.3, 1.7, 1.3, 1.7]], shrink=1)
    assert not hidden[15, 19]                                          # a detected person hides what is behind
    walk = possible_people(occ, ~seen, res, 0.5)                        # 6 king moves
    assert walk[15, 21] and not walk[15, 19]                           # the wall stops them ...
    assert walk[2, 14] and not walk[2, 13]                             # ... the doorway (col 20) does not
    r, R = 0.1, 0.25                                                   # need ceil(0.35 / 0.1) + 1 = 5 moves
    assert clear_of_cells([[1.01, 1.09, 0.51, 0.59]], [r], walk, res, (0.0, 0.0), R).tolist() == [False]  # gap 0.3
    assert clear_of_cells([[0.91, 0.99, 0.51, 0.59]], [r], walk, res, (0.0, 0.0), R).tolist() == [True]   # gap 0.4


# ----------------------------------------------------------------------- a person and a driving robot
def corridor(width=4.0, height=1.3, res=0.05):
    occ = np.zeros((int(round(height / res)), int(round(width / res))), dtype=np.int8)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = OCCUPIED
    return OccupancyMap(occ, res, (0.0, 0.0))


def corridor_episode(folder: Path, max_speed):
    """A symbolic robot exploring a 4 m corridor east while a person walks it at 1.6 m/s, back and forth."""
    data = {"robots": [{"id": "R1", "robot": str(OMNI), "start": [0.4, 0.65]}]}
    if max_speed is not None:
        data["people"] = {"max_speed": max_speed, "radius": 0.25}
    (folder / "team.yaml").write_text(yaml.safe_dump(data))
    person = Person("P", 0.25, 1.6, 0.0, path=np.array([[3.6, 0.65], [1.0, 0.65]]))
    ep = run_episode(corridor(), load_team(folder / "team.yaml"), get_planner("symbolic"), folder / "ep",
                     max_time=20.0, people=[person])
    return folder / "ep", ep["metrics"]


@pytest.fixture(scope="module")
def corridor_episodes(tmp_path_factory):
    out = {}
    for name, speed in (("none", None), ("below", 0.2), ("bound", 1.6)):
        folder = tmp_path_factory.mktemp(f"corridor_{name}")
        out[name] = (*corridor_episode(folder, speed), speed)
    return out


def test_a_person_a_driving_symbolic_robot_meets_is_counted_and_the_episode_goes_on(corridor_episodes):
    for name in ("none", "below"):        # no assumption, or one the person breaks (1.6 m/s > 0.2 m/s)
        ep, m, _ = corridor_episodes[name]
        assert m["robot_caused_person_contacts"] > 0, name
        assert m["termination"] in ("complete", "max_time", "stuck"), name
        events = [json.loads(line) for line in (ep / "events.jsonl").read_text().splitlines()]
        assert any(e["type"] == "stopped_by_contact" for e in events), name
    ep, m, _ = corridor_episodes["bound"]
    assert m["robot_person_contacts"] == 0 and m["robot_obstacle_collisions"] == 0


def read_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding=None)


def passive_safety_problems(ep: Path, max_speed: float, radius: float) -> list[str]:
    """From the episode's files alone (omni robots: a step's true positions lie on the segment between its
    samples): every step in which a robot was commanded to move keeps an infinity-norm gap of at least r + R
    between the box of its true positions and the tube at the step's end of every person detected at the
    step's start; and every true person (people.csv) lies in the tubes of their latest detection."""
    episode = json.loads((ep / "episode.json").read_text())
    radii = {rid: float(spec["radius"]) for rid, spec in episode["inputs"]["team"]["robots"].items()}
    traj, dets, people = read_csv(ep / "trajectory.csv"), read_csv(ep / "detections.csv"), read_csv(ep / "people.csv")
    dets = np.atleast_1d(dets)
    problems = []
    times = np.unique(traj["t"])
    for rid, r in radii.items():
        mine = traj[traj["robot"] == rid]
        for a, b in zip(mine[:-1], mine[1:]):
            t0, t1 = float(a["t"]), float(b["t"])
            seen = dets[dets["t"] <= t0 + 1e-9] if len(dets) else dets
            for pid in np.unique(seen["person"]) if len(seen) else ():
                last = seen[seen["person"] == pid]
                last = last[last["t"] == last["t"].max()]
                last = last[np.argmin(last["error"])]
                half = float(last["error"]) + max_speed * (t1 - float(last["t"]))
                for t in (t0, t1):
                    true = people[(people["person"] == pid) & np.isclose(people["t"], t)]
                    if len(true) and max(abs(true["x"][0] - last["x"]), abs(true["y"][0] - last["y"])) > half + 1e-6:
                        problems.append(f"person {pid} outside its tube at t = {t}")
                if not (a["vx"] or a["vy"]) or abs(float(last["t"]) - t0) > 1e-9:
                    continue
                gx = max(last["x"] - half - max(a["x"], b["x"]), min(a["x"], b["x"]) - last["x"] - half, 0.0)
                gy = max(last["y"] - half - max(a["y"], b["y"]), min(a["y"], b["y"]) - last["y"] - half, 0.0)
                if max(gx, gy) < r + radius - 1e-6:
                    problems.append(f"{rid} moved at t = {t0} {max(gx, gy):.3f} m from {pid}'s tube")
    assert len(times) > 5
    return problems


def test_passive_safety_from_the_files_alone(corridor_episodes, tmp_path):
    ep, m, speed = corridor_episodes["bound"]
    assert passive_safety_problems(ep, speed, 0.25) == [] and m["robot_caused_person_contacts"] == 0
    ep, m, speed = corridor_episodes["below"]
    problems = passive_safety_problems(ep, speed, 0.25)              # the guard kept its (wrong) tubes, but
    assert problems and all("outside its tube" in p for p in problems)  # the person left them: the check bites
    team = yaml.safe_load((ROOT / "configs" / "teams" / "demo3.yaml").read_text())
    team["robots"] = [{**e, "robot": str(ROOT / "configs" / "teams" / e["robot"])} for e in team["robots"][1:]]
    team["people"] = {"max_speed": 1.0, "radius": 0.25}
    (tmp_path / "team.yaml").write_text(yaml.safe_dump(team))
    (tmp_path / "people.yaml").write_text("people:\n  - {id: W1, speed: 1.0, region: [2.3, 4.8, 2.3, 3.8]}\n"
                                          "  - {id: W2, speed: 0.8, path: [[3.0, 0.45], [3.0, 1.6]]}\n")
    res = CliRunner().invoke(main, ["simulate", str(ROOMS), "--team", str(tmp_path / "team.yaml"), "--planner",
                                    "symbolic", "--people", str(tmp_path / "people.yaml"), "--max-time", "15",
                                    "-o", str(tmp_path / "ep"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["robot_caused_person_contacts"] == 0 and out["robot_robot_collisions"] == 0
    assert passive_safety_problems(tmp_path / "ep", 1.0, 0.25) == []
    check_people_verify(tmp_path / "ep", tmp_path)


def check_people_verify(ep: Path, tmp_path: Path) -> None:
    """Every decision's joint file passes ``symexp verify`` with its people.json; a person moved onto the
    first moving hull of a planned robot is rejected."""
    from symexp_cli.formats.plan_file import load_plans

    decisions = sorted((ep / "decisions").iterdir())
    assert decisions
    mutated = 0
    for folder in decisions:
        res = CliRunner().invoke(main, ["verify", str(folder / "joint.npz"), "--map", str(folder / "map.npz")])
        assert res.exit_code == 0, res.output
        record = json.loads((folder / "people.json").read_text())
        table = load_plans(folder / "joint.npz").table(record["robots"][0])
        moving = np.flatnonzero((table.action >= 0) & (table.k < record["plan_steps"]))
        if not len(moving) or mutated:
            continue
        x0, x1, y0, y1 = table.hull[moving[0]]
        record["tracks"].append({"id": "X", "x": 0.5 * (x0 + x1), "y": 0.5 * (y0 + y1), "error": 0.0,
                                 "t": record["t"] + 1.0 * record["tau"], "radius": 0.25})
        copy = tmp_path / "mutated"
        shutil.copytree(folder, copy)
        (copy / "people.json").write_text(json.dumps(record))
        res = CliRunner().invoke(main, ["verify", str(copy / "joint.npz"), "--map", str(copy / "map.npz")])
        assert res.exit_code == 1 and "person X" in res.output, res.output
        res = CliRunner().invoke(main, ["verify", str(copy / "joint.npz"), "--map", str(copy / "map.npz"),
                                        "--people", str(folder / "people.json")])
        assert res.exit_code == 0, res.output
        mutated += 1
    assert mutated == 1
