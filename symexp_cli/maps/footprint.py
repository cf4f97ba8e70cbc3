"""Footprint geometry on a map: where a robot's box footprint ``[-r, r]^2`` fits, and what it can reach.

A *footprint cell* is a free map cell whose centre has the robot's box footprint on free map cells only (the
map's border counts as an obstacle). Geodesic paths run through footprint cells (``geodesic``); the
simulator's explorable area is the free area footprints can reach from the starts (``reachable_free``)."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .occupancy import FREE, OccupancyMap
from .raster import box_sums, summed_area_table


def reachable_free(world: OccupancyMap, poses: np.ndarray, radius: float) -> np.ndarray:
    """True free cells reachable by the footprint from the starts: the union of the box footprints (half-width
    ``radius``) of every centre cell whose footprint lies on true free cells and that is 8-connected through
    such cells to a start (``reachable_centres``). A room behind a gap narrower than the footprint is not
    reachable, even when a scan sees into it."""
    occ = np.asarray(world.occ)
    rows, cols = world.cell_of(poses[:, 0], poses[:, 1])
    centres = reachable_centres(occ, world.resolution, radius, np.stack([rows, cols], axis=1))
    h = footprint_halfwidth(radius, world.resolution)
    return ndimage.maximum_filter(centres, size=2 * h + 1, mode="constant", cval=0) & (occ == FREE)


def reachable_centres(occ: np.ndarray, resolution: float, radius: float, sources_rc) -> np.ndarray:
    """``bool (rows, cols)``: the footprint cells (``footprint_cells``) 8-connected through footprint cells to
    one of ``sources_rc`` ``(N, 2)`` (row, col; a source on a free cell counts as a footprint cell, one off the
    map or not free is ignored): where a robot's centre can get on the map ``occ``."""
    occ = np.asarray(occ)
    centres = footprint_cells(occ, resolution, radius)
    src = [(int(r), int(c)) for r, c in np.asarray(sources_rc).reshape(-1, 2)
           if 0 <= r < occ.shape[0] and 0 <= c < occ.shape[1] and occ[int(r), int(c)] == FREE]
    for r, c in src:
        centres[r, c] = True
    labels, _ = ndimage.label(centres, structure=np.ones((3, 3), dtype=int))
    keep = sorted({int(labels[r, c]) for r, c in src})
    return np.isin(labels, keep) if keep else np.zeros(occ.shape, dtype=bool)


def footprint_halfwidth(radius: float, resolution: float) -> int:
    """Map cells each side of a centre cell that the box footprint ``[-r, r]^2`` of its centre meets."""
    return int(math.floor(0.5 + radius / resolution + 1e-9))


def footprint_cells(occ: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """``bool (rows, cols)``: free cells whose centre's box footprint meets free map cells only (the map's
    border counts as an obstacle)."""
    occ = np.asarray(occ)
    rows, cols = occ.shape
    h = footprint_halfwidth(radius, resolution)
    sat = summed_area_table(occ != 0)
    out = np.zeros(occ.shape, dtype=bool)
    if rows <= 2 * h or cols <= 2 * h:
        return out
    r0, c0 = np.arange(0, rows - 2 * h), np.arange(0, cols - 2 * h)
    r1, c1 = r0 + 2 * h, c0 + 2 * h
    sums = box_sums(sat, r0[:, None], r1[:, None], c0[None, :], c1[None, :])
    out[h:rows - h, h:cols - h] = sums == 0
    return out
