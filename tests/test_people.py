"""People in the building (issue 24, world and perception): the people file, the people's motion, robot-person
contacts and their metrics, beams that end at people (no person in any map), detections and their error bound,
the baselines' people layer (symexp_cli.sim.people, sim.world, sim.sensing, sim.metrics, baselines.costmap)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.baselines.costmap import Costmap, PeopleLayer, mark_people
from symexp_cli.cli import main
from symexp_cli.errors import InputError
from symexp_cli.experiments.planners import get_planner
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap
from symexp_cli.robots.robot import SensorConfig
from symexp_cli.robots.team import load_team
from symexp_cli.sim.episode import run_episode
from symexp_cli.sim.interface import Detection, detection_error_bound
from symexp_cli.sim.people import Crowd, Person, check_people, people_from_dict
from symexp_cli.sim.sensing import scan, solid_cells
from symexp_cli.sim.world import Simulator

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
BOOKSTORE = ROOT / "maps" / "aws_bookstore" / "map.yaml"


def box_world(width=6.0, height=4.0, res=0.05):
    """A free rectangle with a one-cell occupied border, origin (0, 0)."""
    occ = np.zeros((int(round(height / res)), int(round(width / res))), dtype=np.int8)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = OCCUPIED
    return OccupancyMap(occ, res, (0.0, 0.0))


def team_file(tmp_path, starts, name="r2_omni.yaml", **robot_changes):
    """A team of still (no disturbance) copies of ``name`` at ``starts``."""
    data = yaml.safe_load((ROBOTS / name).read_text())
    data["disturbance"] = [0.0] * (3 if "unicycle" in name else 2)
    data.update(robot_changes)
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(data))
    robots = [{"id": f"R{k + 1}", "robot": "robot.yaml", "start": list(s)} for k, s in enumerate(starts)]
    (tmp_path / "team.yaml").write_text(yaml.safe_dump({"robots": robots}))
    return load_team(tmp_path / "team.yaml")


def square_distance(points, solid, res):
    """Brute force, independent of the simulator's kernel: distance (m) from each point to the nearest solid
    cell's closed square of a map with origin (0, 0)."""
    rows, cols = np.nonzero(solid)
    lo = np.stack([cols * res, rows * res], axis=1)
    out = []
    for p in np.asarray(points).reshape(-1, 2):
        d = np.maximum(np.maximum(lo - p, p - (lo + res)), 0.0)
        out.append(float(np.sqrt((d ** 2).sum(axis=1)).min()))
    return np.array(out)


# ------------------------------------------------------------------------------------------- people file
def test_people_file_form_and_its_refusals(tmp_path):
    people = people_from_dict({"people": [
        {"id": "P1", "radius": 0.3, "speed": 0.8, "path": [[1.0, 1.0], [4.0, 1.0], [4.0, 3.0]], "pause_s": 2.0},
        {"id": "P2", "speed": 1.0, "region": [0.5, 5.5, 0.5, 3.5]}]})
    assert [p.id for p in people] == ["P1", "P2"] and people[1].radius == 0.25 and people[1].pause_s == 0.0
    assert people[0].path.shape == (3, 2) and people[1].region == (0.5, 5.5, 0.5, 3.5)
    bad = [({"people": [{"id": "P1", "speed": 1.0, "region": [0, 1, 0, 1], "colour": "red"}]}, "people[0].colour"),
           ({"people": [{"id": "P1", "speed": 1.0}]}, "exactly one of path and region"),
           ({"people": [{"id": "P1", "speed": -1.0, "path": [[1, 1]]}]}, "people[0].speed"),
           ({"people": [{"id": "P1", "speed": 1.0, "path": [[1, 1], [1, 1]]}]}, "same point"),
           ({"people": [{"id": "P1", "speed": 1, "path": [[1, 1]]}, {"id": "P1", "speed": 1, "path": [[2, 2]]}]},
            "duplicate"),
           ({"persons": []}, "persons")]
    for data, words in bad:
        with pytest.raises(InputError, match=words.replace("[", r"\[").replace("]", r"\]")):
            people_from_dict(data, "people.yaml")


