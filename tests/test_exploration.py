"""The symbolic exploration loop (paper section III) end to end on the true dynamics, and round replays."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.maps import load_map
from symexp_cli.simulation import run_episode
from symexp_cli.team import load_team

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"
# Two start sets: the team file's (one robot per room) and one with R2 and R3 sharing the south-east room.
STARTS = [None, {"R1": [1.0, 1.0, 1.5708], "R2": [2.6, 0.5, 0.0], "R3": [3.3, 1.2, 0.0]}]


@pytest.fixture(scope="module")
def world():
    return load_map(ROOMS)


@pytest.fixture(scope="module")
def team():
    return load_team(PAPER3)


def _min_separation_ok(episode, team) -> bool:
    d_min = min(team.d_ij(a, b) for a in team.ids for b in team.ids if a < b)
    return episode["metrics"]["min_separation_inf_m"] >= d_min - 1e-9


@pytest.mark.parametrize("seed", range(20))
def test_symbolic_episodes_are_safe_and_explore(tmp_path, world, team, seed):
    """20 seeded episodes, disturbances always at their bound: no collision of any kind, the inter-robot
    distance never below d_ij (measured by the simulator's independent monitor, between samples too), and at
    least 90 % of the reachable free area explored."""
    starts = STARTS[seed % 2]
    starts = None if starts is None else {k: np.asarray(v, float) for k, v in starts.items()}
    episode = run_episode(world, team, "symbolic", tmp_path / "ep", seed=seed, max_time=400, starts=starts,
                          disturbance="extreme")
    m = episode["metrics"]
    assert m["robot_obstacle_collisions"] == 0 and m["robot_robot_collisions"] == 0
    assert m["min_clearance_m"] > 0
    assert _min_separation_ok(episode, team), m["min_separation_inf_m"]
    assert m["termination"] == "complete"
    assert m["explored_fraction_reachable"] >= 0.9
    assert m["rounds"] >= 2 and len(m["synthesis_s"]) == m["rounds"]


def test_a_round_replays_stage_by_stage_through_the_cli(tmp_path, world, team):
    """rounds/NNN/ holds the stand-alone commands' files: targets, synth and compose from them give the
    same results, and the joint controller passes the independent verifier."""
    starts = {k: np.asarray(v, float) for k, v in STARTS[1].items()}
    episode_dir = tmp_path / "ep"
    run_episode(world, team, "symbolic", episode_dir, seed=3, max_time=60, starts=starts)
    folder = episode_dir / "rounds" / "001"
    runner = CliRunner()

    def cli(*args):
        result = runner.invoke(main, [str(a) for a in args], catch_exceptions=False)
        assert result.exit_code == 0, result.output
        return result

    cli("targets", folder / "map.npz", "--team", PAPER3, "--poses", folder / "poses.json", "-o", tmp_path / "t.json")
    replayed = json.loads((tmp_path / "t.json").read_text())
    recorded = json.loads((folder / "targets.json").read_text())
    assert replayed["robots"] == recorded["robots"] and replayed["map_digest"] == recorded["map_digest"]

    chosen = json.loads((folder / "round.json").read_text())["chosen"]
    specs = []
    for entry in team.robots:
        out = tmp_path / f"{entry.id}.npz"
        box = ",".join(repr(v) for v in chosen[entry.id]["target"])
        cli("synth", folder / "map.npz", "--robot", entry.path, f"--target={box}", "-o", out)
        with np.load(out) as new, np.load(folder / f"{entry.id}.npz") as old:
            np.testing.assert_array_equal(new["value"], old["value"])
            np.testing.assert_array_equal(new["best_input"], old["best_input"])
        specs.append(f"{entry.id}={out}")
    cli("compose", *specs, "--team", PAPER3, "--poses", folder / "poses.json", "--map", folder / "map.npz",
        "-o", tmp_path / "joint.npz")
    with np.load(tmp_path / "joint.npz") as new, np.load(folder / "joint.npz") as old:
        tables = [k for k in old.files if k.startswith("t") and k.split("_", 1)[-1] in ("keys", "value", "input")]
        for key in tables + [f"r{q}_value" for q in range(len(team.robots))]:
            np.testing.assert_array_equal(new[key], old[key], err_msg=key)
    cli("verify", folder / "joint.npz", "--map", folder / "map.npz", "--team", PAPER3)
