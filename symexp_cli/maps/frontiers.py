"""Frontiers (Yamauchi 1997; the paper's section III-A): free cells next to unknown ones, and those a robot's
footprint can touch (what honest termination counts)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .footprint import footprint_cells, footprint_halfwidth
from .geodesic import geodesic_submaps


# ---------------------------------------------------------------------------------------------- frontiers
def frontier_cells(occ: np.ndarray) -> np.ndarray:
    """Free cells 8-adjacent to an unknown cell: ``bool (rows, cols)`` for ``occ`` ``int8 (rows, cols)``.

    Cells beyond the map are not unknown. ``frontier_cells(np.array([[0, 0, -1]])) -> [[False, True, False]]``.
    """
    occ = np.asarray(occ)
    unknown = np.zeros((occ.shape[0] + 2, occ.shape[1] + 2), dtype=bool)
    unknown[1:-1, 1:-1] = occ == -1
    near = np.zeros(occ.shape, dtype=bool)
    rows, cols = occ.shape
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            near |= unknown[dr:dr + rows, dc:dc + cols]
    return near & (occ == 0)


def reachable_frontier(occ, resolution: float, radius: float, sources_rc, frontier: np.ndarray) -> np.ndarray:
    """Frontier cells (``bool (rows, cols)``) that a robot's footprint can touch: within one cell of the box
    footprint of a footprint cell reachable from one of ``sources_rc`` ``(N, 2)`` (row, col)."""


    free = footprint_cells(occ, resolution, radius)
    owner, _ = geodesic_submaps(free, np.asarray(sources_rc, dtype=np.int64).reshape(-1, 2))
    reach = owner >= 0
    h = footprint_halfwidth(radius, resolution) + 1
    touched = ndimage.maximum_filter(reach, size=2 * h + 1, mode="constant", cval=0)
    return frontier & touched