def test_simulate_refuses_a_path_through_a_wall_in_one_line_and_writes_nothing(tmp_path):
    # arena_rooms: the wall between the west room and the rest is x in [1.95, 2.05], doorway y in [1.4, 2.2]
    people = tmp_path / "people.yaml"
    people.write_text("people:\n  - {id: P7, speed: 0.5, path: [[0.5, 0.5], [1.5, 0.5], [3.0, 0.5]]}\n")
    out = tmp_path / "ep"
    res = CliRunner().invoke(main, ["simulate", str(ROOMS), "--team", str(ROOT / "configs/teams/duo.yaml"),
                                    "--planner", "frontier", "--people", str(people), "-o", str(out)])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and str(people) in line and "P7" in line and "segment 1" in line, line
    assert not out.exists()
    people.write_text("people:\n  - {id: P7, speed: 0.5, path: [[1.0, 1.8], [3.0, 1.8]], hat: 1}\n")
    res = CliRunner().invoke(main, ["simulate", str(ROOMS), "--team", str(ROOT / "configs/teams/duo.yaml"),
                                    "--planner", "frontier", "--people", str(people), "-o", str(out)])
    assert res.exit_code == 2 and "people[0].hat" in res.stderr and "\n" not in res.stderr.strip()
    assert not out.exists()


# ---------------------------------------------------------------------------------------------- motion
def test_people_keep_their_speed_their_path_and_clear_of_the_true_obstacles():
    world = load_map(ROOMS)
    people = [Person("A", 0.25, 0.9, 1.5, path=np.array([[2.5, 0.5], [3.2, 0.5], [3.2, 1.6]])),
              Person("B", 0.2, 1.0, 0.0, region=(2.2, 4.8, 2.2, 3.8))]
    check_people(world, people)
    crowd = Crowd(people, world, np.random.default_rng(3))
    g = np.linspace(0.0, 1.0, 41)
    track = []
    for _ in range(40):
        crowd.advance(1.0)
        track.append(crowd.at(g)[:-1])
    track = np.concatenate(track + [crowd.at([1.0])])                      # (K, 2, 2) every 25 ms
    speed = np.hypot(*np.diff(track, axis=0).transpose(2, 0, 1)) / 0.025   # (K - 1, 2) m/s
    assert speed.max(axis=0) == pytest.approx([0.9, 1.0], abs=1e-9)      # walking at, never above, speed
    assert (speed[:, 0] < 1e-9).sum() > 40                                 # A paused at its waypoints
    assert np.all((track[:, 1, 0] >= 2.2 - 1e-9) & (track[:, 1, 0] <= 4.8 + 1e-9))
    assert np.all((track[:, 1, 1] >= 2.2 - 1e-9) & (track[:, 1, 1] <= 3.8 + 1e-9))
    solid = solid_cells(world.occ)
    shifted = track - np.array(world.origin)                                 # the brute force's origin is (0, 0)
    for k, r in ((0, 0.25), (1, 0.2)):
        assert square_distance(shifted[::3, k], solid, world.resolution).min() >= r - 1e-9


# -------------------------------------------------------------------------------------------- contacts
def crossing(tmp_path, person_speed, robot_speed, start_x=1.9):
    """A robot driving +x along y = 1 from x = ``start_x`` and a person walking -y across x = 2.2 from y = 3
    to y = 0.4 and back, looped."""
    world = box_world()
    team = team_file(tmp_path, [[start_x, 1.0]], sensor={"range": 8.0, "beams": 360, "noise": 0.0})
    crowd = Crowd([Person("P", 0.25, person_speed, 0.0, path=np.array([[2.2, 3.0], [2.2, 0.4]]))], world,
                  np.random.default_rng(0))
    sim = Simulator(world, team, None, np.random.default_rng(1), np.random.default_rng(2), people=crowd,
                    detection_rng=np.random.default_rng(4))
    return sim, np.array([robot_speed, 0.0])


def test_a_person_faster_than_a_driving_robot_can_stop_for_makes_a_counted_robot_caused_contact(tmp_path):
    sim, u = crossing(tmp_path, 1.6, 0.22)  # the person meets the robot's footprint at t = 1.03 s, near x = 2.13
    events, stopped = [], []
    for _ in range(3):
        sim.sense()
        out = sim.step([u])
        events += out.person_events
        stopped.append(out.displacement[0] < 0.22 - 1e-6)
    assert events == [(0, 0, True)]                   # one event, however many substeps overlap; robot-caused
    assert stopped[:2] == [False, True]               # stopped where the contact began, as for robots


