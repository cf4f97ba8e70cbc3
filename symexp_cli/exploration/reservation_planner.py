"""The exploration loop without a round barrier (paper section III and Problem 2.4, coordinated by
reservations; ``--coordination paper`` gives the paper's rounds, ``exploration.round_planner``).

Every robot has a plan at all times (``reservations.tubes.Plan``; at the start, and whenever it has nothing to
do, it is parked where it stands). A robot gets a **decision** as soon as it is in its target (not only when
its plan's worst-case horizon has passed), while the others keep executing theirs:

1. safe frontier targets on the merged map (``targets.sftd.detect_targets``: ``targets_per_robot`` ranked ones
   and ``informative`` more next to large unknown areas), assigned for the team by information gain per time
   (``exploration.candidates``); the map is coarsened conservatively to about ``planning_resolution_m`` first
   (``maps.merge.coarsen``) when it is finer;
2. for each candidate, a reach controller on a local domain (``exploration.local_controller``);
3. a plan against the other robots' current plans, re-based to now (``reservations.coordination.plan_robot``);
   if none exists, the robots still driving give way or idle robots step aside (``exploration.making_way``);
4. otherwise the robot stays parked (always safe: every other plan keeps away from its cell) and tries again
   ``retry_s`` later.

While a robot drives, its next decision is prepared from the set it will arrive in and it drives through its
target into it (``exploration.handover``); a robot that waits for another's reservation is re-planned when
the others' tubes have shrunk (``_replan_waiting``). Each decision that gives a robot a plan (``kind``:
``target``, ``handover`` or ``replan``) is written under ``decisions/NNNN/`` in the stand-alone commands'
formats: ``map.npz``, ``poses.json``, ``targets.json``, ``<id>.npz`` (the reach controller of each re-planned
robot), ``reserved.npz`` (the plans it was planned against, ``symexp-joint/2``), ``joint.npz`` (every robot's
plan from then on) and ``decision.json``. ``symexp compose <id>.npz --reserved reserved.npz --order ...``
reproduces ``joint.npz``, and ``symexp verify joint.npz`` re-checks it (tests do both).

Beyond the paper: unknown cells that stay unknown after a robot stood in the target whose frontier window held
them are *exhausted*: marked occupied in later decisions (only adds obstacles). Termination is the stopping
rule every planner shares (``maps.completion``): ``complete`` when no open frontier cluster is left; when the
robots are idle with open frontiers left and nothing changes for ``stuck_s`` simulated seconds, ``stuck``
with the reason (no safe target, no winning controller, no joint strategy).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import SymexpFailure
from ..fileio import write_json, write_npz
from ..maps.completion import CompletionCheck
from ..maps.geodesic import geodesic_from
from ..maps.map_files import save_npz
from ..maps.merge import coarsen
from ..maps.occupancy import OccupancyMap
from ..reservations.coordination import plan_robot
from ..reservations.tubes import parked_plan, plans_to_arrays, rebase
from ..symbolic.controller_cache import ControllerCache, still_sound
from ..symbolic.controller_files import controller_arrays
from ..targets.sftd import detect_targets
from .candidates import Teammate, rank_targets, top_speed
from .handover import arrival_boxes, covers, winning
from .local_controller import reach_controller
from .making_way import make_way, plan_with_yield
from .people_guard import PeopleWatch, cascade

REASONS = ("no_safe_target", "no_winning_controller", "no_joint_strategy", "person_near")
_FROM_TARGET = object()  # a hand-over's first-step bound: the one its current target calls for


class ReservationPlanner:
    """Symbolic-control exploration with reservations (the planner ``symbolic`` of ``symexp simulate``)."""

    name = "symbolic"

    def __init__(self, intersample: bool = True, decision_wall: float = 20.0, max_target_m: float = 5.0,
                 retry_s: float = 2.0, stuck_s: float = 30.0, replan_s: float = 2.0, candidates: int = 4, refine: bool = True,
                 targets_per_robot: int = 10, informative: int = 20, gain_range_m: float = 5.0,
                 decision_cost_s: float = 2.0, planning_resolution_m: float = 0.05, handover: bool = True,
                 handover_s: float = 5.0):
        self.params = {"coordination": "reservations", "intersample": bool(intersample),
                       "decision_wall_s": float(decision_wall), "max_target_m": float(max_target_m),
                       "retry_s": float(retry_s), "stuck_s": float(stuck_s), "replan_s": float(replan_s),
                       "candidates": int(candidates), "refine": bool(refine),
                       "targets_per_robot": int(targets_per_robot), "informative": int(informative),
                       "gain_range_m": float(gain_range_m),
                       "decision_cost_s": float(decision_cost_s),
                       "planning_resolution_m": float(planning_resolution_m), "handover": bool(handover),
                       "handover_s": float(handover_s)}
        self.deadline = None  # an episode's wall budget (time.monotonic()), set by the simulator
        self.detections = ()  # this instant's people detections, set by the simulator (sim.interface)
        self.stopped = ()     # robots a contact with a person stopped in the last period, set by the simulator
        self.trace = None     # a callable for debugging messages

    # -------------------------------------------------------------------------------------------- set-up
    def reset(self, team, world, rng, episode_dir) -> None:
        self.team = team
        self.tau = world.sampling_time
        self.episode_dir = Path(episode_dir)
        self.plans, self.t0, self.bases, self.chosen, self.goals = {}, {}, {}, {}, {}
        self.maps, self.planned_at, self.document = {}, {}, None  # per robot: its plan's map, when last (re)planned
        self.prepared: dict = {}  # per robot: its next decision, prepared while it drives (hand-over)
        self.plan_no: dict = {}   # per robot: the decision that made its current plan
        self.driven: dict = {}    # per robot: (worst-case seconds, geodesic metres) of its plans so far
        self.last_try: dict = {}
        self.failure: dict = {}
        self.failures: dict = {}  # consecutive decisions without a plan, per robot
        self.decisions = 0
        self.exhausted = np.zeros(world.shape, dtype=bool)
        self.idle_since = None
        self.version = 0  # bumps whenever a plan changes, so idle robots know when to try again
        self.completion = CompletionCheck(team.stopping_rule, [e.radius for e in team.robots],
                                          [e.robot.sensor.range for e in team.robots], world.shape)
        # A robot given the zero input stays exactly where it is, so while it rests the state it was in when it
        # stopped still bounds where it truly is; its estimate keeps moving within the localization error. Plans
        # are looked up with that state (the "belief") while a robot with a localization error rests.
        self.belief: dict = {}
        self.resting: dict = {}
        self.fresh_bases: dict = {}  # controllers made in this decision for robots re-planned after the deciding one
        self.people = None if team.people is None else PeopleWatch(team.people)  # exploration.people_guard
        self.cache = ControllerCache()  # controllers of earlier decisions (symbolic.controller_cache)
        self.requested = time.perf_counter()  # when this instant's requests came (decision latency)

    # ------------------------------------------------------------------------------------------------ act
    def act(self, step, merged_map, poses):
        team = self.team
        states = {e.id: np.asarray(p, dtype=float)[: e.robot.model.n] for e, p in zip(team.robots, poses)}
        for e in team.robots:
            if self.resting.get(e.id) and e.robot.localization_error.any():
                states[e.id] = self.belief[e.id]
            self.belief[e.id] = states[e.id]
        info = {"events": [], "synthesis_s": 0.0}
        t_act = self.requested = time.perf_counter()  # every decision of this instant was requested now
        if not self.plans:
            for e in team.robots:
                self.plans[e.id] = parked_plan(e.id, e.robot, states[e.id], merged_map.digest)
                self.t0[e.id] = step
        if self.people is not None:
            shrink = 1 + int(np.ceil(max(float(np.max(e.robot.localization_error[:2])) for e in team.robots)
                                     / merged_map.resolution))
            self.people.update(self.detections, step * self.tau, merged_map, [states[e.id][:2] for e in team.robots],
                               [e.robot.sensor.range for e in team.robots], shrink)
        contact = [rid for rid in self.stopped if rid in self.plans]
        if contact:  # off its tube where the person stopped it: park it there, and whoever relied on its tube
            self._stop(contact, step, states, merged_map, info, "stopped_by_contact")
        positions = [s[:2] for s in states.values()]
        if self.completion.due(step) and self.completion(merged_map, positions, given_up=self.exhausted).complete:
            info["events"].append({"type": "exploration_complete"})
            return self._done(info, "complete")
        known = int(np.count_nonzero(np.asarray(merged_map.occ) != -1))
        # Requests first: a robot in its target is answered before the work for robots still driving (their
        # next decisions, prepared ahead), which can wait for a later instant without anyone standing still.
        driving = [e.id for e in team.robots if not self._idle(e.id, step, states[e.id])]
        for e in team.robots:
            rid = e.id
            if rid in driving:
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
            if not self._hand_over(rid, step, merged_map, states, info):
                self._decide(rid, step, merged_map, states, info)
            known = int(np.count_nonzero(np.asarray(merged_map.occ) != -1))
        if self.params["handover"]:
            for rid in driving:
                self._prepare(rid, step, merged_map, states, info)
                self._drive_through(rid, step, merged_map, states, info)
        self._replan_waiting(step, merged_map, states, info)
        info["round"] = self.decisions
        info["planning_s"] = time.perf_counter() - t_act
        info["targets"] = {rid: list(c["target"]) for rid, c in self.chosen.items() if c}
        termination = self._stuck(step, merged_map, states, info)
        if termination:
            return self._done(info, termination)
        out, info["activity"] = [], {}
        for e in team.robots:
            u, v = self.plans[e.id].input_at(step - self.t0[e.id], states[e.id])
            if u is None:
                raise SymexpFailure(f"robot {e.id} left its plan's tube at step {step}: a guarantee was violated "
                                    "(please report this)")
            out.append(u)
            if v == 0:
                info["activity"][e.id] = "no_plan"  # parked in its target or where it stands: nothing to do
            elif not np.any(u):
                info["activity"][e.id] = "waiting"
        if self.people is not None:
            for rid in self._guard(step, states, merged_map, out, info):
                out[team.ids.index(rid)] = np.zeros(team.entry(rid).robot.model.m)
                info["activity"][rid] = "waiting"
        for e, u in zip(team.robots, out):
            self.resting[e.id] = not np.any(u != 0.0)
        return out, False, info

    # ------------------------------------------------------------------------------------------- people
    def _guard(self, step, states, merged_map, inputs, info) -> set:
        """The robots that must not move this step (``people_guard``): those whose step hull could meet a
        person's tube at the step's end, and those the cascade stops with them; they are parked."""
        team = self.team
        moving = [e for e, u in zip(team.robots, inputs) if np.any(u)]
        if not moving:
            return set()
        hulls = []
        for e in moving:
            plan = self.plans[e.id]
            hulls.append(plan.hull[plan.row(step - self.t0[e.id], plan.flat_cell(states[e.id]))])
        ok = self.people.clear(hulls, [e.radius for e in moving], (step + 1) * self.tau, self.tau)
        vetoed = [e.id for e, fine in zip(moving, ok) if not fine]
        return self._stop(vetoed, step, states, merged_map, info, "people_guard") if vetoed else set()

    def _stop(self, first, step, states, merged_map, info, why) -> set:
        """Park the robots ``first`` where they stand, and every robot whose remaining plan relied on their
        tubes (``people_guard.cascade``); each decides again after ``retry_s``. Returns the parked ids."""
        resting = {r: parked_plan(r, self.team.entry(r).robot, states[r], merged_map.digest) for r in self.plans}
        future = {}
        for o, plan in self.plans.items():
            later = plan.k >= min(step - self.t0[o], plan.horizon)
            if o not in first and np.any(plan.action[later] >= 0):
                future[o] = plan.hull[later]
        stopped = cascade(first, {r: p.hull[0] for r, p in resting.items()}, future, self.team.d_ij)
        for r in sorted(stopped):
            self.plans[r], self.t0[r] = resting[r], step
            self.chosen[r] = None
            self.prepared.pop(r, None)
            self.last_try[r] = (step, None)
            info["events"].append({"type": why if r in first else "cascade_stop", "robot": r})
        self.version += 1
        return stopped

    def _reserved(self, rid, step, others) -> list:
        """What ``rid`` plans against: the others' plans (re-based to now) and the people's tubes."""
        return [(p, self.team.d_ij(rid, o)) for o, p in others.items()] + self._people_tubes(step)(rid)

    def _people_tubes(self, step):
        """``id -> [(tube, r + R)]``: the people's tubes a plan made now must respect for the assumption's first
        steps (``people_guard``; none without the team file's people block)."""
        if self.people is None:
            return lambda rid: []
        return lambda rid: self.people.reserved(step * self.tau, self.tau, self.team.entry(rid).radius)

    def _person_near(self, rid, step, states) -> bool:
        """Whether ``rid`` resting where it stands is within reach of a person's tube at the next instant: it
        would have no first move (``people_guard``), so it stays parked and tries again later."""
        if self.people is None:
            return False
        box = parked_plan(rid, self.team.entry(rid).robot, states[rid]).hull
        return not bool(self.people.clear(box, [self.team.entry(rid).radius], (step + 1) * self.tau, self.tau)[0])

    def _done(self, info, termination):
        info["termination"] = termination
        info.setdefault("round", self.decisions)
        return [np.zeros(e.robot.model.m) for e in self.team.robots], True, info

    # ------------------------------------------------------------------------------------------ hand-over
    def _prepare(self, rid, step, merged_map, states, info) -> None:
        """While ``rid`` drives and its plan has at most ``handover_s`` left in the worst case, prepare its next
        decision from the set it will arrive in (``handover``): targets from its target's centre, and the
        first reach controller whose winning domain covers every arrival cell under the first-step bound."""
        decision = self.plan_no.get(rid)
        k = step - self.t0[rid]
        if rid not in self.bases or self.prepared.get(rid, {}).get("for") == decision:
            return
        value = self.plans[rid].input_at(k, states[rid])[1]
        if value * self.tau > self.params["handover_s"] or (self.deadline and time.monotonic() > self.deadline):
            return
        self.prepared[rid] = {"for": decision}
        t0 = time.perf_counter()
        chosen = self.chosen[rid]
        x0, x1, y0, y1 = chosen["target"]
        at = np.asarray(states[rid], dtype=float).copy()
        at[:2] = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        boxes = arrival_boxes(rebase(self.plans[rid], k, states[rid]))
        first_speed = self.team.first_step_speed if chosen.get("S") is not None else None
        known = self._known_map(merged_map)
        at_states = {**states, rid: at}
        absent = self._absent(rid, step, states)
        poses = {q: np.r_[v, [0.0] * (3 - len(v))] for q, v in at_states.items()}
        document = detect_targets(known, self.team, poses, targets_per_robot=self.params["targets_per_robot"],
                                  absent=absent, informative=self.params["informative"]).to_json()
        candidates, _ = self._candidates(rid, step, known, at_states, document, absent)
        robot = self.team.entry(rid).robot
        for cand in candidates[:2]:
            ctrl, eta = self._controller(robot, known, at, cand["box"], cand.get("refine", True),
                                         wins=lambda c: covers(c, known, boxes, first_speed))
            if ctrl is not None:
                record = {"handover_from": decision, "arrival": np.round(boxes, 9).tolist()}
                self.prepared[rid].update(ctrl=ctrl, cand={**cand, "kind": "handover", "record": record},
                                          document=document, eta=eta, first_speed=first_speed, absent=absent)
                break
        info["synthesis_s"] += time.perf_counter() - t0

    def _hand_over(self, rid, step, merged_map, states, info, first_speed=_FROM_TARGET) -> bool:
        """Plan ``rid`` with its prepared next controller against the others' plans re-based to now (on
        arrival: under the first-step bound); commit it as a ``handover`` decision. False when nothing was
        prepared for its current plan or no plan exists (then it decides as usual)."""
        prep = self.prepared.get(rid, {})
        if "ctrl" not in prep or prep["for"] != self.plan_no.get(rid):
            return False
        t0 = time.perf_counter()
        speed = prep["first_speed"] if first_speed is _FROM_TARGET else first_speed
        others = self._others(rid, step, states)
        # Planned and recorded on today's map, on which the others' plans were made: the controller was
        # solved on the map of its preparation, whose obstacle cells contain today's (a free cell stays free,
        # and unknown cells were obstacles already), so its transitions hold here too; the verifier re-checks
        # it on this map.
        known = self._known_map(merged_map)
        ctrl = replace(prep["ctrl"], map_digest=known.digest)
        plan, _ = plan_robot(rid, ctrl, states[rid], known, self._reserved(rid, step, others), speed,
                             deadline=time.monotonic() + self.params["decision_wall_s"], cache=self.cache)
        if plan is None or plan.horizon == 0:
            return False
        cand = prep["cand"]
        cand = {**cand, "record": {**cand["record"], "on_arrival": first_speed is _FROM_TARGET}}
        self._commit(rid, plan, ctrl, cand, step, known, states, prep["document"], others, {}, info,
                     time.perf_counter() - t0, prep["eta"], prep["absent"])
        return True

    def _drive_through(self, rid, step, merged_map, states, info) -> None:
        """Hand over before the target when it has lost its purpose (a transit waypoint, or a target whose
        frontier window a scan has already cleared of unknown cells) and the robot's state is already winning
        for the prepared controller: from its cell, without the first-step bound."""
        prep = self.prepared.get(rid, {})
        chosen = self.chosen.get(rid)
        if "ctrl" not in prep or not chosen or (step - prep.get("tried", -10 ** 9)) * self.tau < self.params["replan_s"]:
            return
        if not winning(prep["ctrl"], states[rid]) or (chosen.get("F") is not None
                                                       and self._unknown_in(chosen["F"], merged_map)):
            return
        prep["tried"] = step
        self._hand_over(rid, step, merged_map, states, info, first_speed=None)

    @staticmethod
    def _unknown_in(box, merged_map) -> bool:
        """Whether the world box ``[[x0, y0], [x1, y1]]`` holds an unknown cell of the merged map."""
        (x0, y0), (x1, y1) = box
        r0, c0 = merged_map.cell_of(x0, y0)
        r1, c1 = merged_map.cell_of(x1, y1)
        occ = np.asarray(merged_map.occ)
        return bool((occ[max(int(r0), 0):max(int(r1) + 1, 0), max(int(c0), 0):max(int(c1) + 1, 0)] == -1).any())

    # ------------------------------------------------------------------------------------------ re-plans
    def _replan_waiting(self, step, merged_map, states, info) -> None:
        """Re-plan each robot that stands waiting for another robot's reservation, to its same target against
        the others' plans re-based to now, at most every ``replan_s``; the new plan is taken when it reaches
        the target at least ``replan_s`` sooner in the worst case (two waiting robots re-planning by turns
        for a step's gain each made a decision folder every second). The others' tubes shrink as they drive (a re-based tube starts
        from the one cell the robot is in), so a wait that was needed against their worst case often no
        longer is. A new plan keeps ``d_ij`` from every other
        plan by construction, so the team stays separated; it is recorded and verified like any decision.
        It is planned and recorded on today's map, on which every other plan holds (each was made on an
        earlier or the same map, whose obstacle cells contain today's); the robot's controller was made on an
        earlier map, so a re-plan is made only while its grid has no obstacle cell today that it did not have
        then (``symbolic.controller_cache``'s subset rule): the record stays a certificate."""
        for e in self.team.robots:
            rid = e.id
            k = step - self.t0[rid]
            if rid not in self.bases or k < 1:
                continue
            u, value = self.plans[rid].input_at(k, states[rid])
            if value <= 0 or np.any(u) or (step - self.planned_at[rid]) * self.tau < self.params["replan_s"]:
                continue
            if self.deadline is not None and time.monotonic() > self.deadline:
                return
            t0 = time.perf_counter()
            known = self._known_map(merged_map)
            base = self.bases[rid]
            if known.digest != base.map_digest and not still_sound(base, self.maps[rid], known):
                continue
            base = replace(base, map_digest=known.digest)
            others = self._others(rid, step, states)
            plan, _ = plan_robot(rid, base, states[rid], known, self._reserved(rid, step, others), None,
                                 deadline=time.monotonic() + self.params["decision_wall_s"], cache=self.cache)
            self.planned_at[rid] = step
            gain = max(1, int(round(self.params["replan_s"] / self.tau)))  # no churn for a step or two
            if plan is None or plan.value[0] > value - gain:
                continue
            c = self.chosen[rid]
            cand = {"rank": c["rank"], "box": tuple(c["target"]), "T": c["T"], "S": c["S"], "F": c["F"],
                    "towards": self.goals.get(rid), "label": "re-plan", "kind": "replan"}
            self._commit(rid, plan, base, cand, step, known, states, self.document, others, {}, info,
                         time.perf_counter() - t0, [float(x) for x in base.grid.eta[:2]], ())

    def _absent(self, rid, step, states) -> tuple:
        """Robots that failed their last decisions and stand still: they own no submap, the others explore
        for them."""
        return tuple(o for o in self.team.ids if o != rid and self.failures.get(o, 0) >= 2
                     and self._idle(o, step, states[o]))

    def _idle(self, rid, step, state) -> bool:
        """True when the robot's plan is over or has brought it into its target (value 0): it is free for its
        next decision at once, not only when its plan's worst-case horizon has passed."""
        k = step - self.t0[rid]
        return k >= self.plans[rid].horizon or self.plans[rid].input_at(k, state)[1] == 0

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
        if self._person_near(rid, step, states):
            self._failed(rid, "person_near", [], info)
            return
        self.fresh_bases.clear()
        deadline = time.monotonic() + self.params["decision_wall_s"]
        if self.deadline is not None:
            deadline = min(deadline, self.deadline)
        entry = self.team.entry(rid)
        poses = {k: np.r_[v, [0.0] * (3 - len(v))] for k, v in states.items()}
        absent = self._absent(rid, step, states)
        for _ in range(3):  # targets from which nothing could be seen are exhausted: look again without them
            known = self._known_map(merged_map)
            found = detect_targets(known, self.team, poses, targets_per_robot=self.params["targets_per_robot"],
                                   absent=absent, informative=self.params["informative"])
            document = found.to_json()
            candidates, blind = self._candidates(rid, step, known, states, document, absent)
            for box in blind:
                self._exhaust(box, merged_map)
            if candidates or not blind:
                break
        reason = "no_safe_target" if not candidates else "no_winning_controller"
        others = self._others(rid, step, states)
        attempts = []
        previous = self.chosen.get(rid)
        first_speed = self.team.first_step_speed if previous and previous.get("S") is not None else None
        fresh: dict = {}  # controllers for the robots that may give way, made once per decision
        for cand in candidates:
            if time.monotonic() > deadline:
                info["events"].append({"type": "decision_budget", "robot": rid, "reason": "wall budget spent"})
                break
            info["status"] = f"{rid}: synthesizing target {cand['label']}"
            base, eta_note = self._controller(entry.robot, known, states[rid], cand["box"], cand.get("refine", True))
            attempts.append({"target": cand["label"], "eta": eta_note})
            if base is None:
                continue
            reason = "no_joint_strategy"
            plan, pinfo = plan_robot(rid, base, states[rid], known, self._reserved(rid, step, others), first_speed,
                                     deadline=deadline, cache=self.cache)
            replanned = {}
            if plan is None:
                # a re-planned robot's controller is made on this decision's map, so the decision replays
                plan, replanned, self.fresh_bases = plan_with_yield(self.team, rid, base, states, known, others,
                                                                    self.bases, first_speed, deadline, self._controller,
                                                                    fresh, people=self._people_tubes(step),
                                                                    cache=self.cache)
            if plan is None:
                plan, replanned, moved = make_way(self.team, rid, base, cand["box"], states, known, others,
                                                  {o for o, c in self.chosen.items() if c}, first_speed, deadline,
                                                  self._controller, self._trace, people=self._people_tubes(step),
                                                  cache=self.cache)
                for other, (spot_base, spot) in moved.items():
                    self.fresh_bases[other] = spot_base
                    self.chosen[other] = {"rank": None, "target": list(spot), "T": None, "S": None, "F": None}
                    info["events"].append({"type": "make_way", "robot": other, "for": rid, "target": list(spot)})
            if plan is None:
                attempts[-1]["result"] = pinfo.get("result")
                continue
            self._commit(rid, plan, base, cand, step, known, states, document, others, replanned, info,
                         time.perf_counter() - t0, eta_note, absent)
            return
        self._failed(rid, reason, attempts, info)

    def _failed(self, rid, reason, attempts, info) -> None:
        """``rid``'s decision gave it no plan: it stays parked and tries again after ``retry_s``."""
        self.failure[rid] = reason
        self.failures[rid] = self.failures.get(rid, 0) + 1
        self.chosen[rid] = None
        info["events"].append({"type": "no_plan", "robot": rid, "reason": reason, "attempts": attempts[:6],
                               "latency_s": round(time.perf_counter() - self.requested, 6)})

    def _trace(self, message: str) -> None:
        if self.trace is not None:
            self.trace(message)

    def _controller(self, robot, known, state, box, refine: bool = True, wins=None):
        """``local_controller.reach_controller`` with this planner's settings."""
        return reach_controller(robot, known, state, box, intersample=self.params["intersample"],
                                refine=refine and self.params["refine"], wins=wins, cache=self.cache)

    def _candidates(self, rid, step, known, states, document, absent) -> tuple[list, list]:
        """``candidates.rank_targets`` for ``rid``, with the team: the other robots' targets claim what a
        scan from there will see, and the robots still driving (or idle, if their last decision did not fail)
        take part in the assignment from their current target, after the time their plan still needs."""
        others = {o: c for o, c in self.chosen.items() if o != rid and c}
        centres = [(0.5 * (c["target"][0] + c["target"][1]), 0.5 * (c["target"][2] + c["target"][3]))
                   for c in others.values()]
        windows = [c["F"] for c in others.values() if c.get("F") is not None]
        mates = []
        for e in self.team.robots:
            o = e.id
            if o == rid or o in absent or self.failures.get(o, 0) >= 1:
                continue
            start = centres[list(others).index(o)] if o in others else tuple(states[o][:2])
            value = self.plans[o].input_at(step - self.t0[o], states[o])[1]
            mates.append(Teammate(start=start, delay_s=max(value, 0) * self.tau, pace=self._pace(o),
                                  dist=geodesic_from(known, e.radius, np.asarray(start, float)[None, :])))
        return rank_targets(self.team.entry(rid), known, states[rid], document["robots"].get(rid, []), self.params,
                            self.team.stopping_rule, centres, windows, mates, self.goals.get(rid), self._pace(rid))

    def _pace(self, rid) -> float:
        """Seconds per metre the robot's certified plans have taken in the worst case (their horizon over the
        geodesic length of their trip), over its decisions so far; its top speed's before it has driven 1 m."""
        seconds, metres = self.driven.get(rid, (0.0, 0.0))
        return seconds / metres if metres >= 1.0 else 1.0 / top_speed(self.team.entry(rid).robot)

    def _commit(self, rid, plan, base, cand, step, known, states, document, others, replanned, info, planning_s,
                eta_note, absent) -> None:
        self.plans[rid], self.t0[rid], self.bases[rid] = plan, step, base
        self.maps[rid], self.planned_at[rid], self.document = known, step, document
        self.plan_no[rid] = self.decisions + 1
        if cand.get("geodesic_m"):
            seconds, metres = self.driven.get(rid, (0.0, 0.0))
            self.driven[rid] = (seconds + plan.horizon * self.tau, metres + float(cand["geodesic_m"]))
        for other, p in replanned.items():
            self.plans[other], self.t0[other] = p, step
            self.maps[other], self.planned_at[other], self.plan_no[other] = known, step, self.decisions + 1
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
        record = {"decision": self.decisions, "kind": cand.get("kind", "target"), "step": int(step),
                  "t": round(step * self.tau, 9), "robots": order,
                  "order": order, "chosen": {rid: self.chosen[rid]}, "eta": eta_note,
                  "modes": {r: self.plans[r].mode for r in order},
                  "horizons": {r: self.plans[r].horizon for r in order}, "planning_s": round(planning_s, 4),
                  "first_speed": plan.first_speed,
                  "first_speeds": {r: self.plans[r].first_speed for r in order},
                  "geodesic_m": cand.get("geodesic_m"), "gain": cand.get("gain"),
                  "targets_per_robot": self.params["targets_per_robot"], "informative": self.params["informative"],
                  "window_margin": base.stats.get("window_margin"), "absent": list(absent), **cand.get("record", {})}
        write_json(folder / "decision.json", record)
        if self.people is not None:
            write_json(folder / "people.json", self.people.record(step, self.tau, order))
        info["synthesis_s"] += planning_s
        event = {"type": "decision", "decision": self.decisions, "kind": record["kind"], "robot": rid,
                 "target": cand["label"], "mode": plan.mode, "horizon": plan.horizon, "eta": eta_note,
                 "replanned": list(replanned), "planning_s": round(planning_s, 4)}
        if record["kind"] != "replan":  # a re-plan of a waiting robot answers no request
            event["latency_s"] = round(time.perf_counter() - self.requested, 6)
        info["events"].append(event)

    # ---------------------------------------------------------------------------------------- termination
    def _stuck(self, step, merged_map, states, info):
        """``"stuck"`` when every robot is idle with open frontiers left (the shared stopping rule,
        ``maps.completion``) and nothing changed for ``stuck_s``, the reason and the open frontier area in
        ``termination_detail``; ``"complete"`` if by then no frontier is open; else None."""

        idle = all(self._idle(r, step, states[r]) and not self.chosen.get(r) for r in self.plans)
        key = (self.version, int(np.count_nonzero(np.asarray(merged_map.occ) != -1)))
        if not idle or self.idle_since is None or self.idle_since[1] != key:
            self.idle_since = (step, key) if idle else None
            return None
        if (step - self.idle_since[0]) * self.tau < self.params["stuck_s"]:
            return None
        found = self.completion(merged_map, [s[:2] for s in states.values()], first_only=False,
                                given_up=self.exhausted)
        if found.complete:
            info["events"].append({"type": "exploration_complete"})
            return "complete"
        reasons = [self.failure.get(r, "no_safe_target") for r in self.plans]
        reason = max(REASONS, key=lambda x: (reasons.count(x), REASONS.index(x)))
        info["events"].append({"type": "stuck", "reason": reason, "reachable_frontier_m2": found.area_m2})
        info["termination_detail"] = {"stuck_reason": reason, "reachable_frontier_m2": found.area_m2}
        return "stuck"
