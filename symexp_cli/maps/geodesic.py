"""Geodesic distance through free space: submaps, fields and paths (paper III-A "submaps"; DESIGN section 3).

``geodesic_submaps`` splits cells among sources by geodesic distance (a multi-source Dijkstra, 8-connected,
diagonal steps cost sqrt(2) and may not cut a corner between two non-free cells). ``geodesic_from`` is the
footprint-geodesic field of a robot (through ``footprint.footprint_cells``), remembered per map version;
``path_to`` walks down a field; ``narrowest_passage`` explains why a start has no free route;
``reachable_free`` is the free area footprints can reach from the starts (the simulator's explorable area).
Map cells and conventions as in ``occupancy`` (row 0 = lowest y)."""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np
from scipy import ndimage

from .. import aot
from .footprint import footprint_cells, footprint_halfwidth
from .occupancy import FREE, OccupancyMap


@aot.ahead_of_time("Tuple((i4[:, ::1], f8[:, ::1]))(b1[:, ::1], i8[::1], i8[::1])")
@nb.njit(cache=True)
def _multi_source_dijkstra(free, src_rows, src_cols):
    rows, cols = free.shape
    dist = np.full((rows, cols), np.inf)
    owner = np.full((rows, cols), -1, dtype=np.int32)
    heap = [(0.0, np.int64(0), np.int64(0))]
    heap.pop()
    for k in range(src_rows.shape[0]):
        r, c = src_rows[k], src_cols[k]
        if 0 <= r < rows and 0 <= c < cols and free[r, c] and owner[r, c] < 0:
            dist[r, c] = 0.0
            owner[r, c] = k
            heapq.heappush(heap, (0.0, np.int64(k), np.int64(r * cols + c)))
    diag = math.sqrt(2.0)
    while len(heap) > 0:
        d, k, idx = heapq.heappop(heap)
        r = idx // cols
        c = idx - r * cols
        if d > dist[r, c] or owner[r, c] != k:
            continue
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= rows:
                continue
            for dc in range(-1, 2):
                cc = c + dc
                if (dr == 0 and dc == 0) or cc < 0 or cc >= cols or not free[rr, cc]:
                    continue
                if dr != 0 and dc != 0:
                    if not (free[r, cc] and free[rr, c]):
                        continue
                    nd = d + diag
                else:
                    nd = d + 1.0
                if nd < dist[rr, cc] or (nd == dist[rr, cc] and k < owner[rr, cc]):
                    dist[rr, cc] = nd
                    owner[rr, cc] = k
                    heapq.heappush(heap, (nd, k, np.int64(rr * cols + cc)))
    return owner, dist


def geodesic_submaps(free: np.ndarray, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split the free cells among robots by geodesic distance through free space (paper III-A, "submaps").

    ``free``: ``bool (rows, cols)``; ``sources``: ``int (N, 2)`` robot cells ``(row, col)``. Returns
    ``owner`` ``int32 (rows, cols)`` (index of the nearest source, -1 for cells no source reaches or not free;
    equal distances go to the lower index) and ``dist`` ``float (rows, cols)`` in cells (``inf`` where
    unowned). 8-connected, diagonal steps cost sqrt(2) and need both orthogonal neighbours free. A source on
    a non-free cell owns nothing.
    """
    sources = np.asarray(sources, dtype=np.int64).reshape(-1, 2)
    return _multi_source_dijkstra(np.ascontiguousarray(free, dtype=np.bool_), np.ascontiguousarray(sources[:, 0]),
                                  np.ascontiguousarray(sources[:, 1]))


def geodesic_from(occ_map, radius: float, sources) -> np.ndarray:
    """Footprint geodesic distance (metres, ``inf`` where unreachable) from the world points ``sources``
    ``(N, 2)`` to every map cell, through footprint cells (a source's own free cell always counts).

    The result is read-only and remembered for the last (map digest, radius, source cells) that fit in
    ``_GEODESICS_MB`` (at least four): one exploration decision asks for the same field several times
    (candidates, transit, domains, making way), and the robots deciding at one instant for every teammate's."""

    pts = np.atleast_2d(np.asarray(sources, dtype=float))
    rows, cols = occ_map.cell_of(pts[:, 0], pts[:, 1])
    key = (occ_map.digest, float(radius), tuple(np.asarray(rows).tolist()), tuple(np.asarray(cols).tolist()))
    if key in _GEODESICS:
        _GEODESICS[key] = _GEODESICS.pop(key)  # the most recently used last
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
    while len(_GEODESICS) > 4 and sum(d.nbytes for d in _GEODESICS.values()) > _GEODESICS_MB * 2 ** 20:
        _GEODESICS.pop(next(iter(_GEODESICS)))
    return dist


_GEODESICS: dict = {}  # (digest, radius, rows, cols) -> field, least recently used first
_GEODESICS_MB = 96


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


def narrowest_passage(occ_map, start, target) -> float | None:
    """Width (m) of the narrowest free passage on the widest-clearance route from ``start`` to the target box's
    centre (twice the smallest distance to a non-free cell along it), or None when no free route exists.
    Used to explain why a start is not winning."""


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
    """``bool (rows, cols)``: the footprint cells (``footprint.footprint_cells``) 8-connected through footprint
    cells to one of ``sources_rc`` ``(N, 2)`` (row, col; a source on a free cell counts as a footprint cell, one
    off the map or not free is ignored): where a robot's centre can get on the map ``occ``."""
    occ = np.asarray(occ)
    centres = footprint_cells(occ, resolution, radius)
    src = [(int(r), int(c)) for r, c in np.asarray(sources_rc).reshape(-1, 2)
           if 0 <= r < occ.shape[0] and 0 <= c < occ.shape[1] and occ[int(r), int(c)] == FREE]
    for r, c in src:
        centres[r, c] = True
    labels, _ = ndimage.label(centres, structure=np.ones((3, 3), dtype=int))
    keep = sorted({int(labels[r, c]) for r, c in src})
    return np.isin(labels, keep) if keep else np.zeros(occ.shape, dtype=bool)
