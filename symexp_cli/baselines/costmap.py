"""The baselines' costmap and global planner (paper section IV-B), tuned as ROS's navigation stack is by default.

* a **costmap** of the merged known map (``Costmap``): the inscribed radius is the robot radius plus
  costmap_2d's ``footprint_padding`` 0.03 m (the rrt_exploration tutorials' value); a cell whose centre is
  closer than that plus half a cell diagonal to an occupied cell centre is lethal; outside it, costmap_2d's
  inflation cost ``252 exp(-cost_scaling (d - inscribed))`` out to ``inflation_radius`` (ROS defaults 0.55 m
  and 10, also the tutorials' values). Unknown cells are not traversable (a goal may border them);
* **A*** on that costmap (``plan_path``, 8-connected, no corner cutting, navfn's cell cost
  ``neutral + 0.8 cost`` with neutral 50, i.e. step length times ``1 + 0.016 cost``; octile heuristic);
  Dijkstra from a robot (``cost_to_all``) gives the path cost to every cell;
* **people** (``PeopleLayer``, issue 24): as nav2's obstacle layer fed by a people tracker, every detected
  person is an obstacle disc of its reported radius at its last reported position (``mark_people``), inflated
  like any obstacle, and cleared when its last detection is older than ``timeout_s`` (1 s) or the person is
  detected elsewhere. Reactive, with no guarantee: a person who walks faster than the robot can stop, or
  out of a blind spot, still meets it."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy import ndimage

from ..maps.occupancy import FREE, OCCUPIED

LETHAL = 253.0
NAVFN_COST_FACTOR = 0.8 / 50.0   # navfn: cell cost = COST_NEUTRAL (50) + COST_FACTOR (0.8) * costmap cost


# ------------------------------------------------------------------------------------------------ costmap
class Costmap:
    """A costmap of a known map for a robot of radius ``radius`` (arrays ``(rows, cols)``, row 0 = lowest y).

    ``clearance``: metres from each cell centre to the nearest occupied cell centre (inf if none). The
    inscribed radius is ``radius + padding`` (costmap_2d's ``footprint_padding``); a cell is lethal when its
    clearance is below the inscribed radius plus half a cell diagonal, so a robot centred anywhere in a
    traversable cell keeps its padded footprint off every known occupied square. ``cost``: 0..252 inflation
    cost ``252 exp(-cost_scaling (clearance - inscribed))`` within ``inflation_radius``, ``LETHAL`` in the
    lethal zone; ``traversable``: known free and not lethal; ``multiplier``: the per-cell factor on the step
    length used by the path search.
    """

    def __init__(self, occ, resolution, origin, radius, inflation_radius=0.55, cost_scaling=10.0, padding=0.03):
        occ = np.asarray(occ)
        self.occ = occ
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.radius = float(radius)
        self.inscribed = float(radius) + float(padding)
        occupied = occ == OCCUPIED
        if occupied.any():
            self.clearance = ndimage.distance_transform_edt(~occupied) * self.resolution
        else:
            self.clearance = np.full(occ.shape, np.inf)
        lethal = self.clearance < self.inscribed + self.resolution * math.sqrt(0.5)
        cost = 252.0 * np.exp(-cost_scaling * np.maximum(self.clearance - self.inscribed, 0.0))
        cost[self.clearance > inflation_radius] = 0.0
        cost[lethal] = LETHAL
        self.cost = cost
        self.traversable = np.ascontiguousarray((occ == FREE) & ~lethal)
        self.multiplier = np.ascontiguousarray(1.0 + NAVFN_COST_FACTOR * np.minimum(cost, 252.0))
        self._components = None

    @property
    def shape(self):
        return self.occ.shape

    def cell(self, xy) -> tuple[int, int]:
        c = int(math.floor((xy[0] - self.origin[0]) / self.resolution))
        r = int(math.floor((xy[1] - self.origin[1]) / self.resolution))
        return r, c

    def centre(self, r, c) -> np.ndarray:
        return np.array([self.origin[0] + (c + 0.5) * self.resolution, self.origin[1] + (r + 0.5) * self.resolution])

    def inside(self, r, c) -> bool:
        return 0 <= r < self.occ.shape[0] and 0 <= c < self.occ.shape[1]

    def traversable_from(self, xy) -> np.ndarray:
        """The traversable mask plus an escape for a robot that sits in the lethal zone (after a disturbance or
        a contact): known free cells within 3 cells of it that are at least as clear as its own cell."""
        r, c = self.cell(xy)
        if not self.inside(r, c) or self.traversable[r, c]:
            return self.traversable
        trav = self.traversable.copy()
        r0, r1 = max(0, r - 3), min(self.shape[0], r + 4)
        c0, c1 = max(0, c - 3), min(self.shape[1], c + 4)
        local = (self.occ[r0:r1, c0:c1] == FREE) & (self.clearance[r0:r1, c0:c1] >= self.clearance[r, c] - 1e-9)
        trav[r0:r1, c0:c1] |= local
        trav[r, c] = True
        return trav

    def reachable_from(self, xy) -> np.ndarray:
        """Cells the path search can reach from ``xy``, bool ``(rows, cols)``. Diagonal moves need both side
        cells, so this is 4-connectivity of ``traversable_from(xy)``."""
        r, c = self.cell(xy)
        if not self.inside(r, c):
            return np.zeros(self.shape, dtype=bool)
        four = ndimage.generate_binary_structure(2, 1)
        if self.traversable[r, c]:
            if self._components is None:
                self._components = ndimage.label(self.traversable, structure=four)[0]
            return self._components == self._components[r, c]
        labels = ndimage.label(self.traversable_from(xy), structure=four)[0]
        return labels == labels[r, c]

    def segment_free(self, a, b) -> bool:
        """Whether the straight move from ``a`` to ``b`` stays in traversable cells (or, near a start in the
        lethal zone, in known free cells no closer to obstacles than the start), sampled every res / 2."""
        a = np.asarray(a, dtype=float)[:2]
        b = np.asarray(b, dtype=float)[:2]
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / (0.5 * self.resolution))))
        pts = a + (np.arange(1, n + 1) / n)[:, None] * (b - a)
        cols = np.floor((pts[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((pts[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        if not (np.all((rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1]))):
            return False
        ok = self.traversable[rows, cols]
        if ok.all():
            return True
        r0, c0 = self.cell(a)
        if not self.inside(r0, c0):
            return False
        own = self.clearance[r0, c0]
        return bool(np.all(ok | ((self.occ[rows, cols] == FREE) & (self.clearance[rows, cols] >= own - 1e-9))))


# --------------------------------------------------------------------------------------------------- people
class PeopleLayer:
    """The people the baselines' costmap holds (module docstring): the last detection of each person
    (``sim.interface.Detection``, duck-typed: ``person``, ``x``, ``y``, ``t``, ``radius``), kept while it is
    at most ``timeout_s`` old."""

    def __init__(self, timeout_s: float = 1.0):
        self.timeout_s = float(timeout_s)
        self.last: dict = {}   # person id -> (x, y, t, radius)

    def update(self, detections) -> None:
        """Take a new batch of detections: a person detected again moves to where it was seen (several
        robots seeing one person at one instant: the first report wins)."""
        fresh: dict = {}
        for d in detections:
            fresh.setdefault(d.person, (float(d.x), float(d.y), float(d.t), float(d.radius)))
        self.last.update(fresh)

    def discs(self, t: float) -> np.ndarray:
        """``(K, 3)`` discs ``(x, y, radius)`` of the people detected at most ``timeout_s`` before ``t``."""
        keep = [(x, y, r) for x, y, td, r in self.last.values() if t - td <= self.timeout_s + 1e-9]
        return np.array(keep, dtype=float).reshape(-1, 3)


def mark_people(occ, resolution: float, origin, discs) -> np.ndarray:
    """``occ`` (int8 ``(rows, cols)``, row 0 = lowest y) with every cell whose centre lies in a person's
    disc ``(x, y, radius)`` marked occupied; the same array when there are no discs (never modified)."""
    discs = np.asarray(discs, dtype=float).reshape(-1, 3)
    if not len(discs):
        return occ
    out = np.array(occ, copy=True)
    rows, cols = out.shape
    for x, y, r in discs:
        c0 = max(0, int(math.floor((x - r - origin[0]) / resolution)))
        c1 = min(cols, int(math.ceil((x + r - origin[0]) / resolution)) + 1)
        r0 = max(0, int(math.floor((y - r - origin[1]) / resolution)))
        r1 = min(rows, int(math.ceil((y + r - origin[1]) / resolution)) + 1)
        if c0 >= c1 or r0 >= r1:
            continue
        cx = origin[0] + (np.arange(c0, c1) + 0.5) * resolution
        cy = origin[1] + (np.arange(r0, r1) + 0.5) * resolution
        inside = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 <= r * r
        out[r0:r1, c0:c1][inside] = OCCUPIED
    return out


# -------------------------------------------------------------------------------------------- path search
_DR = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DC = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


@nb.njit(cache=True, inline="always")
def _place(heap, pos, i, v):
    """Put cell ``v`` at heap slot ``i`` (and remember where it is)."""
    heap[i] = v
    pos[v] = i


@nb.njit(cache=True, inline="always")
def _pop(heap, pos, key, size):
    """Remove the root of the indexed binary heap ``heap[:size]`` (ordered by ``key``); returns ``(root, size)``."""
    u = heap[0]
    size -= 1
    pos[u] = -1
    if size > 0:
        last = heap[size]
        i = 0
        while True:  # sift down
            m = 2 * i + 1
            if m >= size:
                break
            if m + 1 < size and key[heap[m + 1]] < key[heap[m]]:
                m += 1
            if key[heap[m]] >= key[last]:
                break
            _place(heap, pos, i, heap[m])
            i = m
        _place(heap, pos, i, last)
    return u, size


@nb.njit(cache=True, inline="always")
def _push_or_decrease(heap, pos, key, size, v):
    """Insert cell ``v`` (or move it up after its ``key`` decreased); returns the new size."""
    i = pos[v]
    if i < 0:
        i = size
        size += 1
    while i > 0:  # sift up
        p = (i - 1) // 2
        if key[heap[p]] <= key[v]:
            break
        _place(heap, pos, i, heap[p])
        i = p
    _place(heap, pos, i, v)
    return size


@nb.njit(cache=True)
def _search(trav, mult, res, start, goal, dr, dc):
    """A* (Dijkstra when ``goal < 0``) on an 8-connected grid with an indexed binary heap.

    ``trav`` bool and ``mult`` float ``(rows, cols)``; ``start``, ``goal`` flat cell indices. Edge cost =
    step length (``res`` or ``res*sqrt(2)``) times the mean multiplier of its two cells; diagonal moves need
    both side cells traversable. Returns ``(dist, parent)`` per flat cell (inf / -1 where not reached).
    """
    rows, cols = trav.shape
    n = rows * cols
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    heap = np.empty(n, dtype=np.int64)
    key = np.empty(n)
    pos = np.full(n, -1, dtype=np.int64)
    gr = goal // cols if goal >= 0 else 0
    gc = goal % cols if goal >= 0 else 0
    diag = math.sqrt(2.0) - 1.0
    dist[start] = 0.0
    key[start] = 0.0
    heap[0] = start
    pos[start] = 0
    size = 1
    while size > 0:
        u, size = _pop(heap, pos, key, size)
        closed[u] = True
        if u == goal:
            break
        ur = u // cols
        uc = u % cols
        for k in range(8):
            vr = ur + dr[k]
            vc = uc + dc[k]
            if vr < 0 or vr >= rows or vc < 0 or vc >= cols or not trav[vr, vc]:
                continue
            v = vr * cols + vc
            if closed[v]:
                continue
            step = res
            if k >= 4:
                if not trav[ur, vc] or not trav[vr, uc]:
                    continue
                step = res * math.sqrt(2.0)
            nd = dist[u] + step * 0.5 * (mult[ur, uc] + mult[vr, vc])
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                h = 0.0
                if goal >= 0:
                    ax = abs(vc - gc)
                    ay = abs(vr - gr)
                    h = res * (max(ax, ay) + diag * min(ax, ay))
                key[v] = nd + h
                size = _push_or_decrease(heap, pos, key, size, v)
    return dist, parent


def cost_to_all(cm: Costmap, start_xy) -> np.ndarray:
    """Path cost (m, weighted by the costmap) from ``start_xy`` to every cell, ``(rows, cols)``, inf where
    unreachable (Dijkstra)."""
    r, c = cm.cell(start_xy)
    if not cm.inside(r, c):
        return np.full(cm.shape, np.inf)
    trav = np.ascontiguousarray(cm.traversable_from(start_xy))
    dist, _ = _search(trav, cm.multiplier, cm.resolution, r * cm.shape[1] + c, -1, _DR, _DC)
    return dist.reshape(cm.shape)


def plan_path(cm: Costmap, start_xy, goal_rc) -> np.ndarray | None:
    """A* path from ``start_xy`` to the cell ``goal_rc``: ``(K, 2)`` world points (the start, then cell
    centres), or None when the goal is unreachable."""
    r, c = cm.cell(start_xy)
    if not cm.inside(r, c):
        return None
    cols = cm.shape[1]
    goal = int(goal_rc[0]) * cols + int(goal_rc[1])
    trav = np.ascontiguousarray(cm.traversable_from(start_xy))
    dist, parent = _search(trav, cm.multiplier, cm.resolution, r * cols + c, goal, _DR, _DC)
    if not math.isfinite(dist[goal]):
        return None
    cells = [goal]
    while cells[-1] != r * cols + c:
        cells.append(int(parent[cells[-1]]))
    cells.reverse()
    rr, cc = np.divmod(np.array(cells), cols)
    pts = np.stack([cm.origin[0] + (cc + 0.5) * cm.resolution, cm.origin[1] + (rr + 0.5) * cm.resolution], axis=1)
    pts[0] = start_xy[:2]
    return pts
