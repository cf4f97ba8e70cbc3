"""Automatic start poses and the free-space bounding box (``sim.starts``, `simulate --starts auto`,
`info`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.merge import free_bounding_box
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.team import load_team
from symexp_cli.sim.starts import auto_starts, check_start_set

REPO = Path(__file__).resolve().parents[1]
ROOMS = REPO / "maps/arena_rooms/arena_rooms.yaml"
PAPER3 = REPO / "configs/teams/paper3.yaml"


def test_free_bounding_box():
    occ = np.full((4, 5), -1, dtype=np.int8)
    occ[1, 2] = 0
    occ[2, 3] = 0
    occ[3, 0] = 1
    assert free_bounding_box(OccupancyMap(occ, 0.5, (1.0, -1.0))) == [2.0, 3.0, -0.5, 0.5]
    assert free_bounding_box(OccupancyMap(np.ones((2, 2), dtype=np.int8), 0.5, (0, 0))) is None


def test_auto_starts_are_valid_separated_reachable_and_seeded():
    world, team = load_map(ROOMS), load_team(PAPER3)
    a = auto_starts(world, team, 5)
    assert check_start_set(world, team, a) is None
    ids = list(a)
    for i, p in enumerate(ids):
        for q in ids[i + 1:]:
            assert np.max(np.abs(a[p][:2] - a[q][:2])) >= team.d_ij(p, q)
    again = auto_starts(world, team, 5)
    assert all(np.array_equal(a[k], again[k]) for k in a)
    assert any(not np.array_equal(a[k], auto_starts(world, team, 6)[k]) for k in a)


def test_simulate_starts_auto_writes_them_and_info_prints_the_free_box(tmp_path):
    out = tmp_path / "ep"
    res = CliRunner().invoke(main, ["simulate", str(ROOMS), "--team", str(PAPER3), "--planner", "frontier",
                                    "--starts", "auto", "--seed", "4", "--max-time", "2", "-o", str(out)])
    assert res.exit_code == 0, res.output
    inputs = json.loads((out / "episode.json").read_text())["inputs"]
    expected = auto_starts(load_map(ROOMS), load_team(PAPER3), 4)
    assert inputs["starts_path"] == "auto"
    assert {k: list(v) for k, v in expected.items()} == inputs["starts"]
    res = CliRunner().invoke(main, ["info", str(REPO / "maps/arena_rooms/partial.yaml")])
    assert "free box:   x [0.1, 4.5] m, y [0.1, 3.9] m" in res.output
    res = CliRunner().invoke(main, ["info", str(ROOMS), "--json"])
    assert json.loads(res.stdout)["free_bbox_m"] == free_bounding_box(load_map(ROOMS))
