"""Synthesis domains: the part of the map a robot's controller is synthesized on (beyond the paper).

The paper synthesizes on the whole map, which on a 50 m building costs more time and memory than the robots
take to drive. A controller only needs the part of the map between the robot and its target, so symexp
synthesizes on a *domain*: the bounding box of the robot's position, its target and the footprint geodesic
path between them (``maps.geodesic``), grown by a margin. Everything outside the domain counts as an
obstacle (a successor that leaves the grid is not a transition), which only removes moves: a controller on a
domain is sound on the whole map, and ``symexp verify`` checks it there. When the robot's state is not
winning on a domain, the caller widens it (``widen``). Controller files store the domain as ``window``
(their format predates the name; the paper's "windows" are SFTD's T, S and F, ``targets.windows``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..maps.geodesic import geodesic_from, path_to
from .grid import Grid, grid_for_robot

DEFAULT_MARGIN_M = 1.0


@dataclass(frozen=True)
class Domain:
    """A synthesis domain: the world box ``(xmin, xmax, ymin, ymax)`` and the robot grid covering it."""

    box: tuple[float, float, float, float]
    grid: Grid
    margin: float


def domain_for(occ_map, robot, start, target, margin: float = DEFAULT_MARGIN_M, path=None) -> Domain:
    """The domain of a robot at ``start`` (x, y, ...) going to the target box ``(xmin, xmax, ymin, ymax)``.

    The box holds the start, the target and the footprint geodesic path between them (``path``: world
    points ``(L, 2)``; computed when None), grown by ``margin`` metres and clipped to the map.
    """
    start = np.asarray(start, dtype=float)
    x0, x1, y0, y1 = (float(v) for v in target)
    pts = [start[:2], np.array([x0, y0]), np.array([x1, y1])]
    if path is None:
        dist = geodesic_from(occ_map, robot.radius, start[None, :2])
        goal = occ_map.cell_of(0.5 * (x0 + x1), 0.5 * (y0 + y1))
        cells = path_to(dist, (int(goal[0]), int(goal[1])))
        if len(cells):
            px, py = occ_map.cell_center(cells[:, 0], cells[:, 1])
            path = np.stack([px, py], axis=1)
    if path is not None and len(path):
        pts.append(np.asarray(path, dtype=float).min(axis=0))
        pts.append(np.asarray(path, dtype=float).max(axis=0))
    pts = np.asarray(pts)
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    ex = occ_map.extent
    lo = np.maximum(lo, [ex[0], ex[2]])
    hi = np.minimum(hi, [ex[1], ex[3]])
    grid = grid_for_robot(robot, lo, hi, margin=0.0)
    return Domain(box=(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])), grid=grid, margin=float(margin))


def widen(domain: Domain, occ_map, robot, start, target) -> Domain | None:
    """The same domain with twice the margin, or None once it already covers the whole map."""
    ex = occ_map.extent
    if (domain.box[0] <= ex[0] and domain.box[1] >= ex[1] and domain.box[2] <= ex[2] and domain.box[3] >= ex[3]):
        return None
    return domain_for(occ_map, robot, start, target, margin=2.0 * domain.margin + 0.5)
