"""`symexp run --rosbridge`: the planner closes the loop over a real websocket with a rosbridge v2 server
(tests/rosbridge_server.py, why our own is said there) whose ROS side is symexp's Simulator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("roslibpy")
pytest.importorskip("websockets")

from rosbridge_server import RosbridgeServer, SimulatedRobots, check_message  # noqa: E402

from symexp_cli.cli import main  # noqa: E402
from symexp_cli.errors import SymexpFailure  # noqa: E402
from symexp_cli.experiments.planners import PLANNERS, get_planner  # noqa: E402
from symexp_cli.maps.map_files import load_map  # noqa: E402
from symexp_cli.robots.team import load_team  # noqa: E402
from symexp_cli.ros.rosbridge import run_live, twist_json  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ROOMS = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
DUO = REPO / "configs" / "teams" / "duo.yaml"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def is_zero(tw):
    return all(v == 0.0 for part in ("linear", "angular") for v in tw[part].values())


def test_server_checks_messages_against_ros_types():
    check_message("geometry_msgs/Twist", twist_json("unicycle", [0.1, -0.05], 0.0))
    check_message("geometry_msgs/msg/Twist", {"linear": {"x": 1}})   # missing fields take defaults
    with pytest.raises(ValueError, match="no field"):
        check_message("geometry_msgs/Twist", {"linear": {"x": 0.1}, "speed": 1.0})
    with pytest.raises(ValueError, match="expected float64"):
        check_message("geometry_msgs/Twist", {"linear": {"x": "fast"}})


def test_omni_twist_is_the_world_velocity_in_the_body_frame():
    tw = twist_json("omni", [0.1, 0.2], np.pi / 2)
    assert tw["linear"]["x"] == pytest.approx(0.2) and tw["linear"]["y"] == pytest.approx(-0.1)
    assert tw["angular"]["z"] == 0.0


def test_live_loop_over_rosbridge_no_collisions(tmp_path):
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team) as robots:
        out = tmp_path / "live"
        result = run("run", "--rosbridge", server.url, "--team", DUO, "--planner", "frontier", "-o", out,
                     "--max-time", "12", "--period", "0.05", "--hold-slack", "1", "--json")
        assert result.exit_code == 0, result.output
        assert server.errors == []
    metrics = json.loads(result.stdout)
    assert metrics["termination"] == "max_time" and metrics["steps"] == 12
    assert robots.steps == 13 and robots.collisions == 0           # the stop is applied as a 13th (zero) step
    assert min(len(v) for v in robots.twists.values()) == 13       # 12 commands and the final stop
    assert all(is_zero(v[-1][1]) for v in robots.twists.values())
    assert any(not is_zero(tw) for v in robots.twists.values() for _, tw in v)
    episode = json.loads((out / "episode.json").read_text())
    assert episode["inputs"]["world"]["source"] == server.url
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert lines[0] == "t,robot,x,y,theta,v,omega" and len(lines) == 1 + 2 * 13
    # what the controller saw is what the simulator did: the last row is the simulator's final pose
    last = {ln.split(",")[1]: [float(v) for v in ln.split(",")[2:5]] for ln in lines[-2:]}
    for i, rid in enumerate(team.ids):
        assert np.allclose(last[rid], robots.sim.poses[i], atol=1e-5)
    assert load_map(out / "final_map.yaml").fractions()["free"] > 0.3
    assert run("export", out, "-o", tmp_path / "live.mcap", "--world", ROOMS).exit_code == 0


def test_dropped_connection_stops_the_robots(tmp_path):
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team, drop_after=3) as robots:
        out = tmp_path / "live"
        result = run("run", "--rosbridge", server.url, "--team", DUO, "--planner", "frontier", "-o", out,
                     "--max-time", "30", "--period", "0.05", "--reconnect", "5")
        assert result.exit_code == 1, result.output
        assert "connection_lost" in result.output
        assert server.connections >= 2        # roslibpy came back to deliver the stop
    assert robots.dropped_at is not None and robots.collisions == 0
    for rid in team.ids:
        # A command computed from the state published just before the drop may still be in flight when the
        # connection goes: the robots ignore it (they stopped stepping at the drop). What must hold is that
        # the stop is final: after the first zero twist that follows the drop, every twist is zero.
        after = [tw for t, tw in robots.twists[rid] if t > robots.dropped_at]
        first_zero = next((q for q, tw in enumerate(after) if is_zero(tw)), None)
        assert first_zero is not None and first_zero <= 1, (rid, after)
        assert all(is_zero(tw) for tw in after[first_zero:]), (rid, after)
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    assert events[-1]["termination"] == "connection_lost" and events[-1]["zero_twist_sent"] is True


def test_stale_odometry_stops_the_robots(tmp_path):
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team) as robots:
        robots.freeze_after = 2
        out = tmp_path / "live"
        result = run("run", "--rosbridge", server.url, "--team", DUO, "--planner", "frontier", "-o", out,
                     "--max-time", "30", "--period", "0.05", "--stale", "0.5")
        assert result.exit_code == 1 and "stale_odometry" in result.output, result.output
    assert robots.steps == 2
    assert all(is_zero(v[-1][1]) for v in robots.twists.values())


def test_no_server_is_a_one_line_failure(tmp_path):
    result = run("run", "--rosbridge", "ws://127.0.0.1:9", "--team", DUO, "--planner", "frontier",
                 "-o", tmp_path / "x", "--connect-timeout", "1")
    assert result.exit_code == 1 and len(result.output.strip().splitlines()) == 1, result.output
    assert "cannot connect" in result.output
    bad = run("run", "--rosbridge", "http://x", "--team", DUO, "-o", tmp_path / "y")
    assert bad.exit_code == 2 and "ws://HOST:PORT" in bad.output


class SlowOrFailing:
    """The frontier planner, slow (``sleep_s``) or raising at step ``at``."""

    def __init__(self, at=3, sleep_s=0.0, fail=False):
        self.inner, self.at, self.sleep_s, self.fail = get_planner("frontier"), at, sleep_s, fail

    def reset(self, *args):
        self.inner.reset(*args)

    def act(self, step, merged_map, poses):
        if step == self.at:
            if self.fail:
                raise RuntimeError("robot R1 left the controller's domain")
            import time

            time.sleep(self.sleep_s)
        return self.inner.act(step, merged_map, poses)


PLANNERS["test_slow"] = lambda: SlowOrFailing(sleep_s=1.0)
PLANNERS["test_failing"] = lambda: SlowOrFailing(fail=True)


def test_planner_failure_stops_the_robots(tmp_path):
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team) as robots:
        with pytest.raises(SymexpFailure, match="planner_error"):
            run_live(server.url, team, get_planner("test_failing"), tmp_path / "ep", period=0.05, hold_slack_s=1.0)
    assert robots.steps == 4 and robots.collisions == 0   # 3 commands, then the stop
    assert all(len(v) == 4 and is_zero(v[-1][1]) for v in robots.twists.values())
    last = json.loads((tmp_path / "ep" / "events.jsonl").read_text().splitlines()[-1])
    assert last["termination"] == "planner_error" and "left the controller's domain" in last["detail"]


def test_command_is_held_one_period_then_zero_while_planning(tmp_path):
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team) as robots:
        run_live(server.url, team, get_planner("test_slow"), tmp_path / "ep", period=0.1, hold_slack_s=0.25, max_time=5)
    for rid in team.ids:
        seq = [tw for _, tw in robots.twists[rid]]
        assert is_zero(seq[3]) and not all(is_zero(tw) for tw in seq[:3])  # the watchdog's zero during planning
    events = [json.loads(x) for x in (tmp_path / "ep" / "events.jsonl").read_text().splitlines()]
    assert [e["step"] for e in events if e["type"] == "hold_expired"] == [3]


def test_odometry_outside_the_map_stops_the_robots(tmp_path):
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team) as robots:
        robots.teleport_after = 2
        with pytest.raises(SymexpFailure, match="outside_map"):
            run_live(server.url, team, get_planner("frontier"), tmp_path / "ep", period=0.05, hold_slack_s=1.0)
    assert robots.steps == 3 and all(is_zero(v[-1][1]) for v in robots.twists.values())


def test_symbolic_planner_live_with_zero_holds_while_it_plans(tmp_path):
    """The certified planner over rosbridge, at 20 sampling periods per second: its synthesis outlasts the
    period (on this machine), so the robots get zero holds (extra simulator steps at rest) and every pose the controller acts
    on must still be the one that shows its last command (else the planner reports a tube violation)."""
    world, team = load_map(ROOMS), load_team(DUO)
    with RosbridgeServer() as server, SimulatedRobots(server, world, team) as robots:
        episode = run_live(server.url, team, get_planner("symbolic"), tmp_path / "ep", period=0.05, max_time=6)
        assert server.errors == []
    assert episode["metrics"]["termination"] == "max_time" and robots.collisions == 0
    events = [json.loads(x) for x in (tmp_path / "ep" / "events.jsonl").read_text().splitlines()]
    holds = sum(e["type"] == "hold_expired" for e in events)
    # 6 commands, the stop, one zero hold per overrun, and perhaps one for the last command if the stop
    # comes later than its period plus the slack
    assert 6 + 1 + holds <= robots.steps <= 6 + 2 + holds
