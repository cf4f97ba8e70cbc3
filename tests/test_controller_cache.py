"""Controllers reused across decisions (``symbolic.controller_cache``): a stored controller is returned only
where that is exact (same obstacle cells) or sound (the map only freed space), and the independent verifier
(``symexp verify``) accepts what the cache returns on the new map; when the map gains an obstacle under a
stored controller, the cache synthesizes afresh, and the stored one would indeed not verify there."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symexp_cli import budget
from symexp_cli.cli import main
from symexp_cli.fileio import write_npz
from symexp_cli.formats.controller_file import value_at
from symexp_cli.maps.map_files import load_map, save_npz
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.robot import load_robot
from symexp_cli.symbolic.controller_cache import ControllerCache
from symexp_cli.symbolic.controller_files import controller_arrays
from symexp_cli.symbolic.domains import domain_for
from symexp_cli.symbolic.synthesis import synthesize

ROOT = Path(__file__).resolve().parents[1]
START = np.array([0.4, 0.4])
TARGET = (0.6, 1.2, 2.4, 2.9)  # north of the start, in arena_blocks's west corridor (x 0.05 .. 1.5 m)


@pytest.fixture(scope="module")
def maps():
    """``before``: arena_blocks with a patch beside the route and a band across the corridor north of the
    target still unknown; ``freed``: both explored (free as in the true map); ``blocked``: ``before`` with an
    obstacle seen in the corridor."""
    true = load_map(ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml")
    occ = np.asarray(true.occ).copy()
    before = occ.copy()
    before[30:40, 2:8] = -1                                              # rows are y: x 0.1 .. 0.4, y 1.5 .. 2.0
    before[62:66, 1:30] = -1                                             # y 3.1 .. 3.3 across the corridor
    blocked = before.copy()
    blocked[24:28, 16:20] = 1                                            # x 0.8 .. 1.0, y 1.2 .. 1.4
    return {k: OccupancyMap(occ=v, resolution=true.resolution, origin=true.origin)
            for k, v in (("before", before), ("freed", occ), ("blocked", blocked))}


def _verify(ctrl, occ_map, folder: Path, name: str) -> int:
    write_npz(folder / f"{name}.npz", **controller_arrays(ctrl))
    save_npz(occ_map, folder / f"{name}_map.npz")
    res = CliRunner().invoke(main, ["verify", str(folder / f"{name}.npz"), "--map", str(folder / f"{name}_map.npz")])
    return res.exit_code


def test_a_stored_controller_is_reused_only_where_exact_or_sound_and_verifies_on_the_new_map(tmp_path, maps):
    robot = load_robot(ROOT / "configs" / "robots" / "r2_omni.yaml")
    grid = domain_for(maps["before"], robot, START, TARGET, margin=1.0).grid
    cache = ControllerCache()

    def wins(c):
        return value_at(c.grid, c.value, START) >= 0

    first = cache.synthesize(maps["before"], robot, TARGET, grid, wins=wins)
    assert wins(first) and cache.misses == 1
    again = cache.synthesize(maps["before"], robot, TARGET, grid, wins=wins)
    assert cache.hits["same"] == 1 and np.array_equal(again.value, first.value)

    freed = cache.synthesize(maps["freed"], robot, TARGET, grid, wins=wins)
    assert cache.hits["freed"] == 1 and freed.map_digest == maps["freed"].digest
    assert np.array_equal(freed.value, first.value)                # the earlier map's controller ...
    assert _verify(freed, maps["freed"], tmp_path, "freed") == 0   # ... certified on the new map by the verifier

    blocked = cache.synthesize(maps["blocked"], robot, TARGET, grid, wins=wins)
    assert cache.misses == 2                                       # an obstacle appeared: synthesized afresh
    fresh = synthesize(maps["blocked"], robot, TARGET, grid=grid)
    assert np.array_equal(blocked.value, fresh.value) and np.array_equal(blocked.best_input, fresh.best_input)
    assert _verify(blocked, maps["blocked"], tmp_path, "blocked") == 0
    stale = replace(first, map_digest=maps["blocked"].digest)     # what assuming the old domain would give
    assert _verify(stale, maps["blocked"], tmp_path, "stale") == 1


def test_a_failure_is_remembered_only_while_the_obstacles_stay_the_same(maps):
    robot = load_robot(ROOT / "configs" / "robots" / "r2_omni.yaml")
    far = (0.4, 1.0, 3.6, 4.1)  # north, behind the unknown band: unreachable on ``before``
    grid = domain_for(maps["freed"], robot, START, far, margin=1.0).grid
    cache = ControllerCache()

    def wins(c):
        return value_at(c.grid, c.value, START) >= 0

    assert not wins(cache.synthesize(maps["before"], robot, far, grid, wins=wins))
    assert not wins(cache.synthesize(maps["before"], robot, far, grid, wins=wins)) and cache.hits["same"] == 1
    # the band is explored: fewer obstacles, so the stored failure is not an answer; a fresh one wins
    assert wins(cache.synthesize(maps["freed"], robot, far, grid, wins=wins)) and cache.misses == 2


def test_the_cache_stays_within_its_memory_bound(maps):
    robot = load_robot(ROOT / "configs" / "robots" / "r2_omni.yaml")
    boxes = [(0.5, 1.1, y, y + 0.5) for y in (1.5, 2.0, 2.5, 3.0)]
    grids = [domain_for(maps["freed"], robot, START, box).grid for box in boxes]
    unbounded = ControllerCache()
    for box, grid in zip(boxes, grids):
        unbounded.synthesize(maps["freed"], robot, box, grid)
    per_entry = unbounded.bytes / 4
    cache = ControllerCache(max_mb=2.5 * per_entry / 2 ** 20)
    for box, grid in zip(boxes, grids):
        cache.synthesize(maps["freed"], robot, box, grid)
    assert cache.bytes <= cache.max_bytes and 1 <= len(cache.entries) < 4
    assert ControllerCache.key(robot, grids[-1], boxes[-1], True) in cache.entries  # the newest is kept
    assert ControllerCache.key(robot, grids[0], boxes[0], True) not in cache.entries  # the oldest went first


def test_the_default_bound_is_a_share_of_the_memory_budget():
    try:
        budget.set_limit(80 * 2 ** 20)
        assert ControllerCache().max_bytes == 10 * 2 ** 20  # an eighth of --max-memory 80M
        budget.set_limit(64 * 2 ** 30)
        assert ControllerCache().max_bytes == 256 * 2 ** 20
    finally:
        budget.set_limit(None)
