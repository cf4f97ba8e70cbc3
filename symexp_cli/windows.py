"""Local synthesis domains: where a robot's controller is synthesized (beyond the paper; issue "real buildings").

The paper synthesizes on the whole map, which on a 50 m building costs more time and memory than the robots
take to drive. A controller only needs the part of the map between the robot and its target, so symexp
synthesizes on a *window*: the bounding box of the robot's position, its target and the footprint geodesic
path between them, grown by a margin. Everything outside the window counts as an obstacle (a successor that
leaves the grid is not a transition), which only removes moves: a windowed controller is sound on the whole
map, and ``symexp verify`` checks it there. When the robot's state is not winning in a window, the caller
widens it (``widen``).

The footprint geodesic uses map cells, the known map's conventions (``maps``; row 0 = lowest y): a *footprint
cell* is a free cell whose centre has the robot's box footprint ``[-r, r]^2`` on free map cells only; paths are
8-connected through footprint cells (diagonal steps may not cut a corner). It is also the cheap test that ranks
candidate targets before any synthesis, and the reachability notion of honest termination (``reachable``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .abstraction import summed_area_table
from .grid import Grid, grid_for_robot

DEFAULT_MARGIN_M = 1.0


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
    sums = (sat[np.ix_(r1 + 1, c1 + 1)] - sat[np.ix_(r0, c1 + 1)] - sat[np.ix_(r1 + 1, c0)] + sat[np.ix_(r0, c0)])
    out[h:rows - h, h:cols - h] = sums == 0
    return out


def geodesic_from(occ_map, radius: float, sources) -> np.ndarray:
    """Footprint geodesic distance (metres, ``inf`` where unreachable) from the world points ``sources``
    ``(N, 2)`` to every map cell, through footprint cells (a source's own free cell always counts).

    The result is read-only and remembered for the last few (map digest, radius, source cells): one
    exploration decision asks for the same field several times (candidates, transit, making way)."""
    from .targets import geodesic_submaps

    pts = np.atleast_2d(np.asarray(sources, dtype=float))
    rows, cols = occ_map.cell_of(pts[:, 0], pts[:, 1])
    key = (occ_map.digest, float(radius), tuple(np.asarray(rows).tolist()), tuple(np.asarray(cols).tolist()))
    if key in _GEODESICS:
        return _GEODESICS[key]
    free = footprint_cells(occ_map.occ, occ_map.resolution, radius)
    inside = occ_map.in_bounds(rows, cols)
    occ = np.asarray(occ_map.occ)
    for r, c in zip(rows[inside], cols[inside]):  # a robot stands where it stands, even where it barely fits
        if occ[r, c] == 0:
            free[r, c] = True
    _, dist = geodesic_submaps(free, np.stack([rows, cols], axis=1))
    dist = dist * occ_map.resolution
    dist.setflags(write=False)
    _GEODESICS[key] = dist
    while len(_GEODESICS) > _GEODESICS_KEPT:
        _GEODESICS.pop(next(iter(_GEODESICS)))
    return dist


_GEODESICS: dict = {}  # (digest, radius, rows, cols) -> field, oldest first
_GEODESICS_KEPT = 4


def path_to(dist: np.ndarray, goal_rc) -> np.ndarray:
    """Cells ``(L, 2)`` (row, col) of a steepest-descent path on a geodesic field from ``goal_rc`` back to a
    source (distance 0); empty when the goal is unreachable."""
    rows, cols = dist.shape
    r, c = int(goal_rc[0]), int(goal_rc[1])
    if not (0 <= r < rows and 0 <= c < cols) or not np.isfinite(dist[r, c]):
        return np.zeros((0, 2), dtype=np.int64)
    out = [(r, c)]
    while dist[r, c] > 0:
        best = (dist[r, c], r, c)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and dist[rr, cc] < best[0]:
                    best = (dist[rr, cc], rr, cc)
        if best[1:] == (r, c):
            break
        r, c = best[1], best[2]
        out.append((r, c))
    return np.asarray(out[::-1], dtype=np.int64)


@dataclass(frozen=True)
class Window:
    """A synthesis window: the world box ``(xmin, xmax, ymin, ymax)`` and the robot grid covering it."""

    box: tuple[float, float, float, float]
    grid: Grid
    margin: float


def window_for(occ_map, robot, start, target, margin: float = DEFAULT_MARGIN_M, path=None) -> Window:
    """The window of a robot at ``start`` (x, y, ...) going to the target box ``(xmin, xmax, ymin, ymax)``.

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
    return Window(box=(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])), grid=grid, margin=float(margin))


def widen(window: Window, occ_map, robot, start, target) -> Window | None:
    """The same window with twice the margin, or None once it already covers the whole map."""
    ex = occ_map.extent
    if (window.box[0] <= ex[0] and window.box[1] >= ex[1] and window.box[2] <= ex[2] and window.box[3] >= ex[3]):
        return None
    return window_for(occ_map, robot, start, target, margin=2.0 * window.margin + 0.5)


def reachable_frontier(occ, resolution: float, radius: float, sources_rc, frontier: np.ndarray) -> np.ndarray:
    """Frontier cells (``bool (rows, cols)``) that a robot's footprint can touch: within one cell of the box
    footprint of a footprint cell reachable from one of ``sources_rc`` ``(N, 2)`` (row, col)."""
    from scipy import ndimage

    from .targets import geodesic_submaps

    free = footprint_cells(occ, resolution, radius)
    owner, _ = geodesic_submaps(free, np.asarray(sources_rc, dtype=np.int64).reshape(-1, 2))
    reach = owner >= 0
    h = footprint_halfwidth(radius, resolution) + 1
    touched = ndimage.maximum_filter(reach, size=2 * h + 1, mode="constant", cval=0)
    return frontier & touched


def narrowest_passage(occ_map, start, target) -> float | None:
    """Width (m) of the narrowest free passage on the widest-clearance route from ``start`` to the target box's
    centre (twice the smallest distance to a non-free cell along it), or None when no free route exists.
    Used to explain why a start is not winning."""
    from scipy import ndimage

    from .targets import geodesic_submaps

    occ = np.asarray(occ_map.occ)
    free = occ == 0
    clearance = ndimage.distance_transform_edt(np.pad(free, 1)) [1:-1, 1:-1] * occ_map.resolution
    x0, x1, y0, y1 = (float(v) for v in target)
    s = occ_map.cell_of(start[0], start[1])
    g = occ_map.cell_of(0.5 * (x0 + x1), 0.5 * (y0 + y1))
    # the widest route: the largest width w whose free cells of clearance >= w/2 still connect start and goal
    levels = np.unique(np.round(clearance[free], 4))[::-1]
    lo, hi = 0, len(levels) - 1
    best = None
    while lo <= hi:
        mid = (lo + hi) // 2
        passable = clearance >= levels[mid] - 1e-9
        owner, _ = geodesic_submaps(passable, np.array([[int(s[0]), int(s[1])]]))
        if 0 <= g[0] < occ.shape[0] and 0 <= g[1] < occ.shape[1] and owner[int(g[0]), int(g[1])] >= 0:
            best = float(levels[mid])
            hi = mid - 1
        else:
            lo = mid + 1
    return None if best is None else 2.0 * best
