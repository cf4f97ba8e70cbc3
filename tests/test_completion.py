"""The stopping rule every planner shares (``maps.completion``) on hand-made maps: what counts as an open
frontier (long enough, reachable by a footprint, something left to see), the strict rule, the check's
cadence, and team files that set it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from symexp_cli.errors import InputError
from symexp_cli.maps.completion import CELLS_PER_CHECK_STEP, CompletionCheck, StoppingRule, open_frontiers
from symexp_cli.maps.frontiers import frontier_clusters
from symexp_cli.robots.team import load_team

ROOT = Path(__file__).resolve().parents[1]

RES = 0.05
STRICT = StoppingRule(min_frontier_m=0.0, min_gain_m2=0.0)


def _room(unknown_cols=(), width=40, height=40):
    """A walled room (1-cell walls), free inside, with the given columns of its interior unknown."""
    occ = np.ones((height, width), np.int8)
    occ[1:-1, 1:-1] = 0
    for c in unknown_cols:
        occ[1:-1, c] = -1
    return occ


def _open(occ, rule=StoppingRule(), at=(0.5, 0.5), radius=0.1, scan=3.0):
    return open_frontiers(occ, RES, (0.0, 0.0), rule, [at], [radius], [scan])


def test_frontier_clusters_drop_small_ones():
    occ = np.full((20, 30), -1, dtype=np.int8)
    occ[2:18, 2:20] = 0              # a known free block: its border is a frontier ring
    occ[5, 25] = 0                   # an isolated free cell next to unknown: a 1-cell frontier
    clusters = frontier_clusters(occ, min_cells=6)
    assert len(clusters) == 1 and len(clusters[0]) == 2 * 16 + 2 * 18 - 4
    assert len(frontier_clusters(occ, min_cells=1)) == 2


def test_a_long_reachable_frontier_is_open_and_a_short_one_is_done():
    occ = _room(unknown_cols=range(30, 39))          # a 1.9 m frontier along an unknown strip
    found = _open(occ)
    assert not found.complete and len(found.clusters) == 1 and found.gains_m2[0] > 0.1
    occ[:, :] = _room()
    occ[20:24, 38] = -1                                # a 0.2 m pocket in the east wall's inner face
    assert _open(occ).complete                         # shorter than min_frontier_m (0.5 m)
    assert not _open(occ, STRICT).complete             # the strict rule still wants it seen


def test_a_frontier_behind_a_gap_narrower_than_the_footprint_is_done():
    occ = _room(unknown_cols=range(30, 39))
    occ[1:-1, 20] = 1
    occ[19:22, 20] = 0                                 # a 0.15 m gap: a 0.2 m wide footprint cannot pass
    assert _open(occ).complete
    occ[15:26, 20] = 0                                 # a 0.55 m door: it can
    assert not _open(occ).complete


def test_a_frontier_from_which_a_scan_reveals_almost_nothing_is_done():
    occ = _room()
    occ[1:11, 25] = 1                                  # a wall stub; behind its tip, 3 unknown cells
    occ[1:4, 26] = -1
    occ[4:11, 26] = 1
    occ[1:12, 24] = 0
    found = _open(occ, StoppingRule(min_frontier_m=0.0, min_gain_m2=0.1))
    assert found.complete                              # 3 cells are 0.0075 m^2
    assert not _open(occ, STRICT).complete


def test_the_check_runs_every_step_on_small_maps_and_less_often_on_large_ones():
    rule, radii, ranges = StoppingRule(), [0.1], [3.0]
    assert CompletionCheck(rule, radii, ranges, (100, 100)).period == 1
    big = CompletionCheck(rule, radii, ranges, (1000, 1000))
    assert big.period == 1_000_000 // CELLS_PER_CHECK_STEP
    assert big.due(0) and not big.due(1) and big.due(big.period)


@pytest.mark.parametrize("value", [-0.1, "x"])
def test_team_files_check_the_rule(tmp_path, value):
    team = tmp_path / "team.yaml"
    team.write_text(f"robots:\n  - {{id: R2, robot: {ROOT}/configs/robots/r2_omni.yaml, start: [0.5, 0.5]}}\n"
                    f"min_frontier_m: {value}\n")
    with pytest.raises(InputError, match="min_frontier_m"):
        load_team(team)
