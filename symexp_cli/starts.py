"""Start poses: the free-space bounding box of a map and automatic, valid start poses for a team.

``auto_starts(world, team, seed)`` draws one start configuration that ``simulate`` accepts and that can
explore together: every footprint is free, every pair is at least d_ij apart in the infinity norm, and every
robot can reach every other robot's start through the free space inflated by its own radius (the checks of
``sweep.check_start_set``, shared with the sweeps' ``random`` start sets). Deterministic for a seed.
"""

from __future__ import annotations

import numpy as np

from .maps import FREE, OccupancyMap

AUTO = "auto"


def free_bounding_box(m: OccupancyMap):
    """``[xmin, xmax, ymin, ymax]`` (m) of the union of the map's free cells (closed cell boxes), or ``None``
    when no cell is free."""
    rows, cols = np.nonzero(np.asarray(m.occ) == FREE)
    if rows.size == 0:
        return None
    ox, oy = (float(v) for v in m.origin)
    res = float(m.resolution)
    return [round(ox + res * int(cols.min()), 9), round(ox + res * (int(cols.max()) + 1), 9),
            round(oy + res * int(rows.min()), 9), round(oy + res * (int(rows.max()) + 1), 9)]


def auto_starts(world: OccupancyMap, team, seed: int, path=None) -> dict:
    """``{id: array([x, y, theta])}``: one random valid start configuration for ``team`` on ``world`` (module
    docstring), positions on cell centres, headings uniform in [-pi, pi). ``InputError`` (naming ``path``)
    when the free space has no room for the team at its distances."""
    from .sweep import random_start_sets

    (poses,) = random_start_sets(world, team, 1, seed, path=path, key="starts")
    return {rid: np.asarray(p, dtype=float) for rid, p in poses.items()}
