"""Reach controllers reused across decisions (issue 25; beyond the paper).

An exploring robot asks for the same controller again and again: a target that failed is tried again a few
seconds later, a hand-over is prepared for the set the robot will arrive in, and a robot that waits re-plans.
Between two such requests the map changes, but mostly far away. ``ControllerCache`` keeps the controllers it
synthesized (keyed by robot, grid and target) with the obstacle cells of their grid, and on a new request
re-computes the obstacle cells on the new map and compares:

* the same cells: ``synthesize`` is a function of them (the robot, grid and target being the key), so the
  stored controller *is* the one a fresh synthesis would give; it is returned, winning or not;
* only fewer cells (the map freed space in the domain, it never lost any): every stored transition still
  exists and still avoids the obstacles, and every target cell is still one, so the stored controller stays
  sound on the new map; it is returned when the caller's ``wins`` accepts it (a fresh one could only win more);
* a new obstacle cell anywhere in the grid: the stored winning domain is not assumed; a fresh controller is
  synthesized (and stored).

So a controller the cache returns is exactly a fresh one or sound by the subset argument, and the returned
controller names the new map (``map_digest``), on which ``symexp verify`` re-checks it independently (tests).
Memory is bounded: least recently used entries go first once ``max_mb`` is exceeded, by default 256 MB or an
eighth of the memory budget (``budget``, ``--max-memory``) when that is less, so the synthesis that follows
a decision still fits in the budget the caller set for the whole episode.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace

import numpy as np

from .. import budget
from .abstraction import obstacle_cells
from .synthesis import ReachController, synthesize

DEFAULT_MAX_MB = 256.0


def only_freed(before: np.ndarray, now: np.ndarray) -> bool:
    """Whether the obstacle cells ``now`` are a subset of ``before`` (same grid): the map only freed space."""
    return not (now & ~before).any()


def still_sound(ctrl: ReachController, made_on, occ_map) -> bool:
    """Whether ``ctrl``, synthesized on the map ``made_on``, is sound on ``occ_map`` by the subset rule: its
    grid has no obstacle cell on ``occ_map`` that it did not have on ``made_on``."""
    radius = ctrl.robot.radius
    return only_freed(obstacle_cells(made_on, ctrl.grid, radius), obstacle_cells(occ_map, ctrl.grid, radius))


class ControllerCache:
    """``synthesize`` with reuse (module docstring); ``hits`` counts the reuses by kind, ``misses`` the rest."""

    def __init__(self, max_mb: float | None = None):
        self.max_bytes = (min(int(DEFAULT_MAX_MB * 2 ** 20), budget.limit() // 8) if max_mb is None
                          else int(max_mb * 2 ** 20))
        self.entries: OrderedDict = OrderedDict()
        self.bytes = 0
        self.hits = {"same": 0, "freed": 0}
        self.misses = 0

    @staticmethod
    def key(robot, grid, target, intersample: bool, method=None, inputs=None) -> tuple:
        inputs = robot.inputs if inputs is None else np.asarray(inputs, dtype=float)
        return (robot.to_json(), grid.lower.tobytes(), grid.eta.tobytes(), tuple(grid.shape), tuple(grid.periodic),
                tuple(float(t) for t in target), bool(intersample), method or robot.reach, inputs.tobytes())

    def synthesize(self, occ_map, robot, target, grid, intersample: bool = True, wins=None, method=None,
                   inputs=None, extra_obstacles=None) -> ReachController:
        """A reach controller for ``target`` on ``grid`` of ``occ_map`` (the arguments of
        ``synthesis.synthesize``): stored, when the module docstring's rules allow (``wins(controller) ->
        bool`` decides for a map that only freed space; without it only the same obstacles reuse), else
        fresh. ``extra_obstacles`` count as obstacle cells in the comparison as in the synthesis."""
        key = self.key(robot, grid, target, intersample, method, inputs)
        now = obstacle_cells(occ_map, grid, robot.radius)
        if extra_obstacles is not None:
            now = now | np.asarray(extra_obstacles, dtype=bool)
        stored = self.entries.get(key)
        if stored is not None:
            before, ctrl = stored
            self.entries.move_to_end(key)
            if np.array_equal(now, before):
                self.hits["same"] += 1
                return replace(ctrl, map_digest=occ_map.digest, stats={**ctrl.stats, "cached": "same"})
            if only_freed(before, now):
                reused = replace(ctrl, map_digest=occ_map.digest, stats={**ctrl.stats, "cached": "freed"})
                if wins is not None and wins(reused):
                    self.hits["freed"] += 1
                    return reused
        self.misses += 1
        ctrl = synthesize(occ_map, robot, target, grid=grid, intersample=intersample, method=method, inputs=inputs,
                          extra_obstacles=extra_obstacles)
        self._store(key, now, ctrl)
        return ctrl

    def _store(self, key, obstacles, ctrl) -> None:
        if key in self.entries:
            self.bytes -= self._size(self.entries.pop(key))
        entry = (obstacles, ctrl)
        self.entries[key] = entry
        self.bytes += self._size(entry)
        while self.bytes > self.max_bytes and len(self.entries) > 1:
            self.bytes -= self._size(self.entries.popitem(last=False)[1])

    @staticmethod
    def _size(entry) -> int:
        obstacles, ctrl = entry
        return int(obstacles.nbytes + ctrl.value.nbytes + ctrl.best_input.nbytes)

    def stats(self) -> dict:
        return {"hits": dict(self.hits), "misses": self.misses, "entries": len(self.entries),
                "mb": round(self.bytes / 2 ** 20, 1)}


def synthesize_with(cache: ControllerCache | None, occ_map, robot, target, grid, **options) -> ReachController:
    """``synthesis.synthesize`` on ``grid``, through ``cache`` when there is one (``options``: the cache's)."""
    if cache is None:
        options.pop("wins", None)
        return synthesize(occ_map, robot, target, grid=grid, **options)
    return cache.synthesize(occ_map, robot, target, grid, **options)