def test_a_person_walking_into_a_resting_robot_is_counted_but_not_robot_caused(tmp_path):
    sim, _ = crossing(tmp_path, 1.0, 0.0, start_x=2.2)
    events = []
    for _ in range(12):                               # down through the robot and back up through it
        sim.sense()
        out = sim.step([np.zeros(2)])
        events += out.person_events
    assert events == [(0, 0, False), (0, 0, False)]   # two separate events, neither robot-caused


@pytest.fixture(scope="module")
def fast_episode(tmp_path_factory):
    """A frontier episode in which a person at 1.6 m/s (faster than the baseline's costmap can react to)
    walks up and down the south-east room the robots drive into."""
    d = tmp_path_factory.mktemp("fast")
    people = d / "people.yaml"
    people.write_text("people:\n  - {id: FAST, radius: 0.3, speed: 1.6, path: [[3.0, 0.45], [3.0, 1.6]]}\n")
    res = CliRunner().invoke(main, ["simulate", str(ROOMS), "--team", str(ROOT / "configs/teams/demo3.yaml"),
                                    "--planner", "frontier", "--people", str(people), "--max-time", "20",
                                    "-o", str(d / "ep"), "--json"])
    assert res.exit_code == 0, res.output
    return d / "ep", json.loads(res.stdout)


def read_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding=None)


def test_a_frontier_episode_counts_the_contacts_a_fast_person_makes(fast_episode):
    ep, out = fast_episode
    assert out["robot_caused_person_contacts"] > 0 and out["robot_person_contacts"] >= out["robot_caused_person_contacts"]
    events = [json.loads(line) for line in (ep / "events.jsonl").read_text().splitlines()]
    contacts = [e for e in events if e.get("kind") == "robot_person"]
    assert len(contacts) == out["robot_person_contacts"] and all(e["person"] == "FAST" for e in contacts)
    assert sum(e["robot_moving"] for e in contacts) == out["robot_caused_person_contacts"]
    # each contact from the recorded files: robot and person were within reach of each other in that period
    traj, walk = read_csv(ep / "trajectory.csv"), read_csv(ep / "people.csv")
    for e in contacts:
        for t in (e["t"] - 1.0, e["t"]):
            them = walk[np.isclose(walk["t"], t)]
            assert len(them) == 1 and 0.45 - 1e-6 <= them["y"][0] <= 1.6 + 1e-6 and them["x"][0] == 3.0
        mine = traj[(traj["robot"] == e["robot"]) & np.isclose(traj["t"], e["t"])]
        assert math.hypot(mine["x"][0] - 3.0, mine["y"][0] - them["y"][0]) < 0.113 + 0.3 + 1.6 + 1e-6


def test_the_report_counts_the_person_contacts(fast_episode, tmp_path):
    ep, out = fast_episode
    res = CliRunner().invoke(main, ["report", str(ep), "-o", str(tmp_path / "report")])
    assert res.exit_code == 0, res.output
    summary = read_csv(tmp_path / "report" / "summary.csv")
    assert int(summary["robot_person_contacts"]) == out["robot_person_contacts"]
    assert int(summary["robot_caused_person_contacts"]) == out["robot_caused_person_contacts"]
    table = (tmp_path / "report" / "report.md").read_text()
    assert "robot-person contacts" in table and "robot-caused person contacts" in table


