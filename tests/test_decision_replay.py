"""Every decision an episode records replays and verifies (issue 22 item 2), with a noisy lidar and with robots
that act on pose estimates: `symexp verify` accepts every decision folder's joint file against the team's
specification, and `symexp compose` rebuilds, from the folder's own files, the plan of every robot the decision
(re-)planned, row for row. Both episodes drive through targets (hand-overs, issue 23 item 2): those decisions
replay and verify like the others, and their controllers win from where the plan they follow parks.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from conftest import check_handover
from symexp_cli.cli import main

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"


def team_with(tmp_path: Path, **robot_keys) -> Path:
    """paper3 with ``robot_keys`` set in every robot file (``sensor``: merged into the sensor block)."""
    team = yaml.safe_load(PAPER3.read_text())
    for entry in team["robots"]:
        robot = yaml.safe_load((PAPER3.parent / entry["robot"]).resolve().read_text())
        for key, value in robot_keys.items():
            robot[key] = {**robot.get(key, {}), **value} if isinstance(value, dict) else value
        (tmp_path / f"{entry['id']}.yaml").write_text(yaml.safe_dump(robot))
        entry["robot"] = f"{entry['id']}.yaml"
    (tmp_path / "team.yaml").write_text(yaml.safe_dump(team))
    return tmp_path / "team.yaml"


def cli(*args):
    result = CliRunner().invoke(main, ["-q", *map(str, args)])
    return result.exit_code, result.output


def replay_every_decision(episode: Path, team: Path, tmp_path: Path) -> tuple[int, int]:
    """Replays and verifies every decision folder; returns (decisions, hand-overs among them)."""
    folders = sorted((episode / "decisions").iterdir())
    assert folders, "the episode made no decision"
    handovers = 0
    robots = {e["id"]: team.parent / e["robot"] for e in yaml.safe_load(team.read_text())["robots"]}
    for folder in folders:
        code, out = cli("verify", folder / "joint.npz", "--map", folder / "map.npz", "--team", team)
        assert code == 0, (folder.name, out)
        record = json.loads((folder / "decision.json").read_text())
        if record["kind"] == "handover":
            handovers += 1
            check_handover(episode / "decisions", folder, record)
        ctrls = [f"{rid}={folder / f'{rid}.npz'}" for rid in record["robots"]]
        for rid in record["robots"]:  # every controller of the folder is certified for its robot
            code, out = cli("verify", folder / f"{rid}.npz", "--map", folder / "map.npz", "--robot", robots[rid])
            assert code == 0, (folder.name, rid, out)
        speeds = [a for rid, v in record["first_speeds"].items() if v is not None for a in ("--first-speed", f"{rid}={v}")]
        code, out = cli("compose", *ctrls, "--team", team, "--poses", folder / "poses.json", "--map",
                        folder / "map.npz", "--reserved", folder / "reserved.npz", "--order", ",".join(record["order"]),
                        *speeds, "-o", tmp_path / "joint.npz", "--overwrite")
        assert code == 0, (folder.name, out)
        with np.load(tmp_path / "joint.npz") as new, np.load(folder / "joint.npz") as old:
            for rid in record["robots"]:
                q, qn = ([str(i) for i in f["ids"]].index(rid) for f in (old, new))
                for key in ("k", "cell", "value", "action", "hull"):
                    np.testing.assert_array_equal(new[f"r{qn}_{key}"], old[f"r{q}_{key}"],
                                                  err_msg=f"{folder.name} {rid} {key}")
    return len(folders), handovers


@pytest.mark.parametrize("max_time", [25, pytest.param(120, marks=pytest.mark.long)])
@pytest.mark.parametrize("case", ["noisy_lidar", "localization"])
def test_every_recorded_decision_replays_and_verifies(tmp_path, case, max_time):
    if case == "noisy_lidar":  # issue 22 item 1: decisions used to fail verify after a noisy beam of another robot
        team = team_with(tmp_path, sensor={"noise": 0.05})
        extra = []
    else:
        team = team_with(tmp_path, localization=[0.05, 0.05, 0.05], localization_rate=[0.01, 0.01, 0.005])
        extra = ["--localization", "extreme"]
    code, out = cli("simulate", ROOMS, "--team", team, "--planner", "symbolic", "--seed", 0, "--disturbance",
                    "extreme", "--max-time", max_time, *extra, "-o", tmp_path / "ep")
    assert code == 0, out
    metrics = json.loads((tmp_path / "ep" / "episode.json").read_text())["metrics"]
    assert metrics["robot_obstacle_collisions"] == 0 and metrics["robot_robot_collisions"] == 0
    decisions, handovers = replay_every_decision(tmp_path / "ep", team, tmp_path)
    assert decisions >= 3 and handovers >= 1
