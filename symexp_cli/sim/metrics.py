"""Exploration-benchmark metrics of an episode (after Explore-Bench, Xu et al., ICRA 2022).

``ExploreBenchTracker`` is fed the merged map at every sampling instant of an episode
(``sim.episode.run_episode``) and, at the end, the robots' own maps and path lengths; ``result`` returns the
keys added to ``episode.json``'s ``metrics`` (and so to ``summary.csv`` and the report):

* ``T90_s``, ``T99_s``: the simulated time (s) of the first sampling instant at which the merged map knows
  at least 90 % (99 %) of the *explorable* area as free; ``None`` if never reached. The explorable area is
  the true free cells 8-connected to a start cell (``reachable_free_cells`` in episode.json), so walled-off
  free cells a robot can never get near do not make T99 unreachable.
* ``path_length_total_m``: the sum over robots of the distance each drove (``path_length_m`` per robot,
  measured on the simulated continuous motion).
* ``overlap_rate``: Explore-Bench's overlap of the robots' sensed areas,
  ``|cells sensed by at least two robots| / |cells sensed by any robot|`` in [0, 1], where a cell is sensed
  by a robot when its own map knows it (free or occupied); 0 for a single robot or nothing sensed.
  ``sensed_cells_per_robot`` gives each robot's own count.

``PersonContacts`` counts the contacts between robots and people (issue 24).

numpy only; nothing here changes how an episode runs.
"""

from __future__ import annotations

import math

import numpy as np

from ..maps.occupancy import FREE, UNKNOWN

THRESHOLDS = {"T90_s": 0.90, "T99_s": 0.99}


class ExploreBenchTracker:
    """Times to coverage thresholds, overlap and path-length totals of one episode."""

    def __init__(self, explorable: np.ndarray):
        self.explorable = np.asarray(explorable, dtype=bool)
        self.n_explorable = int(self.explorable.sum())
        self.times: dict = {k: None for k in THRESHOLDS}

    def coverage(self, merged_occ) -> float:
        """Fraction of the explorable cells the merged map knows as free (1 when nothing is explorable)."""
        if self.n_explorable == 0:
            return 1.0
        return int(np.count_nonzero(self.explorable & (np.asarray(merged_occ) == FREE))) / self.n_explorable

    def update(self, t: float, merged_occ) -> None:
        """Record the thresholds first reached at simulated time ``t`` (call once per sampling instant)."""
        if all(v is not None for v in self.times.values()):
            return
        c = self.coverage(merged_occ)
        for key, threshold in THRESHOLDS.items():
            if self.times[key] is None and c >= threshold - 1e-12:
                self.times[key] = round(float(t), 9)

    def result(self, own_maps, ids, path_length_m: dict) -> dict:
        """The metrics (module docstring) from the robots' own maps and the per-robot path lengths (m)."""
        sensed = [np.asarray(m) != UNKNOWN for m in own_maps]
        counts = np.zeros(self.explorable.shape, dtype=np.int32)
        for s in sensed:
            counts += s
        any_sensed = int(np.count_nonzero(counts >= 1))
        overlap = int(np.count_nonzero(counts >= 2)) / any_sensed if any_sensed and len(sensed) > 1 else 0.0
        return {
            **self.times,
            "path_length_total_m": round(float(sum(float(v) for v in path_length_m.values())), 6),
            "overlap_rate": round(overlap, 6),
            "sensed_cells_per_robot": {rid: int(s.sum()) for rid, s in zip(ids, sensed)},
        }


class PersonContacts:
    """Robot-person contact events of an episode (``sim.world``: a contact begins when a robot's footprint
    meets a person's disc, once per event), fed every step's ``StepOutcome``; ``result`` gives the metrics:

    * ``robot_person_contacts``: every contact event (also ``..._per_robot``);
    * ``robot_caused_person_contacts``: those where the robot was driving (a nonzero input, not yet
      stopped) when the contact began; the rest are people walking into a robot at rest;
    * ``min_person_clearance_m``: the smallest distance between a footprint's edge and a person's disc
      along the executed motion (0 at contact; None without people).
    """

    def __init__(self, ids):
        self.ids = list(ids)
        self.contacts = np.zeros(len(self.ids), dtype=int)
        self.caused = np.zeros(len(self.ids), dtype=int)
        self.min_clearance = math.inf

    def update(self, outcome) -> None:
        for i, _, caused in outcome.person_events:
            self.contacts[i] += 1
            self.caused[i] += bool(caused)
        self.min_clearance = min(self.min_clearance, outcome.min_person_clearance)

    def result(self) -> dict:
        return {
            "robot_person_contacts": int(self.contacts.sum()),
            "robot_caused_person_contacts": int(self.caused.sum()),
            "robot_person_contacts_per_robot": {rid: int(c) for rid, c in zip(self.ids, self.contacts)},
            "min_person_clearance_m": round(self.min_clearance, 6) if math.isfinite(self.min_clearance) else None,
        }


class DecisionLog:
    """How fast a planner answers its robots, and how often it cannot (issue 25), from its events.

    A planner that reports its decisions puts ``latency_s`` (wall seconds from the instant the robot asked,
    i.e. the start of the planner's call at that sampling instant, to its plan or to its refusal) on each
    answer: the symbolic planner's ``decision`` (kinds ``target`` and ``handover``; a ``replan`` of a waiting
    robot answers no request) and ``no_plan`` events, the baselines' ``assignment`` events. ``result`` gives

    * ``decision_latency_s``: ``{p50, p90, max, count}`` over every answer (None without any), and
      ``decision_latency_per_robot_s`` the same per robot;
    * ``decision_count``: the answers that gave a plan;
    * ``no_plan``: ``{total, by_reason, per_robot}``, the symbolic planner's reasons being ``no_safe_target``,
      ``no_winning_controller``, ``no_joint_strategy`` and ``person_near``.
    """

    ANSWERS = ("decision", "no_plan", "assignment")

    def __init__(self, ids):
        self.ids = list(ids)
        self.latency: dict = {rid: [] for rid in self.ids}
        self.plans = 0
        self.refusals: dict = {}
        self.refused = {rid: 0 for rid in self.ids}

    def update(self, events) -> None:
        for ev in events or ():
            kind, rid = ev.get("type"), ev.get("robot")
            if kind not in self.ANSWERS or rid not in self.latency or "latency_s" not in ev:
                continue
            self.latency[rid].append(float(ev["latency_s"]))
            if kind == "no_plan":
                reason = str(ev.get("reason"))
                self.refusals[reason] = self.refusals.get(reason, 0) + 1
                self.refused[rid] += 1
            else:
                self.plans += 1

    @staticmethod
    def _summary(values) -> dict | None:
        if not values:
            return None
        v = np.asarray(values, dtype=float)
        return {"p50": round(float(np.percentile(v, 50)), 6), "p90": round(float(np.percentile(v, 90)), 6),
                "max": round(float(v.max()), 6), "count": int(v.size)}

    def result(self) -> dict:
        return {
            "decision_latency_s": self._summary([x for v in self.latency.values() for x in v]),
            "decision_latency_per_robot_s": {rid: self._summary(v) for rid, v in self.latency.items()},
            "decision_count": self.plans,
            "no_plan": {"total": sum(self.refused.values()), "by_reason": dict(sorted(self.refusals.items())),
                        "per_robot": dict(self.refused)},
        }
