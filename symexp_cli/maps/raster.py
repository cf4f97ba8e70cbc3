"""Raster helpers shared by every stage: summed-area tables and box sums, and distance to obstacles.

A summed-area table (``summed_area_table``) makes the sum of a boolean mask over any box of cells O(1)
(DESIGN section 3, "Use integral images"). ``box_sum`` is the scalar lookup, an ``njit`` function that
kernels and plain Python share; ``box_sums`` is the same lookup batched over numpy index arrays (they
broadcast, so an outer product of row and column ranges is one call). Every summed-area lookup in symexp
goes through one of the two.

``distance_to_obstacles``: the Euclidean distance from points to the nearest obstacle cell (a closed square)
or to the outside of the grid, the simulator's collision check and the start validation's clearance."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


def summed_area_table(mask: np.ndarray) -> np.ndarray:
    """Integral image ``S`` of a 2D boolean mask, shape ``(r+1, c+1)``, ``S[a, b] = mask[:a, :b].sum()``."""
    table = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), dtype=np.int64)
    np.cumsum(np.cumsum(mask, axis=0, dtype=np.int64), axis=1, out=table[1:, 1:])
    return table


@nb.njit(cache=True)
def box_sum(table: np.ndarray, r0, r1, c0, c1):
    """Sum of the mask over rows ``r0..r1`` and columns ``c0..c1`` (inclusive, already clipped) from its
    ``summed_area_table``: an ``njit`` function, so the kernels and scalar Python callers share it."""
    return table[r1 + 1, c1 + 1] - table[r0, c1 + 1] - table[r1 + 1, c0] + table[r0, c0]


def box_sums(table: np.ndarray, r0, r1, c0, c1) -> np.ndarray:
    """``box_sum`` for numpy index arrays (inclusive, already clipped), broadcast together: the sums of many
    boxes in one call. Row ranges ``(R, 1)`` against column ranges ``(1, C)`` give the ``(R, C)`` sums of
    every combination.

    >>> t = summed_area_table(np.ones((3, 4), dtype=bool))
    >>> box_sums(t, np.array([[0], [1]]), np.array([[0], [2]]), np.array([[0, 1]]), np.array([[3, 1]])).tolist()
    [[4, 1], [8, 2]]
    """
    r0, r1, c0, c1 = (np.asarray(a, dtype=np.int64) for a in (r0, r1, c0, c1))
    return table[r1 + 1, c1 + 1] - table[r0, c1 + 1] - table[r1 + 1, c0] + table[r0, c0]


# ------------------------------------------------------------------------------------ footprint geometry
@nb.njit(cache=True)
def _distance_kernel(obstacle, res, ox, oy, points, window):
    """Euclidean distance from each point ``(K, 2)`` to the nearest obstacle square or to the outside of the
    grid, exact when it is below ``window`` metres (else ``window``). ``obstacle``: bool ``(rows, cols)``."""
    rows, cols = obstacle.shape
    xmax = ox + cols * res
    ymax = oy + rows * res
    out = np.empty(points.shape[0])
    for q in range(points.shape[0]):
        px = points[q, 0]
        py = points[q, 1]
        if not (px > ox and px < xmax and py > oy and py < ymax):
            out[q] = 0.0
            continue
        best = min(window, px - ox, xmax - px, py - oy, ymax - py)
        c0 = max(0, int(math.floor((px - best - ox) / res)))
        c1 = min(cols - 1, int(math.floor((px + best - ox) / res)))
        r0 = max(0, int(math.floor((py - best - oy) / res)))
        r1 = min(rows - 1, int(math.floor((py + best - oy) / res)))
        for r in range(r0, r1 + 1):
            y0 = oy + r * res
            dy = max(y0 - py, 0.0, py - (y0 + res))
            if dy >= best:
                continue
            for c in range(c0, c1 + 1):
                if obstacle[r, c]:
                    x0 = ox + c * res
                    dx = max(x0 - px, 0.0, px - (x0 + res))
                    d = math.sqrt(dx * dx + dy * dy)
                    if d < best:
                        best = d
        out[q] = best
    return out


def distance_to_obstacles(obstacle: np.ndarray, resolution: float, origin, points, window: float = 1.0):
    """Distance (m) from world points ``(K, 2)`` to the nearest true obstacle: an obstacle cell's closed
    square (``obstacle`` bool ``(rows, cols)``, row 0 = lowest y) or the outside of the grid; 0 outside or on
    the grid's edge. Exact below ``window`` m, else ``window``. A footprint of radius r overlaps an obstacle
    iff the distance from its centre is < r."""
    pts = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=float))[:, :2])
    return _distance_kernel(obstacle, float(resolution), float(origin[0]), float(origin[1]), pts,
                                  float(window))
