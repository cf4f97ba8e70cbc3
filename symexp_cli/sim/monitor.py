"""The independent safety monitor: exact distances from points to the true obstacles.

It shares no code with the collision check of ``world`` (a k-d tree of obstacle boundary cells against the
collision check's grid walk), and records along the executed motion, at every substep, the clearance of each
footprint to the true obstacles and the distance between every two robot centres, both Euclidean and in the
infinity norm that the symbolic separation guarantee ``||p_i - p_j|| >= d_ij`` is about."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ..maps.occupancy import FREE, OccupancyMap


class SafetyMonitor:
    """Exact distance from points to the true obstacles, independent of the collision check.

    A point in an obstacle cell is at distance 0. Otherwise candidates are the obstacle cells with a free
    4-neighbour (the nearest point of the obstacle set lies on one of their squares), found with a k-d tree
    of their centres: if the nearest centre is at distance c, every square within c has its centre within
    ``c + res / sqrt(2)``; the exact point-to-square distance is taken over those, and over the grid's outer
    edge (outside counts as obstacle).
    """

    def __init__(self, world: OccupancyMap):
        obstacle = np.asarray(world.occ) != FREE
        free = ~obstacle
        near_free = ndimage.binary_dilation(free, structure=ndimage.generate_binary_structure(2, 1))
        rows, cols = np.nonzero(obstacle & near_free)
        self.res = world.resolution
        self.extent = world.extent
        ox, oy = world.origin
        self.world = world
        self.obstacle = obstacle
        self.lower = np.stack([ox + cols * self.res, oy + rows * self.res], axis=1)
        self.tree = cKDTree(self.lower + 0.5 * self.res) if len(rows) else None

    def distance(self, points) -> np.ndarray:
        """Euclidean distance (m) from each point ``(K, 2)`` to the nearest obstacle square or the outside."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
        xmin, xmax, ymin, ymax = self.extent
        edge = np.minimum.reduce([pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin, ymax - pts[:, 1]])
        out = np.maximum(edge, 0.0)
        rows, cols = self.world.cell_of(pts[:, 0], pts[:, 1])
        inside = self.world.in_bounds(rows, cols)
        out[inside & self.obstacle[np.where(inside, rows, 0), np.where(inside, cols, 0)]] = 0.0
        if self.tree is None:
            return out
        nearest, _ = self.tree.query(pts)
        groups = self.tree.query_ball_point(pts, nearest + self.res * math.sqrt(0.5) + 1e-9)
        for q, idx in enumerate(groups):
            if out[q] <= 0.0 or not idx:
                continue
            lo = self.lower[idx]
            d = np.maximum(np.maximum(lo - pts[q], 0.0), pts[q] - (lo + self.res))
            out[q] = min(out[q], float(np.sqrt((d * d).sum(axis=1)).min()))
        return out
