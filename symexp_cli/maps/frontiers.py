"""Frontiers (Yamauchi 1997; the paper's section III-A): free cells next to unknown ones, and their clusters
(what frontier exploration drives to and what the shared stopping rule, ``maps.completion``, counts)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .occupancy import FREE, UNKNOWN


# ---------------------------------------------------------------------------------------------- frontiers
def frontier_cells(occ: np.ndarray) -> np.ndarray:
    """Free cells 8-adjacent to an unknown cell: ``bool (rows, cols)`` for ``occ`` ``int8 (rows, cols)``.

    Cells beyond the map are not unknown. ``frontier_cells(np.array([[0, 0, -1]])) -> [[False, True, False]]``.
    """
    occ = np.asarray(occ)
    unknown = np.zeros((occ.shape[0] + 2, occ.shape[1] + 2), dtype=bool)
    unknown[1:-1, 1:-1] = occ == UNKNOWN
    near = np.zeros(occ.shape, dtype=bool)
    rows, cols = occ.shape
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            near |= unknown[dr:dr + rows, dc:dc + cols]
    return near & (occ == FREE)


def frontier_clusters(occ: np.ndarray, min_cells: int) -> list[np.ndarray]:
    """Frontier clusters of a map: frontier cells (``frontier_cells``) grouped by 8-connectivity, clusters of
    fewer than ``min_cells`` cells dropped. Each cluster is an ``(K, 2)`` array of ``(row, col)``, in label
    order (deterministic). A cluster's size in metres is its cell count times the resolution, as
    explore_lite's ``min_frontier_size`` measures it.

    >>> occ = np.zeros((3, 9), np.int8); occ[2, :2] = -1; occ[2, 7:] = -1
    >>> [len(c) for c in frontier_clusters(occ, 1)], [len(c) for c in frontier_clusters(occ, 5)]
    ([4, 4], [])
    """
    labels, count = ndimage.label(frontier_cells(occ), structure=np.ones((3, 3), dtype=int))
    if count == 0:
        return []
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    rows, cols, lab = rows[order], cols[order], lab[order]
    splits = np.flatnonzero(np.diff(lab)) + 1
    clusters = [np.stack([r, c], axis=1) for r, c in zip(np.split(rows, splits), np.split(cols, splits))]
    return [cl for cl in clusters if len(cl) >= min_cells]
