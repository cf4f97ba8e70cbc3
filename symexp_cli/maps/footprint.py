"""Footprint geometry on a map: where a robot's box footprint ``[-r, r]^2`` fits.

A *footprint cell* is a free map cell whose centre has the robot's box footprint on free map cells only (the
map's border counts as an obstacle). Geodesic paths run through footprint cells, and the simulator's
explorable area is the free area footprints can reach from the starts (``geodesic.reachable_free``). numpy
only (no SciPy), so that `symexp synth`, which checks its start and target here, does not import it."""

from __future__ import annotations

import math

import numpy as np

from .occupancy import FREE, OccupancyMap
from .raster import box_sums, summed_area_table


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


def footprint_problem(occ_map: OccupancyMap, x: float, y: float, radius: float) -> str | None:
    """Why a robot of ``radius`` cannot stand at ``(x, y)`` on ``occ_map``, or None when it can: the point
    is outside the map, or its box footprint ``[x - r, x + r] x [y - r, y + r]`` (closed) meets an occupied
    or unknown cell or leaves the map, i.e. the state lies in the paper's ``Obs_i`` (section II-D).

    >>> m = OccupancyMap(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=np.int8), 1.0, (0.0, 0.0))
    >>> footprint_problem(m, 1.5, 1.5, 0.2)[:36]
    '(1.5, 1.5) is inside an obstacle: th'
    >>> footprint_problem(m, 0.5, 0.5, 0.2) is None
    True
    """
    xmin, xmax, ymin, ymax = occ_map.extent
    if not (xmin <= x < xmax and ymin <= y < ymax):
        return f"({x:g}, {y:g}) is outside the map [{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}]"
    res, (ox, oy) = occ_map.resolution, occ_map.origin
    rows, cols = occ_map.shape
    c0, c1 = int(np.floor((x - radius - ox) / res)), int(np.floor((x + radius - ox) / res))
    r0, r1 = int(np.floor((y - radius - oy) / res)), int(np.floor((y + radius - oy) / res))
    inside = c0 >= 0 and r0 >= 0 and c1 < cols and r1 < rows
    if inside and not np.any(np.asarray(occ_map.occ)[r0:r1 + 1, c0:c1 + 1] != FREE):
        return None
    return (f"({x:g}, {y:g}) is inside an obstacle: the robot's footprint (radius {radius:g} m) meets an "
            "occupied or unknown cell or leaves the map")


def box_outside_map(occ_map: OccupancyMap, box) -> str | None:
    """``"the box ... lies outside the map ..."`` when the box ``(xmin, xmax, ymin, ymax)`` has no point in
    the map's extent, else None (a box partly outside is fine: outside counts as obstacle)."""
    x0, x1, y0, y1 = (float(v) for v in box)
    xmin, xmax, ymin, ymax = occ_map.extent
    if x0 < xmax and x1 > xmin and y0 < ymax and y1 > ymin:
        return None
    return (f"the box [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] lies outside the map "
            f"[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}]")
