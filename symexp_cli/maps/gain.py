"""Information gain of a viewpoint: how many unknown cells a lidar scan from there could reveal.

Used to *choose* among targets (``exploration``) and to tell when exploration is done (``maps.completion``,
the stopping rule every planner shares); it never enters a guarantee. Rays walk the known map in half-cell
steps from the viewpoint over 360 degrees, stop at the first occupied cell, pass through free and unknown
cells (optimistic: unknown space may be free) and count each unknown cell once. Cells in ``claimed`` (what
other robots are about to see) are not counted, so robots spread out.

>>> import numpy as np
>>> occ = np.full((40, 40), -1, np.int8); occ[:, :20] = 0       # west half known free, east half unknown
>>> near, far = visible_unknown(occ, 0.1, (0.0, 0.0), np.array([[1.9, 2.0], [0.5, 2.0]]), 1.0)
>>> bool(near > far == 0)
True
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _count(occ, claimed, ox, oy, res, points, max_range, beams):
    rows, cols = occ.shape
    seen = np.full(occ.shape, -1, dtype=np.int32)
    out = np.zeros(points.shape[0], dtype=np.int64)
    steps = int(max_range / (0.5 * res))
    for p in range(points.shape[0]):
        x0, y0 = points[p, 0], points[p, 1]
        n = 0
        for b in range(beams):
            a = 2.0 * math.pi * b / beams
            dx, dy = 0.5 * res * math.cos(a), 0.5 * res * math.sin(a)
            for s in range(1, steps + 1):
                c = int(math.floor((x0 + s * dx - ox) / res))
                r = int(math.floor((y0 + s * dy - oy) / res))
                if r < 0 or c < 0 or r >= rows or c >= cols:
                    break
                v = occ[r, c]
                if v == 1:
                    break
                if v == -1 and seen[r, c] != p and not claimed[r, c]:
                    seen[r, c] = p
                    n += 1
        out[p] = n
    return out, seen


def visible_unknown(occ: np.ndarray, resolution: float, origin, points, max_range: float, beams: int = 180,
                    claimed: np.ndarray | None = None) -> np.ndarray:
    """Unknown cells (``occ == -1``) a scan of range ``max_range`` (m) from each of ``points`` (``(n, 2)``, world
    metres) could reveal, not counting ``claimed`` cells; ``int64 (n,)``."""
    occ = np.ascontiguousarray(occ, dtype=np.int8)
    if claimed is None:
        claimed = np.zeros(occ.shape, dtype=np.bool_)
    pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    counts, _ = _count(occ, np.ascontiguousarray(claimed, dtype=np.bool_), float(origin[0]), float(origin[1]),
                       float(resolution), pts, float(max_range), int(beams))
    return counts


def visible_mask(occ: np.ndarray, resolution: float, origin, points, max_range: float,
                 beams: int = 180) -> np.ndarray:
    """The unknown cells a scan from any of ``points`` could reveal (bool, the map's shape): the cells other
    robots' targets claim."""
    occ = np.ascontiguousarray(occ, dtype=np.int8)
    pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    _, seen = _count(occ, np.zeros(occ.shape, dtype=np.bool_), float(origin[0]), float(origin[1]),
                     float(resolution), pts, float(max_range), int(beams))
    return seen >= 0
