"""The exploration loop without a round barrier (paper section III and Problem 2.4, coordinated by
reservations; ``--coordination paper`` gives the paper's rounds, ``exploration.round_planner``).

Every robot has a plan at all times (``reservations.tubes.Plan``; at the start, and whenever it has nothing to do,
it is parked where it stands). A robot whose plan has ended (it is parked in its target) gets a **decision**
at once, while the others keep executing theirs:

1. safe frontier targets on the merged map (``targets.sftd.detect_targets``: ``targets_per_robot`` ranked ones and
   ``informative`` more next to large unknown areas; the paper's exhausted-window rule below), scored by
   information gain per time (``targets.gain``: unknown cells a scan from the target could reveal and no other robot's
   target claims, over the footprint-geodesic driving time plus a cost per decision); targets farther than
   ``max_target_m`` are reached through a transit target on that path first, so every synthesis stays local.
   The map is coarsened conservatively to about ``planning_resolution_m`` first (``maps.merge.coarsen``) when it is
   finer; targets from which no line of sight reaches an unknown cell are exhausted instead;
2. for each candidate, a reach controller on a local window (``symbolic.domains``), widened once and then refined to
   half and a quarter of the quantization when the robot's state is not winning;
3. a plan against the other robots' current plans, re-based to now (``reservations.coordination.plan_robot``); if none
   exists, the robot is planned first and one robot that is still driving is re-planned after it;
4. otherwise the robot stays parked (always safe: every other plan keeps away from its cell) and tries again
   when the map or the others' plans change.

Each decision that gives a robot a plan is written under ``decisions/NNNN/`` in the stand-alone commands'
formats: ``map.npz``, ``poses.json``, ``targets.json``, ``<id>.npz`` (the reach controller of each re-planned
robot), ``reserved.npz`` (the plans it was planned against, ``symexp-joint/2``), ``joint.npz`` (every robot's
plan from then on) and ``decision.json``. ``symexp compose <id>.npz --reserved reserved.npz --order ...``
reproduces ``joint.npz``, and ``symexp verify joint.npz`` re-checks it (tests do both).

Beyond the paper: unknown cells that stay unknown after a robot stood in the target whose frontier window held
them are *exhausted*: marked occupied in later decisions (only adds obstacles). Termination is honest: the
episode is ``complete`` only when no frontier cell is reachable by a footprint on the known map; when robots
are idle with reachable frontiers left and nothing changes for ``stuck_s`` simulated seconds, it ends
``stuck`` with the reason (no safe target, no winning controller, no joint strategy).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy import ndimage

from ..errors import SymexpFailure
from ..fileio import write_json, write_npz
from ..formats.controller_file import value_at
from ..maps.footprint import footprint_halfwidth
from ..maps.frontiers import frontier_cells, reachable_frontier
from ..maps.geodesic import geodesic_from, path_to
from ..maps.map_files import save_npz
from ..maps.merge import coarsen
from ..maps.occupancy import OccupancyMap
from ..reservations.coordination import cell_box, plan_robot
from ..reservations.tubes import parked_plan, plans_to_arrays, rebase
from ..symbolic.controller_files import controller_arrays
from ..symbolic.domains import DEFAULT_MARGIN_M, domain_for, widen
from ..symbolic.synthesis import synthesize
from ..targets.gain import visible_mask, visible_unknown
from ..targets.sftd import detect_targets

REASONS = ("no_safe_target", "no_winning_controller", "no_joint_strategy")
# Largest synthesis grid (cells, headings included) a widened or refined domain may have: with the game on
# it, about 250 MB, so three robots' decisions stay within the 1 GB an episode may use on a building map.
MAX_DOMAIN_CELLS = 1_500_000
# A second halving only from grids up to this size: finer than that a failing candidate costs seconds per
# attempt (R1 at 0.0125 m with 63 headings) and the robot retries it every few seconds.
QUARTER_CELLS = 100_000


class ReservationPlanner:
    """Symbolic-control exploration with reservations (the planner ``symbolic`` of ``symexp simulate``)."""

    name = "symbolic"

    def __init__(self, intersample: bool = True, decision_wall: float = 20.0, max_target_m: float = 5.0,
                 retry_s: float = 5.0, stuck_s: float = 30.0, candidates: int = 4, refine: bool = True,
                 targets_per_robot: int = 10, informative: int = 20, gain_range_m: float = 5.0,
                 decision_cost_s: float = 8.0,
                 planning_resolution_m: float = 0.05):
        self.params = {"coordination": "reservations", "intersample": bool(intersample),
                       "decision_wall_s": float(decision_wall), "max_target_m": float(max_target_m),
                       "retry_s": float(retry_s), "stuck_s": float(stuck_s),
                       "candidates": int(candidates), "refine": bool(refine),
                       "targets_per_robot": int(targets_per_robot), "informative": int(informative),
                       "gain_range_m": float(gain_range_m),
                       "decision_cost_s": float(decision_cost_s),
                       "planning_resolution_m": float(planning_resolution_m)}
        self.deadline = None  # an episode's wall budget (time.monotonic()), set by the simulator
        self.trace = None     # a callable for debugging messages

    # -------------------------------------------------------------------------------------------- set-up
    def reset(self, team, world, rng, episode_dir) -> None:
        self.team = team
        self.tau = world.sampling_time
        self.episode_dir = Path(episode_dir)
        self.plans, self.t0, self.bases, self.chosen, self.goals = {}, {}, {}, {}, {}
        self.last_try: dict = {}
        self.failure: dict = {}
        self.failures: dict = {}  # consecutive decisions without a plan, per robot
        self.decisions = 0
        self.exhausted = np.zeros(world.shape, dtype=bool)
        self.idle_since = None
        self.version = 0  # bumps whenever a plan changes, so idle robots know when to try again
        # A robot given the zero input stays exactly where it is, so while it rests the state it was in when it
        # stopped still bounds where it truly is; its estimate keeps moving within the localization error. Plans
        # are looked up with that state (the "belief") while a robot with a localization error rests.
        self.belief: dict = {}
        self.resting: dict = {}
        self.fresh_bases: dict = {}  # controllers made in this decision for robots re-planned after the deciding one

    # ------------------------------------------------------------------------------------------------ act
    def act(self, step, merged_map, poses):
        team = self.team
        states = {e.id: np.asarray(p, dtype=float)[: e.robot.model.n] for e, p in zip(team.robots, poses)}
        for e in team.robots:
            if self.resting.get(e.id) and e.robot.localization_error.any():
                states[e.id] = self.belief[e.id]
            self.belief[e.id] = states[e.id]
        info = {"events": [], "synthesis_s": 0.0}
        t_act = time.perf_counter()
        if not self.plans:
            for e in team.robots:
                self.plans[e.id] = parked_plan(e.id, e.robot, states[e.id], merged_map.digest)
                self.t0[e.id] = step
        known = int(np.count_nonzero(np.asarray(merged_map.occ) != -1))
        for e in team.robots:
            rid = e.id
            if not self._finished(rid, step):
                continue
            key = (known, self.version, int(self.exhausted.sum()))
            last = self.last_try.get(rid)
            arrived = bool(self.chosen.get(rid))
            if not arrived and last is not None:
                waited = (step - last[0]) * self.tau
                if waited < self.params["retry_s"] or (last[1] == key and waited < 3 * self.params["retry_s"]):
                    continue
            if self.deadline is not None and time.monotonic() > self.deadline:
                break
            self._arrived(rid, merged_map)
            self.last_try[rid] = (step, key)
            self._decide(rid, step, merged_map, states, info)
            known = int(np.count_nonzero(np.asarray(merged_map.occ) != -1))
        done, termination = self._termination(step, merged_map, states, info)
        info["round"] = self.decisions
        info["planning_s"] = time.perf_counter() - t_act
        info["targets"] = {rid: list(c["target"]) for rid, c in self.chosen.items() if c}
        if done:
            info["termination"] = termination
            return [np.zeros(e.robot.model.m) for e in team.robots], True, info
        out = []
        for e in team.robots:
            u, v = self.plans[e.id].input_at(step - self.t0[e.id], states[e.id])
            if u is None:
                raise SymexpFailure(f"robot {e.id} left its plan's tube at step {step}: a guarantee was violated "
                                    "(please report this)")
            out.append(u)
            self.resting[e.id] = not np.any(u != 0.0)
        return out, False, info

    def _finished(self, rid, step) -> bool:
        return step - self.t0[rid] >= self.plans[rid].horizon

    def _arrived(self, rid, merged_map) -> None:
        """Unknown cells of the frontier window of the target a robot just reached are exhausted."""
        chosen = self.chosen.get(rid)
        if not chosen or chosen.get("F") is None:
            return
        self._exhaust(chosen["F"], merged_map)
        chosen["F"] = None

    def _exhaust(self, box, merged_map) -> None:
        """Mark the unknown cells of the world box ``[[x0, y0], [x1, y1]]`` exhausted."""
        (x0, y0), (x1, y1) = box
        res, (ox, oy) = merged_map.resolution, merged_map.origin
        c0, c1 = max(int(np.floor((x0 - ox) / res)), 0), max(int(np.ceil((x1 - ox) / res)), 0)
        r0, r1 = max(int(np.floor((y0 - oy) / res)), 0), max(int(np.ceil((y1 - oy) / res)), 0)
        occ = np.asarray(merged_map.occ)
        self.exhausted[r0:r1, c0:c1] |= occ[r0:r1, c0:c1] == -1

    def _known_map(self, merged_map):
        """What the planner plans on: the merged map with exhausted cells marked occupied, coarsened
        (``maps.merge.coarsen``, conservative) to about ``planning_resolution_m`` when the map is finer: a 0.02 m
        warehouse scan would otherwise make every target search, geodesic and obstacle mask 6 times dearer."""

        occ = np.asarray(merged_map.occ)
        known = merged_map
        if (self.exhausted & (occ == -1)).any():
            marked = occ.copy()
            marked[self.exhausted & (occ == -1)] = 1
            known = OccupancyMap(occ=marked, resolution=merged_map.resolution, origin=merged_map.origin)
        return coarsen(known, max(1, int(round(self.params["planning_resolution_m"] / merged_map.resolution))))

    # ------------------------------------------------------------------------------------------ decisions
    def _others(self, rid, step, states, exclude=()):
        out = {}
        for other, plan in self.plans.items():
            if other == rid or other in exclude:
                continue
            if self.t0[other] != step:
                plan = rebase(plan, step - self.t0[other], states[other])
                self.plans[other], self.t0[other] = plan, step
            out[other] = plan
        return out

    def _decide(self, rid, step, merged_map, states, info) -> None:
        t0 = time.perf_counter()
        self.fresh_bases.clear()
        deadline = time.monotonic() + self.params["decision_wall_s"]
        if self.deadline is not None:
            deadline = min(deadline, self.deadline)
        entry = self.team.entry(rid)
        poses = {k: np.r_[v, [0.0] * (3 - len(v))] for k, v in states.items()}
        # robots that failed their last decisions and stand still own no submap: the others explore for them
        absent = tuple(o for o in self.team.ids if o != rid and self.failures.get(o, 0) >= 2
                       and self._finished(o, step))
        for _ in range(3):  # targets from which nothing could be seen are exhausted: look again without them
            known = self._known_map(merged_map)
            found = detect_targets(known, self.team, poses, targets_per_robot=self.params["targets_per_robot"],
                                   absent=absent, informative=self.params["informative"])
            document = found.to_json()
            candidates, blind = self._candidates(rid, known, states[rid], document)
            for box in blind:
                self._exhaust(box, merged_map)
            if candidates or not blind:
                break
        reason = "no_safe_target" if not candidates else "no_winning_controller"
        others = self._others(rid, step, states)
        d = {o: self.team.d_ij(rid, o) for o in others}
        attempts = []
        previous = self.chosen.get(rid)
        first_speed = self.team.first_step_speed if previous and previous.get("S") is not None else None
        for cand in candidates:
            if time.monotonic() > deadline:
                info["events"].append({"type": "decision_budget", "robot": rid, "reason": "wall budget spent"})
                break
            info["status"] = f"{rid}: synthesizing target {cand['label']}"
            base, eta_note = self._base(entry.robot, known, states[rid], cand["box"], cand.get("refine", True))
            attempts.append({"target": cand["label"], "eta": eta_note})
            if base is None:
                continue
            reason = "no_joint_strategy"
            plan, pinfo = plan_robot(rid, base, states[rid], known, [(p, d[o]) for o, p in others.items()],
                                     first_speed, deadline=deadline)
            replanned = {}
            if plan is None:
                plan, replanned = self._with_yield(rid, base, step, known, states, others, first_speed, deadline)
            if plan is None:
                plan, replanned = self._make_way(rid, base, cand["box"], step, known, states, others, first_speed,
                                                 deadline, info)
            if plan is None:
                attempts[-1]["result"] = pinfo.get("result")
                continue
            self._commit(rid, plan, base, cand, step, known, states, document, others, replanned, info,
                         time.perf_counter() - t0, eta_note, absent)
            return
        self.failure[rid] = reason
        self.failures[rid] = self.failures.get(rid, 0) + 1
        self.chosen[rid] = None
        info["events"].append({"type": "no_plan", "robot": rid, "reason": reason, "attempts": attempts[:6]})

    def _with_yield(self, rid, base, step, known, states, others, first_speed, deadline):
        """Plan ``rid`` first and re-plan one robot that is still driving after it (same target)."""

        for other in sorted(others, key=lambda o: -others[o].horizon):
            if others[other].horizon == 0 or other not in self.bases:
                continue
            rest = {o: p for o, p in others.items() if o != other}
            mine, _ = plan_robot(rid, base, states[rid], known,
                                 [(p, self.team.d_ij(rid, o)) for o, p in rest.items()], first_speed, deadline=deadline,
                                 step0=[(cell_box(self.bases[other].grid, states[other],
                                                  self.team.entry(other).robot.localization_error),
                                         self.team.d_ij(rid, other))])
            if mine is None:
                continue
            against = [(p, self.team.d_ij(other, o)) for o, p in rest.items()] + [(mine, self.team.d_ij(other, rid))]
            # the re-planned robot's controller is made on this decision's map, so the decision replays
            fresh, _ = self._base(self.team.entry(other).robot, known, states[other], self.bases[other].target)
            if fresh is None:
                continue
            theirs, _ = plan_robot(other, fresh, states[other], known, against, None, deadline=deadline)
            if theirs is not None:
                self.fresh_bases[other] = fresh
                return mine, {other: theirs}
        return None, {}

    def _make_way(self, rid, base, box, step, known, states, others, first_speed, deadline, info):
        """When robots that stand idle block the way, send each in turn to a free spot off the robot's footprint
        path (1 to 2.5 m away along its own geodesic), then plan the robot against that."""

        me = self.team.entry(rid)
        dist = geodesic_from(known, me.radius, np.asarray(states[rid])[None, :2])
        goal = known.cell_of(0.5 * (box[0] + box[1]), 0.5 * (box[2] + box[3]))
        path = path_to(dist, (int(goal[0]), int(goal[1])))
        if not len(path):
            return None, {}
        px, py = known.cell_center(path[:, 0], path[:, 1])
        path_xy = np.stack([px, py], axis=1)
        for other in sorted(others, key=lambda o: np.abs(path_xy - states[o][:2]).max(axis=1).min()):
            if others[other].horizon != 0 or self.chosen.get(other):
                self._trace(f"make_way: {other} is busy (horizon {others[other].horizon})")
                continue
            entry = self.team.entry(other)
            gap = self.team.d_ij(rid, other) + 2 * float(np.max(entry.robot.eta[:2])) + 0.1
            if np.abs(path_xy - states[other][:2]).max(axis=1).min() > gap + 1.0:
                self._trace(f"make_way: {other} is not near the path")
                continue
            slack = float(np.max(entry.robot.eta[:2]))
            dj = geodesic_from(known, entry.radius + slack, np.asarray(states[other])[None, :2])
            X, Y = known.cell_centers()
            ok = np.isfinite(dj) & (dj >= 0.8) & (dj <= 2.5)
            if not ok.any():
                self._trace(f"make_way: {other} cannot move 0.8 m")
                continue
            rr, cc = np.nonzero(ok)
            pts = np.stack([X[rr, cc], Y[rr, cc]], axis=1)
            far = np.array([np.abs(path_xy - p).max(axis=1).min() > gap for p in pts])
            if not far.any():
                self._trace(f"make_way: no spot for {other} off the path ({len(pts)} spots)")
                continue
            order = np.argsort(dj[rr, cc][far])[:3]
            for q in order:
                x, y = pts[far][q]
                w = 1.5 * slack
                spot = (float(x) - w, float(x) + w, float(y) - w, float(y) + w)
                spot_base, _ = self._base(entry.robot, known, states[other], spot)
                if spot_base is None:
                    self._trace(f"make_way: {other} cannot reach {spot}")
                    continue
                rest = {o: p for o, p in others.items() if o != other}
                moved, _ = plan_robot(other, spot_base, states[other], known,
                                      [(p, self.team.d_ij(other, o)) for o, p in rest.items()], None,
                                      deadline=deadline)
                if moved is None:
                    self._trace(f"make_way: no plan for {other} to {spot}")
                    continue
                against = [(p, self.team.d_ij(rid, o)) for o, p in rest.items()] + [(moved, self.team.d_ij(rid, other))]
                mine, _ = plan_robot(rid, base, states[rid], known, against, first_speed, deadline=deadline)
                self._trace(f"make_way: {rid} after {other} moved to {spot}: {mine is not None}")
                if mine is not None:
                    self.fresh_bases[other] = spot_base
                    self.chosen[other] = {"rank": None, "target": list(spot), "T": None, "S": None, "F": None}
                    info["events"].append({"type": "make_way", "robot": other, "for": rid, "target": list(spot)})
                    return mine, {other: moved}
        return None, {}

    def _trace(self, message: str) -> None:
        if self.trace is not None:
            self.trace(message)

    def _base(self, robot, known, state, box, refine: bool = True):
        """A reach controller for ``box`` on a local domain holding ``state``: the domain, once widened, then
        (``refine``) at half and a quarter of the position quantization on a tighter domain. Returns
        ``(controller or None, eta used)``."""

        domain = domain_for(known, robot, state, box)
        tried, widened, halvings = [], False, 0
        while True:
            ctrl = synthesize(known, robot, box, grid=domain.grid, intersample=self.params["intersample"])
            tried.append([float(e) for e in robot.eta[:2]])
            if value_at(ctrl.grid, ctrl.value, state) >= 0:
                ctrl.stats["window_margin"] = domain.margin
                return ctrl, tried[-1]
            if not widened:
                widened = True
                wider = widen(domain, known, robot, state, box)
                if wider is not None and wider.grid.size <= MAX_DOMAIN_CELLS:
                    domain = wider
                    continue
            if refine and self.params["refine"] and halvings < (2 if domain.grid.size <= QUARTER_CELLS else 1):
                # between point obstacles (chair legs) only finer cells fit the inter-sample hulls
                halvings += 1
                eta = np.asarray(robot.eta, dtype=float).copy()
                eta[:2] = eta[:2] / 2.0
                finer = robot.with_overrides(eta=eta)
                for margin in sorted({domain.margin, DEFAULT_MARGIN_M, 0.4}, reverse=True):
                    w2 = domain_for(known, finer, state, box, margin=margin)  # the widest domain that fits
                    if w2.grid.size <= MAX_DOMAIN_CELLS:
                        robot, domain = finer, w2
                        break
                else:
                    return None, tried[-1]
                continue
            return None, tried[-1]

    def _candidates(self, rid, known, state, document) -> tuple[list, list]:
        """``(targets to try, blind)``: targets best first, by information gain per time: the unknown cells a
        scan from the target could reveal (``targets.gain``; cells other robots' targets will reveal do not count, so
        robots spread out),
        over the time to drive there along the footprint geodesic plus a fixed cost per decision. A target
        farther than ``max_target_m`` is reached through a transit target on its path, so every synthesis
        stays local; the robot keeps heading for it while it stays nearly the best (no dithering). ``blind``:
        the frontier windows of targets from which no ray reaches any unknown cell (every line of sight is
        blocked by known obstacles: grazing corners, the inside of walls); driving there would reveal
        nothing, so their unknown cells are exhausted, as if a robot had stood there."""

        entry = self.team.entry(rid)
        targets = document["robots"].get(rid, [])
        dist = geodesic_from(known, entry.radius, np.asarray(state)[None, :2])
        res, (ox, oy) = known.resolution, known.origin
        items, blind = [], []
        for t in targets:
            cx, cy = t["center"]
            r, c = int(np.floor((cy - oy) / res)), int(np.floor((cx - ox) / res))
            if not (0 <= r < dist.shape[0] and 0 <= c < dist.shape[1]) or not np.isfinite(dist[r, c]):
                continue
            (x0, y0), (x1, y1) = t["T"]
            if x0 <= state[0] <= x1 and y0 <= state[1] <= y1:
                continue  # standing in it already: nothing to drive to
            items.append({"label": f"rank {t['rank']}", "rank": int(t["rank"]), "box": (x0, x1, y0, y1),
                          "T": t["T"], "S": t["S"], "F": t["F"], "geodesic_m": float(dist[r, c]), "rc": (r, c),
                          "center": (float(cx), float(cy))})
        if items:
            occ = np.asarray(known.occ)
            reach = min(float(entry.robot.sensor.range), self.params["gain_range_m"])
            others = [0.5 * np.array([c["target"][0] + c["target"][1], c["target"][2] + c["target"][3]])
                      for o, c in self.chosen.items() if o != rid and c]
            centers = np.array([it["center"] for it in items])
            seen = visible_unknown(occ, res, known.origin, centers, reach)
            blind = [it["F"] for it, g in zip(items, seen) if g == 0]
            items = [it for it, g in zip(items, seen) if g > 0]
            centers = centers[seen > 0]
            claimed = visible_mask(occ, res, known.origin, np.array(others).reshape(-1, 2), reach)
            gains = visible_unknown(occ, res, known.origin, centers.reshape(-1, 2), reach, claimed=claimed)
            speed = self._speed(entry.robot)
            goal = self.goals.get(rid)
            for it, g in zip(items, gains):
                it["gain"] = int(g)
                it["score"] = g / (it["geodesic_m"] / speed + self.params["decision_cost_s"])
                if goal is not None and max(abs(it["center"][0] - goal[0]), abs(it["center"][1] - goal[1])) < 1.0:
                    it["score"] *= 1.5  # the target the robot is already heading for
            items.sort(key=lambda it: (-it["score"], it["geodesic_m"], it["rank"]))
        out = []
        for it in items[: self.params["candidates"]]:
            if it["geodesic_m"] <= self.params["max_target_m"]:
                out.append(it)
            elif not any(o.get("towards") is not None for o in out):
                # a long hop at the coarse quantization, else a short one that may refine (narrow passages)
                out.append({**self._transit(entry, known, dist, it, 0.8), "refine": False})
                out.append(self._transit(entry, known, dist, it, 0.4))
        if not out:
            # stand where the robot's whole cell is clear, not just its centre: a controller can hold there
            slack = min(float(np.max(entry.robot.eta[:2])), 0.05)  # half a coarse cell: refinement does the rest
            visit = self._visit(entry, known, geodesic_from(known, entry.radius + slack, np.asarray(state)[None, :2]),
                                slack)
            if visit is not None:
                reach = min(float(entry.robot.sensor.range), self.params["gain_range_m"])
                x0, x1, y0, y1 = visit["box"]
                centre = np.array([[0.5 * (x0 + x1), 0.5 * (y0 + y1)]])
                if visible_unknown(np.asarray(known.occ), res, known.origin, centre, reach)[0] > 0:
                    out.append(visit)
                else:
                    blind.append(visit["F"])
        return out, blind

    @staticmethod
    def _speed(robot) -> float:
        """The robot's top speed (m/s) from its input grid: the largest speed component."""
        inputs = np.asarray(robot.inputs, dtype=float)
        cols = [q for q, name in enumerate(robot.model.input_names) if name.startswith("v")]
        return max(float(np.abs(inputs[:, cols]).max()) if cols else 0.0, 0.05)

    def _transit(self, entry, known, dist, far, fraction: float) -> dict:
        """A transit target on the footprint geodesic towards ``far``, ``fraction * max_target_m`` along: a box
        two position cells wide each side of the path point (a waypoint needs no more precision)."""

        cells = path_to(dist, far["rc"])
        along = dist[cells[:, 0], cells[:, 1]]
        q = int(np.searchsorted(along, fraction * self.params["max_target_m"]))
        q = min(max(q, 1), len(cells) - 1)
        px, py = known.cell_center(cells[q, 0], cells[q, 1])
        w = max(2.0 * float(np.max(entry.robot.eta[:2])), 0.1)
        return {"label": f"transit towards {far['label']}", "rank": None,
                "box": (float(px) - w, float(px) + w, float(py) - w, float(py) + w),
                "T": [[float(px) - w, float(py) - w], [float(px) + w, float(py) + w]], "S": None, "F": None,
                "geodesic_m": float(along[q]), "towards": far["center"]}

    def _visit(self, entry, known, dist, slack):
        """Where no safe frontier target fits (the paper's target structure needs more room than there is), a
        *visit*: the footprint cell nearest (by footprint geodesic) to a reachable frontier cell, to stand in
        and scan. Its unknown cells left unseen afterwards are exhausted, like a target's frontier window."""


        occ = np.asarray(known.occ)
        front = frontier_cells(occ)
        for other in self.chosen.values():  # not where another robot is going
            if other and other.get("F") is not None:
                (x0, y0), (x1, y1) = other["F"]
                r0, c0 = known.cell_of(x0, y0)
                r1, c1 = known.cell_of(x1, y1)
                front[max(int(r0), 0):max(int(r1) + 1, 0), max(int(c0), 0):max(int(c1) + 1, 0)] = False
        if not front.any():
            return None
        w = slack
        h = footprint_halfwidth(entry.radius + w, known.resolution) + 1
        near = ndimage.minimum_filter(np.where(np.isfinite(dist), dist, np.inf), size=2 * h + 1, mode="constant",
                                      cval=np.inf)
        score = np.where(front, near, np.inf)
        if not np.isfinite(score).any():
            return None
        fr, fc = np.unravel_index(int(np.argmin(score)), score.shape)
        r0, r1 = max(fr - h, 0), min(fr + h + 1, occ.shape[0])
        c0, c1 = max(fc - h, 0), min(fc + h + 1, occ.shape[1])
        win = dist[r0:r1, c0:c1]
        wr, wc = np.unravel_index(int(np.argmin(np.where(np.isfinite(win), win, np.inf))), win.shape)
        px, py = known.cell_center(r0 + wr, c0 + wc)
        fx, fy = known.cell_center(fr, fc)
        w *= 1.5
        reach = entry.radius + w + 2 * known.resolution
        return {"label": "visit a frontier", "rank": None,
                "box": (float(px) - w, float(px) + w, float(py) - w, float(py) + w),
                "T": [[float(px) - w, float(py) - w], [float(px) + w, float(py) + w]], "S": None,
                "F": [[float(fx) - reach, float(fy) - reach], [float(fx) + reach, float(fy) + reach]],
                "geodesic_m": float(score[fr, fc])}

    def _commit(self, rid, plan, base, cand, step, known, states, document, others, replanned, info, planning_s,
                eta_note, absent) -> None:
        self.plans[rid], self.t0[rid], self.bases[rid] = plan, step, base
        for other, p in replanned.items():
            self.plans[other], self.t0[other] = p, step
            self.bases[other] = self.fresh_bases.pop(other)
        self.chosen[rid] = {"rank": cand["rank"], "target": list(cand["box"]), "T": cand["T"], "S": cand["S"],
                            "F": cand["F"]}
        self.goals[rid] = cand.get("towards")
        self.failure.pop(rid, None)
        self.failures.pop(rid, None)
        self.version += 1
        self.decisions += 1
        ids = list(self.team.ids)
        folder = self.episode_dir / "decisions" / f"{self.decisions:04d}"
        folder.mkdir(parents=True, exist_ok=True)
        save_npz(known, folder / "map.npz")
        write_json(folder / "poses.json", {k: [float(x) for x in v] for k, v in states.items()})
        write_json(folder / "targets.json", document)
        order = [rid] + list(replanned)
        for r in order:
            write_npz(folder / f"{r}.npz", **controller_arrays(base if r == rid else self.bases[r]))
        d = np.array([[0.0 if a == b else self.team.d_ij(a, b) for b in ids] for a in ids])
        rest = [o for o in ids if o not in order]
        sub = [ids.index(o) for o in rest]
        write_npz(folder / "reserved.npz", **plans_to_arrays({o: self.plans[o] for o in rest}, d[np.ix_(sub, sub)],
                                                             rest, rest, known.digest))
        write_npz(folder / "joint.npz", **plans_to_arrays(self.plans, d, ids, rest + order, known.digest))
        record = {"decision": self.decisions, "step": int(step), "t": round(step * self.tau, 9), "robots": order,
                  "order": order, "chosen": {rid: self.chosen[rid]}, "eta": eta_note,
                  "modes": {r: self.plans[r].mode for r in order},
                  "horizons": {r: self.plans[r].horizon for r in order}, "planning_s": round(planning_s, 4),
                  "first_speed": plan.first_speed,
                  "first_speeds": {r: self.plans[r].first_speed for r in order},
                  "geodesic_m": cand.get("geodesic_m"), "gain": cand.get("gain"),
                  "targets_per_robot": self.params["targets_per_robot"], "informative": self.params["informative"],
                  "window_margin": base.stats.get("window_margin"), "absent": list(absent)}
        write_json(folder / "decision.json", record)
        info["synthesis_s"] += planning_s
        info["events"].append({"type": "decision", "decision": self.decisions, "robot": rid, "target": cand["label"],
                               "mode": plan.mode, "horizon": plan.horizon, "eta": eta_note,
                               "replanned": list(replanned), "planning_s": round(planning_s, 4)})

    # ---------------------------------------------------------------------------------------- termination
    def _termination(self, step, merged_map, states, info):
        """``(done, termination)``: complete when every robot is idle and no frontier is reachable; stuck
        when robots are idle with reachable frontiers and nothing changed for ``stuck_s``."""

        idle = all(self._finished(r, step) and not self.chosen.get(r) for r in self.plans)
        if not idle:
            self.idle_since = None
            return False, None
        key = (self.version, int(np.count_nonzero(np.asarray(merged_map.occ) != -1)))
        if self.idle_since is not None and self.idle_since[1] == key:
            if (step - self.idle_since[0]) * self.tau < self.params["stuck_s"]:
                return False, None
        known = self._known_map(merged_map)
        occ = np.asarray(known.occ)
        radius = min(e.radius for e in self.team.robots)
        rc = [known.cell_of(s[0], s[1]) for s in states.values()]
        reach = reachable_frontier(occ, known.resolution, radius, np.array([[int(r), int(c)] for r, c in rc]),
                                   frontier_cells(occ))
        area = float(reach.sum() * known.resolution ** 2)
        if area == 0.0:
            info["events"].append({"type": "exploration_complete"})
            return True, "complete"
        if self.idle_since is None or self.idle_since[1] != key:
            self.idle_since = (step, key)
            return False, None
        if (step - self.idle_since[0]) * self.tau >= self.params["stuck_s"]:
            reasons = [self.failure.get(r, "no_safe_target") for r in self.plans]
            reason = max(REASONS, key=lambda x: (reasons.count(x), REASONS.index(x)))
            info["events"].append({"type": "stuck", "reason": reason, "reachable_frontier_m2": round(area, 4)})
            info["termination_detail"] = {"stuck_reason": reason, "reachable_frontier_m2": round(area, 4)}
            return True, "stuck"
        return False, None
