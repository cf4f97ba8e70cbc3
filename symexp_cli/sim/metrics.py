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
