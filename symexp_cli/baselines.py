"""The two baselines of the paper's comparison (section IV-B; DESIGN section 3, "Baselines (IV-B)").

Both drive the same robots, with the same input bounds, through an ordinary navigation stack and without the
symbolic guarantees, tuned as their authors and ROS's navigation stack do by default:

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

``FrontierPlanner`` (Yamauchi 1997, multi-robot form as in Yamauchi 1998 / explore_lite): frontier cells are
free cells 8-adjacent to unknown ones, clustered by 8-connectivity; clusters shorter than 0.3 m (about a
robot diameter) are dropped. A robot without a goal takes the cluster with the smallest path cost (goal: the
reachable cluster cell nearest to the cluster's centroid); robots are served greedily, cheapest pair first,
and clusters already chosen by another robot are skipped while others remain. A goal is dropped when reached
(0.1 m), when no frontier is left within 0.3 m of it, or when abandoned (then blacklisted). Done when no robot
has a goal and no reachable frontier cluster is left.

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
assignment). A centroid no path can reach is skipped (move_base would abort it). Done when no robot has a
goal and no reachable centroid is left for 10 s.

Both baselines see other robots neither in the map nor in planning: what collisions they have come from the
dynamics limits, unknown space and the absence of inter-robot guarantees.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np
from scipy import ndimage

from .maps import FREE, OCCUPIED, UNKNOWN
from .simulation import register_planner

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
class _GoalFollower:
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


def frontier_clusters(occ: np.ndarray, min_cells: int) -> list[np.ndarray]:
    """Frontier clusters of a map: free cells 8-adjacent to an unknown cell, grouped by 8-connectivity,
    clusters of fewer than ``min_cells`` cells dropped. Each cluster is an ``(K, 2)`` array of ``(row, col)``,
    in label order (deterministic)."""
    occ = np.asarray(occ)
    unknown = occ == UNKNOWN
    near_unknown = ndimage.binary_dilation(unknown, structure=np.ones((3, 3), dtype=bool))
    frontier = (occ == FREE) & near_unknown
    labels, count = ndimage.label(frontier, structure=np.ones((3, 3), dtype=int))
    if count == 0:
        return []
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    rows, cols, lab = rows[order], cols[order], lab[order]
    splits = np.flatnonzero(np.diff(lab)) + 1
    clusters = [np.stack([r, c], axis=1) for r, c in zip(np.split(rows, splits), np.split(cols, splits))]
    return [cl for cl in clusters if len(cl) >= min_cells]


# ------------------------------------------------------------------------------------------------ frontier
class FrontierPlanner(_GoalFollower):
    """Frontier-based exploration (Yamauchi 1997), greedy multi-robot assignment; see the module docstring."""

    name = "frontier"
    DEFAULTS = {**_GoalFollower.DEFAULTS, "min_frontier_m": 0.3, "frontier_keep_m": 0.3}

    def reset(self, team, world, rng, episode_dir) -> None:
        super().reset(team, world, rng, episode_dir)
        self._clusters = []
        self._exhausted = False

    def _goal_still_valid(self, i, merged, cm) -> bool:
        keep = self.params["frontier_keep_m"]
        g = self.goal[i]
        for cl in self._clusters:
            xy = np.stack([cm.origin[0] + (cl[:, 1] + 0.5) * cm.resolution,
                           cm.origin[1] + (cl[:, 0] + 0.5) * cm.resolution], axis=1)
            if np.any(((xy - g) ** 2).sum(axis=1) <= keep * keep):
                return True
        return False

    def _check_goals(self, step, merged, poses, costmaps):
        res = merged.resolution
        min_cells = max(1, int(math.ceil(self.params["min_frontier_m"] / res - 1e-9)))
        self._clusters = frontier_clusters(merged.occ, min_cells)
        super()._check_goals(step, merged, poses, costmaps)

    def _assign(self, step, merged, poses, costmaps) -> bool:
        idle = [i for i, g in enumerate(self.goal) if g is None]
        if not idle:
            self._exhausted = False
            return False
        clusters = self._clusters
        cm0 = costmaps[0]
        centroids = [cl.mean(axis=0) for cl in clusters]
        taken = set()
        for i, g in enumerate(self.goal):
            if g is not None:
                gc = np.array(self.goal_cell[i])
                best = min(range(len(clusters)), key=lambda k: ((clusters[k] - gc) ** 2).sum(axis=1).min(),
                           default=None)
                if best is not None:
                    taken.add(best)
        # Candidate (cost, robot, cluster, goal cell) for every idle robot and reachable cluster.
        options = []
        for i in idle:
            dist = cost_to_all(costmaps[i], poses[i][:2])
            for k, cl in enumerate(clusters):
                d = dist[cl[:, 0], cl[:, 1]]
                ok = np.isfinite(d)
                if self.blacklist:
                    xy = np.stack([cm0.origin[0] + (cl[:, 1] + 0.5) * cm0.resolution,
                                   cm0.origin[1] + (cl[:, 0] + 0.5) * cm0.resolution], axis=1)
                    ok &= ~self._blacklisted(xy)
                if not ok.any():
                    continue
                cand = np.flatnonzero(ok)
                near = cand[np.argmin(((cl[cand] - centroids[k]) ** 2).sum(axis=1))]
                options.append((float(d[near]), i, k, tuple(int(v) for v in cl[near])))
        options.sort(key=lambda o: (o[0], o[1], o[2]))
        assigned = False
        served = set()
        for exclusive in (True, False):  # first one cluster per robot, then share what is left
            for cost, i, k, cell in options:
                if i in served or (exclusive and k in taken):
                    continue
                self._set_goal(i, step, cell, costmaps[i], "nearest_frontier", cost=round(cost, 6),
                               cluster_cells=int(len(clusters[k])))
                served.add(i)
                taken.add(k)
                assigned = True
        self._exhausted = not options
        return assigned

    def _done(self, step) -> bool:
        return self._exhausted and all(g is None for g in self.goal)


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


class RRTPlanner(_GoalFollower):
    """Multi-robot RRT exploration (Umari and Mukhopadhyay 2017); see the module docstring."""

    name = "rrt"
    DEFAULTS = {
        **_GoalFollower.DEFAULTS,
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

    def _done(self, step) -> bool:
        idle = all(g is None for g in self.goal) and not self._reachable_any
        if not idle:
            self._idle_since = None
            return False
        if self._idle_since is None:
            self._idle_since = step
        return (step - self._idle_since) * self.tau >= self.params["done_patience_s"]


register_planner("frontier", FrontierPlanner)
register_planner("rrt", RRTPlanner)
