"""The frontier-based baseline of the paper's comparison (section IV-B; Yamauchi 1997 and 1998).

``FrontierPlanner`` (Yamauchi 1997, multi-robot form as in Yamauchi 1998 / explore_lite): frontier cells are
free cells 8-adjacent to unknown ones, clustered by 8-connectivity (``maps.frontiers.frontier_clusters``);
clusters shorter than the team's ``min_frontier_m`` (explore_lite's ``min_frontier_size``, 0.5 m by default)
are dropped. A robot without a goal takes the cluster with the smallest path cost (goal: the reachable
cluster cell nearest to the cluster's centroid); robots are served greedily, cheapest pair first, and
clusters already chosen by another robot are skipped while others remain. A goal is dropped when reached
(0.1 m), when no frontier is left within 0.3 m of it, or when abandoned (then blacklisted). The episode ends
by the stopping rule every planner shares (``maps.completion``): ``complete``, or ``stuck`` when no robot has
a goal and no cluster it could drive to is left while open frontiers remain.

It drives its robots through the shared navigation stack (``follower``, ``costmap``).
"""

from __future__ import annotations

import math

import numpy as np

from ..maps.frontiers import frontier_clusters
from .costmap import cost_to_all
from .follower import GoalFollower


# ------------------------------------------------------------------------------------------------ frontier
class FrontierPlanner(GoalFollower):
    """Frontier-based exploration (Yamauchi 1997), greedy multi-robot assignment; see the module docstring."""

    name = "frontier"
    DEFAULTS = {**GoalFollower.DEFAULTS, "frontier_keep_m": 0.3}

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
        min_cells = max(1, int(math.ceil(self.team.min_frontier_m / res - 1e-9)))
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

    def _gave_up(self, step) -> bool:
        return self._exhausted and all(g is None for g in self.goal)
