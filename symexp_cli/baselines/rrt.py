"""The RRT baseline of the paper's comparison (section IV-B; Umari and Mukhopadhyay 2017).

``RRTPlanner`` (Umari and Mukhopadhyay 2017, their ``rrt_exploration`` package): one global RRT rooted at the
first robot's start and one local RRT per robot grow on the merged map, 100 iterations per simulated second
each (their nodes' 100 Hz loop), steer length ``eta`` 1.0 m (their multi-robot launch files); an edge that
runs into unknown space marks a frontier point there, after which a local tree restarts at its robot. The
filter clusters the points by mean shift (flat kernel, bandwidth 0.3 m as in their ``filter.py``) and drops
centroids in high costmap cost (their threshold 70 of 100, i.e. within about 3 cm outside the lethal zone) or
with less than 0.2 m^2 of unknown within 0.5 m. The assigner (``assigner.py``) scores each centroid by
information gain (unknown area within ``info_radius`` 1.0 m, discounted by the area shared with robots'
assigned points) times ``info_multiplier`` 3.0 minus the Euclidean distance, doubling the gain within
``hysteresis_radius`` 3.0 m (``hysteresis_gain`` 2.0); it picks the best (robot, centroid) pair among idle
robots, or among all robots when none is idle, about twice a second (their 0.5 s delay after an
assignment). A centroid no path can reach is skipped (move_base would abort it). The episode ends by the
stopping rule every planner shares (``maps.completion``): ``complete``, or ``stuck`` when for
``done_patience_s`` no robot has a goal and no centroid is reachable while open frontiers remain.

It drives its robots through the shared navigation stack (``follower``, ``costmap``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..maps.occupancy import UNKNOWN
from .follower import GoalFollower


# ----------------------------------------------------------------------------------------------------- RRT
@nb.njit(cache=True)
def _nearest(V, head, nxt, bx0, by0, bs, nbx, nby, x, y):
    """Index of the tree vertex nearest to ``(x, y)`` via the bucket grid (rings of buckets outwards)."""
    cx = min(max(int(math.floor((x - bx0) / bs)), 0), nbx - 1)
    cy = min(max(int(math.floor((y - by0) / bs)), 0), nby - 1)
    best = -1
    best_d = np.inf
    for ring in range(max(nbx, nby) + 1):
        for by in range(cy - ring, cy + ring + 1):
            if by < 0 or by >= nby:
                continue
            edge_row = by == cy - ring or by == cy + ring
            step = 1 if edge_row else 2 * ring
            bx = cx - ring
            while bx <= cx + ring:
                if 0 <= bx < nbx:
                    j = head[by * nbx + bx]
                    while j >= 0:
                        d = (V[j, 0] - x) ** 2 + (V[j, 1] - y) ** 2
                        if d < best_d or (d == best_d and j < best):
                            best_d = d
                            best = j
                        j = nxt[j]
                if step == 0:
                    break
                bx += step
        if best >= 0 and math.sqrt(best_d) <= ring * bs:
            break
    return best


@nb.njit(cache=True)
def _insert(V, head, nxt, bx0, by0, bs, nbx, nby, j):
    cx = min(max(int(math.floor((V[j, 0] - bx0) / bs)), 0), nbx - 1)
    cy = min(max(int(math.floor((V[j, 1] - by0) / bs)), 0), nby - 1)
    nxt[j] = head[cy * nbx + cx]
    head[cy * nbx + cx] = j


@nb.njit(cache=True)
def _grow(V, n_vertices, head, nxt, bx0, by0, bs, nbx, nby, occ, res, ox, oy, eta, samples, reset, rx, ry,
          found):
    """Grow an RRT frontier detector by ``len(samples)`` iterations (rrt_exploration's loop body).

    Nearest vertex, steer by ``eta``, then walk the new edge in steps of ``res``: an occupied cell (or the
    outside of the grid) rejects it, an unknown cell makes the point reached a frontier point (written to
    ``found``), otherwise the end becomes a vertex. With ``reset`` (local trees) the tree restarts at
    ``(rx, ry)`` after each detection. Returns ``(n_vertices, n_found)``.
    """
    rows, cols = occ.shape
    n_found = 0
    for s in range(samples.shape[0]):
        xr = samples[s, 0]
        yr = samples[s, 1]
        j = _nearest(V, head, nxt, bx0, by0, bs, nbx, nby, xr, yr)
        xn = V[j, 0]
        yn = V[j, 1]
        d = math.hypot(xr - xn, yr - yn)
        if d <= eta:
            xe, ye = xr, yr
        else:
            xe = xn + eta * (xr - xn) / d
            ye = yn + eta * (yr - yn) / d
        length = math.hypot(xe - xn, ye - yn)
        steps = int(math.ceil(length / res))
        status = 1
        xi, yi = xn, yn
        for q in range(1, steps + 1):
            f = min(1.0, q * res / length) if length > 0 else 1.0
            xi = xn + f * (xe - xn)
            yi = yn + f * (ye - yn)
            c = int(math.floor((xi - ox) / res))
            r = int(math.floor((yi - oy) / res))
            if r < 0 or r >= rows or c < 0 or c >= cols or occ[r, c] == 1:
                status = 0
                break
            if occ[r, c] == -1:
                status = -1
                break
        if status == -1:
            found[n_found, 0] = xi
            found[n_found, 1] = yi
            n_found += 1
            if reset:
                head[:] = -1
                V[0, 0] = rx
                V[0, 1] = ry
                n_vertices = 1
                _insert(V, head, nxt, bx0, by0, bs, nbx, nby, 0)
        elif status == 1 and steps > 0:
            V[n_vertices, 0] = xe
            V[n_vertices, 1] = ye
            _insert(V, head, nxt, bx0, by0, bs, nbx, nby, n_vertices)
            n_vertices += 1
    return n_vertices, n_found


class RRTTree:
    """An RRT frontier detector over the map extent ``(xmin, xmax, ymin, ymax)``, rooted at ``root``."""

    def __init__(self, root, extent, eta: float, bucket: float, local: bool):
        self.extent = extent
        self.eta = float(eta)
        self.local = local
        self.bs = float(bucket)
        self.nbx = max(1, int(math.ceil((extent[1] - extent[0]) / self.bs)))
        self.nby = max(1, int(math.ceil((extent[3] - extent[2]) / self.bs)))
        self.V = np.zeros((1024, 2))
        self.nxt = np.full(1024, -1, dtype=np.int64)
        self.head = np.full(self.nbx * self.nby, -1, dtype=np.int64)
        self.V[0] = root[:2]
        self.n = 1
        _insert(self.V, self.head, self.nxt, extent[0], extent[2], self.bs, self.nbx, self.nby, 0)

    def grow(self, occ, res, origin, samples, robot_xy=None) -> np.ndarray:
        """Run ``len(samples)`` iterations; returns the frontier points found ``(K, 2)``."""
        need = self.n + len(samples) + 1
        if need > len(self.V):
            cap = max(need, 2 * len(self.V))
            self.V = np.concatenate([self.V, np.zeros((cap - len(self.V), 2))])
            self.nxt = np.concatenate([self.nxt, np.full(cap - len(self.nxt), -1, dtype=np.int64)])
        found = np.zeros((len(samples), 2))
        rx, ry = (robot_xy[0], robot_xy[1]) if robot_xy is not None else (0.0, 0.0)
        self.n, k = _grow(self.V, self.n, self.head, self.nxt, self.extent[0], self.extent[2], self.bs, self.nbx,
                          self.nby, np.ascontiguousarray(occ), float(res), float(origin[0]), float(origin[1]),
                          self.eta, samples, self.local, float(rx), float(ry), found)
        return found[:k]


def mean_shift(points: np.ndarray, bandwidth: float, max_iter: int = 300) -> np.ndarray:
    """Mean-shift cluster centres of ``points`` ``(K, 2)`` with a flat kernel (as scikit-learn's MeanShift
    with every point a seed): each seed moves to the mean of the points within ``bandwidth`` until it moves
    less than ``1e-3 * bandwidth``; centres are ranked by how many points lie within ``bandwidth`` and one
    closer than ``bandwidth`` to a better-ranked centre is dropped. Returns ``(C, 2)``."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) <= 1:
        return pts.copy()
    bw2 = bandwidth * bandwidth
    centres = pts.copy()
    for _ in range(max_iter):
        within = ((centres[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2) <= bw2
        count = within.sum(axis=1)
        new = np.where(count[:, None] > 0, (within @ pts) / np.maximum(count, 1)[:, None], centres)
        shift = np.sqrt(((new - centres) ** 2).sum(axis=1)).max()
        centres = new
        if shift < 1e-3 * bandwidth:
            break
    intensity = (((centres[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2) <= bw2).sum(axis=1)
    order = np.lexsort((centres[:, 1], centres[:, 0], -intensity))
    centres = centres[order]
    close = ((centres[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2) < bw2
    keep = np.ones(len(centres), dtype=bool)
    for q in range(len(centres)):
        if keep[q]:
            keep[q + 1:] &= ~close[q, q + 1:]
    return centres[keep]


def information_gain(occ: np.ndarray, resolution: float, origin, points, radius: float) -> np.ndarray:
    """Unknown area (m^2) within ``radius`` of each point ``(K, 2)``: cells whose centre lies in the disc
    (rrt_exploration's ``informationGain``)."""
    occ = np.asarray(occ)
    rows, cols = occ.shape
    out = np.zeros(len(points))
    reach = int(math.ceil(radius / resolution)) + 1
    for q, p in enumerate(np.asarray(points, dtype=float).reshape(-1, 2)):
        c = int(math.floor((p[0] - origin[0]) / resolution))
        r = int(math.floor((p[1] - origin[1]) / resolution))
        r0, r1 = max(0, r - reach), min(rows, r + reach + 1)
        c0, c1 = max(0, c - reach), min(cols, c + reach + 1)
        if r0 >= r1 or c0 >= c1:
            continue
        yy = origin[1] + (np.arange(r0, r1) + 0.5) * resolution
        xx = origin[0] + (np.arange(c0, c1) + 0.5) * resolution
        disc = (xx[None, :] - p[0]) ** 2 + (yy[:, None] - p[1]) ** 2 <= radius * radius
        out[q] = np.count_nonzero(disc & (occ[r0:r1, c0:c1] == UNKNOWN)) * resolution ** 2
    return out


def _shared_unknown(occ, resolution, origin, a, b, radius) -> float:
    """Unknown area within ``radius`` of both points ``a`` and ``b`` (the assigner's ``discount``)."""
    if np.hypot(*(np.asarray(a) - np.asarray(b))) > 2 * radius:
        return 0.0
    occ = np.asarray(occ)
    rows, cols = occ.shape
    reach = int(math.ceil(radius / resolution)) + 1
    c = int(math.floor((a[0] - origin[0]) / resolution))
    r = int(math.floor((a[1] - origin[1]) / resolution))
    r0, r1 = max(0, r - reach), min(rows, r + reach + 1)
    c0, c1 = max(0, c - reach), min(cols, c + reach + 1)
    if r0 >= r1 or c0 >= c1:
        return 0.0
    yy = origin[1] + (np.arange(r0, r1) + 0.5) * resolution
    xx = origin[0] + (np.arange(c0, c1) + 0.5) * resolution
    in_a = (xx[None, :] - a[0]) ** 2 + (yy[:, None] - a[1]) ** 2 <= radius * radius
    in_b = (xx[None, :] - b[0]) ** 2 + (yy[:, None] - b[1]) ** 2 <= radius * radius
    return float(np.count_nonzero(in_a & in_b & (occ[r0:r1, c0:c1] == UNKNOWN)) * resolution ** 2)


class RRTPlanner(GoalFollower):
    """Multi-robot RRT exploration (Umari and Mukhopadhyay 2017); see the module docstring."""

    name = "rrt"
    DEFAULTS = {
        **GoalFollower.DEFAULTS,
        "eta_local_m": 1.0,
        "eta_global_m": 1.0,
        "iterations_per_s": 100,
        "bandwidth_m": 0.3,
        "info_radius_m": 1.0,
        "info_multiplier": 3.0,
        "hysteresis_radius_m": 3.0,
        "hysteresis_gain": 2.0,
        "costmap_clearing_threshold": 70,
        "min_filter_gain_m2": 0.2,
        "assignment_delay_s": 0.5,
        "goal_search_m": 0.5,
        "done_patience_s": 10.0,
        "blacklist_radius_m": 0.5,
    }

    def reset(self, team, world, rng, episode_dir) -> None:
        super().reset(team, world, rng, episode_dir)
        ox, oy = world.origin
        rows, cols = world.shape
        self.extent = (ox, ox + cols * world.resolution, oy, oy + rows * world.resolution)
        bucket = 2.0 * world.resolution
        starts = [e.start for e in team.robots]
        self.global_tree = RRTTree(starts[0], self.extent, self.params["eta_global_m"], bucket, local=False)
        self.local_trees = [RRTTree(s, self.extent, self.params["eta_local_m"], bucket, local=True) for s in starts]
        self.centroids = np.zeros((0, 2))
        self.assigned_point = [np.asarray(s[:2], dtype=float).copy() for s in starts]
        self.iterations = max(1, int(round(self.params["iterations_per_s"] * self.tau)))
        self.cycles = max(1, int(round(self.tau / self.params["assignment_delay_s"])))
        self._idle_since = None
        self._reachable_any = True
        # Costmap value 70 on the 0..100 OccupancyGrid scale is costmap_2d cost ~180 (its translation table).
        thr = self.params["costmap_clearing_threshold"]
        self._cost_threshold = 1.0 + (thr - 1.0) * 251.0 / 97.0

    def _sample(self):
        x0, x1, y0, y1 = self.extent
        u = self.rng.random((self.iterations, 2))
        return np.ascontiguousarray(np.stack([x0 + u[:, 0] * (x1 - x0), y0 + u[:, 1] * (y1 - y0)], axis=1))

    def _detect_and_filter(self, merged, poses, costmaps):
        occ, res, origin = merged.occ, merged.resolution, merged.origin
        found = [self.global_tree.grow(occ, res, origin, self._sample())]
        for i, tree in enumerate(self.local_trees):
            found.append(tree.grow(occ, res, origin, self._sample(), robot_xy=poses[i][:2]))
        points = np.concatenate([self.centroids] + found)
        centres = mean_shift(points, self.params["bandwidth_m"]) if len(points) else points
        if len(centres) == 0:
            self.centroids = centres.reshape(0, 2)
            return
        keep = np.ones(len(centres), dtype=bool)
        for cm in {id(c): c for c in costmaps}.values():
            for q, p in enumerate(centres):
                r, c = cm.cell(p)
                if not cm.inside(r, c) or (cm.occ[r, c] != UNKNOWN and cm.cost[r, c] > self._cost_threshold):
                    keep[q] = False
        gain = information_gain(occ, res, origin, centres, 0.5 * self.params["info_radius_m"])
        keep &= gain >= self.params["min_filter_gain_m2"]
        keep &= ~self._blacklisted(centres)
        self.centroids = centres[keep]

    def _goal_cell_near(self, reachable, cm, point):
        """The reachable cell nearest to ``point`` within ``goal_search_m`` (navfn's goal tolerance)."""
        reach = int(math.ceil(self.params["goal_search_m"] / cm.resolution))
        r, c = cm.cell(point)
        r0, r1 = max(0, r - reach), min(cm.shape[0], r + reach + 1)
        c0, c1 = max(0, c - reach), min(cm.shape[1], c + reach + 1)
        if r0 >= r1 or c0 >= c1:
            return None
        rr, cc = np.nonzero(reachable[r0:r1, c0:c1])
        if len(rr) == 0:
            return None
        xy = np.stack([cm.origin[0] + (cc + c0 + 0.5) * cm.resolution,
                       cm.origin[1] + (rr + r0 + 0.5) * cm.resolution], axis=1)
        d2 = ((xy - point) ** 2).sum(axis=1)
        ok = d2 <= self.params["goal_search_m"] ** 2
        if not ok.any():
            return None
        q = np.flatnonzero(ok)[np.argmin(d2[ok])]
        return int(rr[q] + r0), int(cc[q] + c0)

    def _assign(self, step, merged, poses, costmaps) -> bool:
        self._detect_and_filter(merged, poses, costmaps)
        p = self.params
        occ, res, origin = merged.occ, merged.resolution, merged.origin
        assigned = False
        self._reachable_any = False
        if len(self.centroids) == 0:
            return False
        dists = {}
        for _ in range(self.cycles):
            base_gain = information_gain(occ, res, origin, self.centroids, p["info_radius_m"])
            gain = base_gain.copy()
            for i in range(len(self.ids)):
                for q in range(len(self.centroids)):
                    gain[q] -= _shared_unknown(occ, res, origin, self.centroids[q], self.assigned_point[i],
                                               p["info_radius_m"])
            idle = [i for i, g in enumerate(self.goal) if g is None]
            candidates = idle if idle else list(range(len(self.ids)))
            best = None
            for i in candidates:
                if i not in dists:
                    dists[i] = costmaps[i].reachable_from(poses[i][:2])
                pos = poses[i][:2]
                for q, c in enumerate(self.centroids):
                    cost = float(np.hypot(*(pos - c)))
                    g = gain[q]
                    if cost <= p["hysteresis_radius_m"]:
                        g *= p["hysteresis_gain"]
                    if not idle and np.hypot(*(c - self.assigned_point[i])) < p["hysteresis_radius_m"]:
                        g = base_gain[q] * p["hysteresis_gain"]
                    revenue = g * p["info_multiplier"] - cost
                    if best is not None and revenue <= best[0]:
                        continue
                    cell = self._goal_cell_near(dists[i], costmaps[i], c)
                    if cell is None:
                        continue
                    best = (revenue, i, q, cell)
            if best is None:
                break
            self._reachable_any = True
            revenue, i, q, cell = best
            centre = costmaps[i].centre(*cell)
            if self.goal[i] is None or np.hypot(*(centre - self.goal[i])) > 1e-9:
                self._set_goal(i, step, cell, costmaps[i], "revenue", revenue=round(float(revenue), 6),
                               centroid=[round(float(v), 6) for v in self.centroids[q]])
                assigned = True
            self.assigned_point[i] = self.centroids[q].copy()
        return assigned

    def _gave_up(self, step) -> bool:
        idle = all(g is None for g in self.goal) and not self._reachable_any
        if not idle:
            self._idle_since = None
            return False
        if self._idle_since is None:
            self._idle_since = step
        return (step - self._idle_since) * self.tau >= self.params["done_patience_s"]