def test_pictures_animation_and_bag_show_the_people(fast_episode, tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    from symexp_cli.viz.animation import Animator

    ep, _ = fast_episode
    walk = read_csv(ep / "people.csv")
    anim = Animator(ep)
    try:
        assert "people: path and disc" in [label for _, label in anim.legend_entries]
        assert "contact with a person" in [label for _, label in anim.legend_entries]
        discs = [p for p in anim.frame(5.0).axes[0].patches if p.get_facecolor()[:3] == (140 / 255, 86 / 255, 75 / 255)]
        at5 = walk[np.isclose(walk["t"], 5.0)]
        assert len(discs) == 1 and discs[0].center == pytest.approx((at5["x"][0], at5["y"][0]))
        assert discs[0].radius == pytest.approx(0.3)
    finally:
        anim.close()
    bag = tmp_path / "ep.mcap"
    assert CliRunner().invoke(main, ["export", str(ep), "-o", str(bag)]).exit_code == 0
    seen = 0
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/people"]
        t0 = None
        for c, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            t0 = t if t0 is None else t0
            row = walk[np.isclose(walk["t"], (t - t0) / 1e9)]
            cyl = msg.markers[1]
            assert cyl.ns == "FAST" and (cyl.pose.position.x, cyl.pose.position.y, cyl.scale.x) == pytest.approx(
                (row["x"][0], row["y"][0], 0.6))
            seen += 1
    assert seen == len(walk)


# ------------------------------------------------------------------------------------------ perception
def test_beams_end_at_a_person_who_is_never_written_into_the_map():
    world = box_world()
    truth = world.occ
    obstacle = solid_cells(truth)
    sensor = SensorConfig(range=8.0, beams=720, noise=0.03)
    person = (np.array([[3.0, 2.0]]), np.array([0.3]))
    rng = np.random.default_rng(5)
    for bound in ([0.0, 0.0, 0.0], [0.03, 0.03, 0.01]):
        own = np.full(truth.shape, UNKNOWN, dtype=np.int8)
        result = scan(truth, obstacle, own, world.resolution, world.origin, (1.0, 2.0, 0.0), sensor, rng,
                      estimate=(1.0 + bound[0], 2.0 - bound[1], bound[2]), localization=bound, people=person)
        assert set(np.unique(result.person)) == {-1, 0}
        cx = (np.arange(truth.shape[1]) + 0.5) * world.resolution
        cy = (np.arange(truth.shape[0]) + 0.5) * world.resolution
        X, Y = np.meshgrid(cx, cy)
        assert not np.any(own[(X - 3.0) ** 2 + (Y - 2.0) ** 2 < 0.7 ** 2] == OCCUPIED)    # nothing at the person
        shadow = (X > 3.35) & (np.abs(Y - 2.0) < 0.05) & (X < 5.8)
        assert np.all(own[shadow] == UNKNOWN)                  # nor behind it: the beams there ended at it
        assert np.all(own[(X > 1.3) & (X < 2.4) & (np.abs(Y - 2.0) < 0.05)] == FREE)  # in front: freed
        assert not np.any((own == FREE) & obstacle)           # certified, as for every scan


def test_people_in_the_bookstore_never_enter_the_merged_map(tmp_path):
    world = load_map(BOOKSTORE)
    people = tmp_path / "people.yaml"
    people.write_text(yaml.safe_dump({"people": [
        {"id": f"P{k}", "speed": 1.0, "region": [-7.0, 7.0, -7.0, 7.0]} for k in range(6)]}))
    team = ROOT / "configs" / "teams" / "duo.yaml"
    out = tmp_path / "ep"
    res = CliRunner().invoke(main, ["simulate", str(BOOKSTORE), "--team", str(team), "--starts", "auto",
                                    "--planner", "frontier", "--people", str(people), "--max-time", "25",
                                    "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    merged = load_map(out / "final_map.yaml").occ
    seen = np.genfromtxt(out / "detections.csv", delimiter=",", names=True, dtype=None, encoding=None)
    assert len(np.unique(seen["person"])) >= 3                 # they were in view
    true_free = world.occ == FREE
    assert not np.any((merged == OCCUPIED) & true_free)        # no person (or anything else) written as a wall
    assert not np.any((merged == FREE) & ~true_free)           # and the map stays certified


def test_detections_lie_within_their_error_bound_under_localization_error(tmp_path):
    world = box_world()
    team = team_file(tmp_path, [[1.0, 1.0], [5.0, 3.0]], localization=[0.04, 0.03, 0.02],
                     sensor={"range": 8.0, "beams": 360, "noise": 0.0, "people_noise": 0.05})
    crowd = Crowd([Person(f"P{k}", 0.25, 0.8, 0.0, region=(0.5, 5.5, 0.5, 3.5)) for k in range(3)], world,
                  np.random.default_rng(7), avoid=[[1.0, 1.0, 0.113], [5.0, 3.0, 0.113]])
    checked = 0
    for mode in ("extreme", "uniform"):
        sim = Simulator(world, team, None, np.random.default_rng(1), np.random.default_rng(2),
                        localization_rng=np.random.default_rng(3), localization=mode, people=crowd,
                        detection_rng=np.random.default_rng(4))
        for _ in range(15):
            sim.sense()
            for d in sim.detections:
                true = crowd.positions[crowd.ids.index(d.person)]
                assert np.abs(np.array([d.x, d.y]) - true).max() <= d.error + 1e-12
                # the bound only widens with what the planner knows: at least noise + position error
                assert d.error >= 0.05 + 0.04
                checked += 1
            sim.step([np.array([0.1, 0.1]), np.array([-0.1, -0.1])])
    assert checked > 40
    assert detection_error_bound(0.0, [0.0, 0.0, 0.0], 5.0) == 0.0


class Watcher:
    """A planner that stands still and keeps the detections the simulator gives it."""

    name = "watcher"
    detections: tuple = ()

    def reset(self, team, world, rng, episode_dir):
        self.seen = []

    def act(self, step, merged_map, poses):
        self.seen.extend(self.detections)
        return [np.zeros(2) for _ in poses], False, {}


def test_planners_with_a_detections_attribute_get_each_instants_detections(tmp_path):
    world = box_world()
    team = team_file(tmp_path, [[1.0, 1.0], [5.0, 3.0]], sensor={"range": 8.0, "beams": 360, "noise": 0.0,
                                                                  "people_noise": 0.02})
    planner = Watcher()
    people = [Person("W", 0.25, 0.7, 0.0, region=(0.5, 5.5, 0.5, 3.5))]
    run_episode(world, team, planner, tmp_path / "ep", max_time=4.0, people=people)
    rows = read_csv(tmp_path / "ep" / "detections.csv")
    assert len(rows) == 2 * 5                       # both robots see it at every instant, t = 0 .. 4 s
    assert len(planner.seen) == 2 * 4               # the planner acts at t = 0 .. 3 s (the episode ends at 4 s)
    for d, r in zip(planner.seen, rows):
        assert (d.person, d.robot, d.t) == (r["person"], r["robot"], r["t"])
        assert (d.x, d.y, d.error, d.radius) == pytest.approx((r["x"], r["y"], r["error"], 0.25), abs=1e-6)
    walk = read_csv(tmp_path / "ep" / "people.csv")
    for d in planner.seen:
        w = walk[np.isclose(walk["t"], d.t)]
        assert max(abs(d.x - w["x"][0]), abs(d.y - w["y"][0])) <= d.error + 1e-6 and d.error == pytest.approx(0.02)


# --------------------------------------------------------------------------------------------- baselines
def test_the_baselines_costmap_holds_a_detected_person_until_the_detection_expires():
    world = box_world()
    layer = PeopleLayer(timeout_s=1.0)
    layer.update([Detection("P", 3.0, 2.0, 4.0, 0.05, "R1", 0.25), Detection("P", 3.1, 2.0, 4.0, 0.05, "R2", 0.25)])
    discs = layer.discs(5.0)
    assert discs.tolist() == [[3.0, 2.0, 0.25]] and len(layer.discs(5.5)) == 0
    occ = mark_people(world.occ, world.resolution, world.origin, discs)
    cm = Costmap(occ, world.resolution, world.origin, 0.113)
    r, c = cm.cell((3.0, 2.0 + 0.25 + 0.113 + 0.02))
    assert not cm.traversable[r, c] and Costmap(world.occ, 0.05, (0.0, 0.0), 0.113).traversable[r, c]
    assert np.array_equal(world.occ, box_world().occ)                  # the map itself is never changed
    layer.update([Detection("P", 1.0, 1.0, 5.0, 0.05, "R1", 0.25)])    # seen elsewhere: it moved
    assert layer.discs(5.0).tolist() == [[1.0, 1.0, 0.25]]
    assert get_planner("frontier").detections == ()                   # the baselines take detections
