"""The baselines' path follower (paper section IV-B): pure pursuit on the A* path and the goal follower.

**Pure pursuit** (``pure_pursuit``), lookahead 0.4 m, shortened while the chord to the lookahead point would
leave the traversable cells (so the follower does not cut known corners), saturated to the input bounds: the
unicycle gets the pure-pursuit curvature ``2 y_l / L^2`` with ``v`` lowered until ``|v k| <= omega_max``
(regulated pure pursuit) and turns in place when the lookahead point is more than 45 degrees off its heading;
an omni robot gets the velocity towards the lookahead point, scaled into its input box. Neither moves further
than the lookahead point or the goal within one sampling period. Paths are replanned every 2 s and whenever a
remaining path cell becomes untraversable (``costmap``); a goal without progress for 30 s is abandoned
(explore_lite's ``progress_timeout``). An idle robot holds its position (it undoes the drift of the last
period, as odometry and localization would). Detected people (the simulator's ``detections``) enter the
costmap the robots drive on as obstacles while their detection is at most ``people_timeout_s`` old
(``costmap.PeopleLayer``), as in nav2's obstacle layer; goals are chosen on the map's costmap (a person is no
reason to give up a frontier), and a path a person blocks is waited for.

Goals that were reached or abandoned are blacklisted (0.3 m; 0.5 m for RRT centroids): whatever frontier is
left there borders space no scan from there reaches, such as the inside of an obstacle, and would otherwise
draw a robot back forever."""

from __future__ import annotations

import math
import time

import numpy as np

from ..maps.completion import CompletionCheck
from .costmap import Costmap, PeopleLayer, mark_people, plan_path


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
        "people_timeout_s": 1.0,
    }
    detections: tuple = ()   # set by the simulator before every act (sim.interface.Planner)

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
        self.people = PeopleLayer(self.params["people_timeout_s"])
        self._events: list[dict] = []
        self.completion = CompletionCheck(team.stopping_rule, self.radii, [r.sensor.range for r in self.robots],
                                          world.shape)
        self._replan_steps = max(1, int(round(self.params["replan_every_s"] / self.tau)))
        self._timeout_steps = max(1, int(round(self.params["progress_timeout_s"] / self.tau)))

    def act(self, step, merged_map, poses):
        t0 = self.requested = time.perf_counter()  # every assignment of this instant was requested now
        self._events = []
        self.people.update(self.detections)
        costmaps = self._costmaps(merged_map)
        discs = self.people.discs(step * self.tau)
        driving = self._costmaps(merged_map, discs) if len(discs) else costmaps
        self._check_goals(step, merged_map, poses, costmaps)
        if self._assign(step, merged_map, poses, costmaps):
            self.round += 1
        inputs = []
        for i in range(len(self.ids)):
            inputs.append(self._follow(i, step, poses[i], driving[i], people=len(discs) > 0))
        info = {"planning_s": time.perf_counter() - t0, "events": self._events,
                "activity": {rid: "no_plan" for rid, g in zip(self.ids, self.goal) if g is None},
                "targets": {self.ids[i]: self._box(g) for i, g in enumerate(self.goal) if g is not None}}
        if self.round:
            info["round"] = self.round
        termination = self._termination(step, merged_map, poses, info)
        return inputs, termination is not None, info

    def _termination(self, step, merged, poses, info):
        """``"complete"`` when the shared stopping rule says so (``maps.completion``); ``"stuck"`` when the
        planner has given up (``_gave_up``: no goal it would drive to) while open frontiers remain; else None."""
        positions = [p[:2] for p in poses]
        given_up = self._blacklisted_cells(merged) if self.blacklist else None
        if self.completion.due(step) and self.completion(merged, positions, given_up=given_up).complete:
            termination = "complete"
        elif self._gave_up(step):
            found = self.completion(merged, positions, first_only=False, given_up=given_up)
            termination = "complete" if found.complete else "stuck"
            if not found.complete:
                info["termination_detail"] = {"stuck_reason": "no_reachable_goal",
                                              "reachable_frontier_m2": found.area_m2}
        else:
            return None
        info["termination"] = termination
        self._events.append({"type": "exploration_complete"} if termination == "complete"
                            else {"type": "stuck", **info["termination_detail"]})
        return termination

    # ----------------------------------------------------------------------------------- helpers
    def _costmaps(self, merged, people=()):
        """One ``Costmap`` per robot radius, of the merged map with the ``people`` discs ``(K, 3)`` marked."""
        occ = mark_people(merged.occ, merged.resolution, merged.origin, people)
        by_radius = {}
        out = []
        for r in self.radii:
            if r not in by_radius:
                by_radius[r] = Costmap(occ, merged.resolution, merged.origin, r,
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
                             "goal": [round(float(v), 6) for v in self.goal[i]], "reason": why,
                             "latency_s": round(time.perf_counter() - self.requested, 6), **extra})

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

    def _follow(self, i, step, pose, cm, people=False):
        """Robot i's input towards its goal on ``cm``; with ``people`` in ``cm`` a path they block is waited
        for (nav2's planner retries), not dropped: the progress timeout still abandons the goal."""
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
                if not people:
                    self._drop_goal(i, "unreachable", blacklist=True)
                self.path[i] = None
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

    def _blacklisted_cells(self, merged) -> np.ndarray:
        """``bool (rows, cols)``: the map cells within ``blacklist_radius_m`` of a blacklisted goal (what the
        stopping rule counts as given up)."""
        rows, cols = merged.occ.shape
        r = int(np.ceil(self.params["blacklist_radius_m"] / merged.resolution)) + 1
        out = np.zeros((rows, cols), dtype=bool)
        for g in self.blacklist:
            gr, gc = merged.cell_of(g[0], g[1])
            r0, r1, c0, c1 = max(gr - r, 0), min(gr + r + 1, rows), max(gc - r, 0), min(gc + r + 1, cols)
            if r0 >= r1 or c0 >= c1:
                continue
            xs, ys = merged.cell_center(np.arange(r0, r1)[:, None], np.arange(c0, c1)[None, :])
            out[r0:r1, c0:c1] |= self._blacklisted(np.stack(np.broadcast_arrays(xs, ys), axis=-1).reshape(-1, 2)
                                                   ).reshape(r1 - r0, c1 - c0)
        return out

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

    def _gave_up(self, step) -> bool:
        """True when no robot has a goal and the planner would give none (it is done by its own rule)."""
        raise NotImplementedError
