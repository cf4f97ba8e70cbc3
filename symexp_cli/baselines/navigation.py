"""The baselines' navigation stack (paper section IV-B): costmap, A*, pure pursuit and the goal follower.

Both baselines (``frontier``, ``rrt``) drive the same robots, with the same input bounds, through an
ordinary navigation stack and without the symbolic guarantees, tuned as their authors and ROS's navigation
stack do by default:

* a **costmap** of the merged known map (``Costmap``): the inscribed radius is the robot radius plus
  costmap_2d's ``footprint_padding`` 0.03 m (the rrt_exploration tutorials' value); a cell whose centre is
  closer than that plus half a cell diagonal to an occupied cell centre is lethal; outside it, costmap_2d's
  inflation cost ``252 exp(-cost_scaling (d - inscribed))`` out to ``inflation_radius`` (ROS defaults 0.55 m
  and 10, also the tutorials' values). Unknown cells are not traversable (a goal may border them);
* **A*** on that costmap (``plan_path``, 8-connected, no corner cutting, navfn's cell cost
  ``neutral + 0.8 cost`` with neutral 50, i.e. step length times ``1 + 0.016 cost``; octile heuristic);
  Dijkstra from a robot (``cost_to_all``) gives the path cost to every cell;
* **pure pursuit** (``pure_pursuit``), lookahead 0.4 m, shortened while the chord to the lookahead point
  would leave the traversable cells (so the follower does not cut known corners), saturated to the input
  bounds: the unicycle gets the pure-pursuit curvature ``2 y_l / L^2`` with ``v`` lowered until
  ``|v k| <= omega_max`` (regulated pure pursuit) and turns in place when the lookahead point is more than
  45 degrees off its heading; an omni robot gets the velocity towards the lookahead point, scaled into its
  input box. Neither moves further than the lookahead point or the goal within one sampling period. Paths
  are replanned every 2 s and whenever a remaining path cell becomes untraversable; a goal without progress
  for 30 s is abandoned (explore_lite's ``progress_timeout``). An idle robot holds its position (it undoes
  the drift of the last period, as odometry and localization would).

Goals that were reached or abandoned are blacklisted (0.3 m; 0.5 m for RRT centroids): whatever frontier is
left there borders space no scan from there reaches, such as the inside of an obstacle, and would otherwise
draw a robot back forever.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np
from scipy import ndimage

from ..maps import FREE, OCCUPIED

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


# -------------------------------------------------------------------------------------------- path search
_DR = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DC = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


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
        u = heap[0]
        size -= 1
        pos[u] = -1
        if size > 0:
            last = heap[size]
            i = 0
            while True:  # sift down
                l = 2 * i + 1
                if l >= size:
                    break
                m = l
                if l + 1 < size and key[heap[l + 1]] < key[heap[l]]:
                    m = l + 1
                if key[heap[m]] < key[last]:
                    heap[i] = heap[m]
                    pos[heap[i]] = i
                    i = m
                else:
                    break
            heap[i] = last
            pos[last] = i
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
                i = pos[v]
                if i < 0:
                    i = size
                    size += 1
                while i > 0:  # sift up
                    p = (i - 1) // 2
                    if key[heap[p]] > key[v]:
                        heap[i] = heap[p]
                        pos[heap[i]] = i
                        i = p
                    else:
                        break
                heap[i] = v
                pos[v] = i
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


# ------------------------------------------------------------------------------------------- pure pursuit
def lookahead_point(path: np.ndarray, index: int, p: np.ndarray, lookahead: float) -> tuple[np.ndarray, int]:
    """The point of the polyline ``path`` ``(K, 2)`` at distance ``lookahead`` from ``p`` beyond the path
    vertex nearest to ``p`` (searched from ``index`` on); the last point when the path ends closer. Returns
    ``(point (2,), nearest vertex index)``."""
    window = path[index:index + 40]
    j = index + int(np.argmin(((window - p) ** 2).sum(axis=1)))
    for k in range(j + 1, len(path)):
        if np.hypot(*(path[k] - p)) >= lookahead:
            a, b = path[k - 1], path[k]
            d = b - a
            f = a - p
            qa, qb, qc = d @ d, 2 * (f @ d), f @ f - lookahead ** 2
            disc = max(qb * qb - 4 * qa * qc, 0.0)
            s = (-qb + math.sqrt(disc)) / (2 * qa) if qa > 0 else 1.0
            return a + min(max(s, 0.0), 1.0) * d, j
    return path[-1].copy(), j


def pure_pursuit(kind: str, pose, target, remaining: float, lower, upper, tau: float,
                 rotate_threshold: float = math.pi / 4) -> tuple[np.ndarray, bool]:
    """One pure-pursuit command towards the lookahead point ``target`` ``(2,)``, saturated to the input
    bounds ``lower``, ``upper`` (per input). ``remaining`` (m) is the distance left to the goal: the command
    does not overshoot it within one period ``tau``. Returns ``(input, turning_in_place)``.

    ``kind`` "unicycle": inputs ``(v, omega)``; "omni": ``(vx, vy)``.
    """
    p = np.asarray(pose, dtype=float)
    dx, dy = target[0] - p[0], target[1] - p[1]
    dist = math.hypot(dx, dy)
    if kind == "unicycle":
        v_max, om_max, om_min = upper[0], upper[1], lower[1]
        if dist < 1e-9:
            return np.array([0.0, 0.0]), False
        th = p[2]
        xl = math.cos(th) * dx + math.sin(th) * dy
        yl = -math.sin(th) * dx + math.cos(th) * dy
        alpha = math.atan2(yl, xl)
        if abs(alpha) > rotate_threshold:
            return np.array([0.0, float(np.clip(alpha / tau, om_min, om_max))]), True
        k = 2.0 * yl / (dist * dist)
        v = min(v_max, remaining / tau)
        om_lim = om_max if k >= 0 else -om_min
        if abs(k) * v > om_lim:
            v = om_lim / abs(k)
        v = float(np.clip(v, max(lower[0], 0.0), v_max))
        return np.array([v, float(np.clip(k * v, om_min, om_max))]), False
    if dist < 1e-9:
        return np.zeros(2), False
    direction = np.array([dx, dy]) / dist
    with np.errstate(divide="ignore"):
        box = np.where(direction >= 0, np.asarray(upper, float) / np.maximum(direction, 1e-12),
                       np.asarray(lower, float) / np.minimum(direction, -1e-12))
    speed = min(float(box.min()), remaining / tau)
    return np.clip(direction * speed, lower, upper), False


# ------------------------------------------------------------------------------------ the shared follower
class GoalFollower:
    """Goals, A* paths and pure pursuit for every robot; subclasses choose the goals (``_assign``)."""

    name = "baseline"
    DEFAULTS = {
        "lookahead_m": 0.4,
        "goal_tolerance_m": 0.1,
        "replan_every_s": 2.0,
        "progress_timeout_s": 30.0,
        "inflation_radius_m": 0.55,
        "cost_scaling_factor": 10.0,
        "footprint_padding_m": 0.03,
        "rotate_threshold_rad": math.pi / 4,
        "blacklist_radius_m": 0.3,
    }

    def __init__(self, **params):
        unknown = set(params) - set(self.DEFAULTS)
        if unknown:
            raise ValueError(f"unknown {self.name} planner parameter(s) {sorted(unknown)}")
        self.params = {**self.DEFAULTS, **params}

    # --------------------------------------------------------------------------------- interface
    def reset(self, team, world, rng, episode_dir) -> None:
        self.team = team
        self.world = world
        self.rng = rng
        self.ids = list(team.ids)
        self.robots = [e.robot for e in team.robots]
        self.radii = [e.radius for e in team.robots]
        self.tau = world.sampling_time
        self.lower = [np.array([ax.min() for ax in r.input_axes]) for r in self.robots]
        self.upper = [np.array([ax.max() for ax in r.input_axes]) for r in self.robots]
        n = len(self.ids)
        self.goal = [None] * n          # world (2,) of the goal cell centre
        self.goal_cell = [None] * n
        self.path = [None] * n
        self.path_index = [0] * n
        self.planned_at = [-10 ** 9] * n
        self.best_distance = [math.inf] * n
        self.progress_at = [0] * n
        self.hold = [None] * n
        self.blacklist: list[np.ndarray] = []
        self.round = 0
        self._events: list[dict] = []
        self._replan_steps = max(1, int(round(self.params["replan_every_s"] / self.tau)))
        self._timeout_steps = max(1, int(round(self.params["progress_timeout_s"] / self.tau)))

    def act(self, step, merged_map, poses):
        t0 = time.perf_counter()
        self._events = []
        costmaps = self._costmaps(merged_map)
        self._check_goals(step, merged_map, poses, costmaps)
        if self._assign(step, merged_map, poses, costmaps):
            self.round += 1
        inputs = []
        for i in range(len(self.ids)):
            inputs.append(self._follow(i, step, poses[i], costmaps[i]))
        done = self._done(step)
        info = {"planning_s": time.perf_counter() - t0, "events": self._events,
                "targets": {self.ids[i]: self._box(g) for i, g in enumerate(self.goal) if g is not None}}
        if self.round:
            info["round"] = self.round
        return inputs, done, info

    # ----------------------------------------------------------------------------------- helpers
    def _costmaps(self, merged):
        by_radius = {}
        out = []
        for r in self.radii:
            if r not in by_radius:
                by_radius[r] = Costmap(merged.occ, merged.resolution, merged.origin, r,
                                       self.params["inflation_radius_m"], self.params["cost_scaling_factor"],
                                       self.params["footprint_padding_m"])
            out.append(by_radius[r])
        return out

    def _box(self, g, half=0.1):
        return [float(g[0] - half), float(g[0] + half), float(g[1] - half), float(g[1] + half)]

    def _set_goal(self, i, step, cell, cm, why, **extra):
        self.goal_cell[i] = (int(cell[0]), int(cell[1]))
        self.goal[i] = cm.centre(*cell)
        self.path[i] = None
        self.planned_at[i] = -10 ** 9
        self.best_distance[i] = math.inf
        self.progress_at[i] = step
        self._events.append({"type": "assignment", "robot": self.ids[i],
                             "goal": [round(float(v), 6) for v in self.goal[i]], "reason": why, **extra})

    def _drop_goal(self, i, why, blacklist=False):
        if self.goal[i] is None:
            return
        self._events.append({"type": f"goal_{why}", "robot": self.ids[i],
                             "goal": [round(float(v), 6) for v in self.goal[i]]})
        if blacklist:
            self.blacklist.append(self.goal[i].copy())
        self.goal[i] = None
        self.goal_cell[i] = None
        self.path[i] = None

    def _check_goals(self, step, merged, poses, costmaps):
        for i, g in enumerate(self.goal):
            if g is None:
                continue
            d = float(np.hypot(*(poses[i][:2] - g)))
            if d <= self.params["goal_tolerance_m"]:
                # Seen from there already: what frontier is left there borders space no scan reaches.
                self._drop_goal(i, "reached", blacklist=True)
                continue
            if d < self.best_distance[i] - 0.02:
                self.best_distance[i] = d
                self.progress_at[i] = step
            if step - self.progress_at[i] >= self._timeout_steps:
                self._drop_goal(i, "abandoned", blacklist=True)
                continue
            if not self._goal_still_valid(i, merged, costmaps[i]):
                self._drop_goal(i, "obsolete")

    def _follow(self, i, step, pose, cm):
        if self.goal[i] is None:
            return self._hold(i, pose)
        self.hold[i] = None
        path = self.path[i]
        blocked = path is None
        if path is not None:
            rest = path[self.path_index[i] + 1:]
            if len(rest):
                rows = np.floor((rest[:, 1] - cm.origin[1]) / cm.resolution).astype(np.int64)
                cols = np.floor((rest[:, 0] - cm.origin[0]) / cm.resolution).astype(np.int64)
                blocked = not bool(cm.traversable[rows, cols].all())
        if path is None or blocked or step - self.planned_at[i] >= self._replan_steps:
            new = plan_path(cm, pose[:2], self.goal_cell[i])
            if new is None:
                self._drop_goal(i, "unreachable", blacklist=True)
                return self._hold(i, pose)
            self.path[i] = path = new
            self.path_index[i] = 0
            self.planned_at[i] = step
        # The chord to the lookahead point must not cut a corner of the costmap: shorten it until it does not.
        lookahead = self.params["lookahead_m"]
        index = self.path_index[i]
        for _ in range(4):
            target, self.path_index[i] = lookahead_point(path, index, pose[:2], lookahead)
            if cm.segment_free(pose[:2], target):
                break
            lookahead *= 0.5
        else:
            target = path[min(self.path_index[i] + 1, len(path) - 1)]
        remaining = min(float(np.hypot(*(path[-1] - pose[:2]))), float(np.hypot(*(target - pose[:2]))))
        kind = "unicycle" if self.robots[i].model.name.startswith("unicycle") else "omni"
        u, turning = pure_pursuit(kind, pose, target, remaining, self.lower[i], self.upper[i],
                                  self.tau, self.params["rotate_threshold_rad"])
        if turning:
            self.progress_at[i] = step  # turning towards the path is progress for a unicycle
        return u

    def _hold(self, i, pose) -> np.ndarray:
        """Keep an idle robot where it stopped (as wheel odometry and localization would), undoing the drift
        of the last period: the omni robot moves back, the unicycle only along its heading."""
        if self.hold[i] is None:
            self.hold[i] = np.asarray(pose[:2], dtype=float).copy()
        back = (self.hold[i] - pose[:2]) / self.tau
        if self.robots[i].model.name.startswith("unicycle"):
            v = math.cos(pose[2]) * back[0] + math.sin(pose[2]) * back[1]
            return np.clip(np.array([v, 0.0]), self.lower[i], self.upper[i])
        return np.clip(back, self.lower[i], self.upper[i])

    def _blacklisted(self, xy) -> np.ndarray:
        """Which points ``(K, 2)`` lie within ``blacklist_radius_m`` of a goal reached or abandoned before."""
        radius = self.params["blacklist_radius_m"]
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        bad = np.asarray(self.blacklist).reshape(-1, 2)
        if len(bad) == 0:
            return np.zeros(len(xy), dtype=bool)
        return (((xy[:, None, :] - bad[None, :, :]) ** 2).sum(axis=2) < radius * radius).any(axis=1)

    # ---------------------------------------------------------------------------- subclass hooks
    def _goal_still_valid(self, i, merged, cm) -> bool:
        return True

    def _assign(self, step, merged, poses, costmaps) -> bool:
        raise NotImplementedError

    def _done(self, step) -> bool:
        raise NotImplementedError
