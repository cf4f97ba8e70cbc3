"""Composition of the robots' controlled systems with a distance function, and the joint reach controller
C_B (paper sections III-C and III-D, Theorem 3.13; DESIGN section 3, "Composition and distance, corrected").

Inputs are the per-robot reach controllers of ``symbolic.synthesis`` (one per robot, each for its current target), the
robots' current states, the prescribed distances ``d_ij`` and ``gamma`` of the team. The output is a joint
controller (``formats.joint_file`` describes the file) under which, from the current joint state, every robot reaches its
target, no robot touches an obstacle, and every pair keeps ``||p_i - p_j||_inf >= d_ij`` at every sampling
instant and, with ``intersample`` (the default), during every step in between.

Never the whole product: structure first. The concepts, one module each:

* ``composition.distance``: the distance function, the sound margin and the corrected safety condition (two
  corrections of the paper, both needed for Lemma 3.8, Lemma 3.11 and Theorem 3.13 to hold);
* ``composition.controlled_robot``: each robot's universe, allowed moves (progress, wait, hold or park) and own reach game;
* ``composition.decoupling``: what each robot can sweep from each cell on, and the decoupling of robots whose futures
  stay ``d_ij`` apart;
* ``composition.joint_reach`` and ``composition.group_games``: the joint reach game of every group that interacts, searched on the
  fly from the current joint cell in the move orders that find small closed loops.

``compose`` tries move sets from the leanest (progress only) to the widest (``MOVE_LEVELS``) and then
lower-ranked targets. Soundness (Theorem 3.13 with the corrections) is argued in ``compose``;
``verify.joint`` re-checks every claim of a joint controller file independently of these modules.
"""

from __future__ import annotations

import heapq
import itertools
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import InputError, SymexpFailure
from ..formats.joint_file import joint_arrays
from ..provenance import peak_rss_mb
from ..symbolic.synthesis import synthesize
from .controlled_robot import RobotController, prepare_robot
from .decoupling import BlockGrid, block_grid_for, future_masks
from .group_games import decoupled_groups, solve_groups
from .team_arrays import TeamArrays, team_arrays


@dataclass
class Composition:
    """A composed joint controller (``to_arrays`` gives the ``formats.joint_file`` file)."""

    plans: list
    groups: list
    tables: list
    d: np.ndarray
    gamma: float
    intersample: bool
    wait: bool
    blocks: BlockGrid
    arrays: TeamArrays
    map_digest: str
    stats: dict = field(default_factory=dict)

    @property
    def ids(self) -> list[str]:
        return [p.id for p in self.plans]

    def to_arrays(self) -> dict:
        """The arrays of a ``symexp-joint/1`` file (``formats.joint_file.joint_arrays``)."""

        group_of = np.zeros(len(self.plans), dtype=np.int64)
        for g, members in enumerate(self.groups):
            group_of[members] = g
        robots = []
        for p in self.plans:
            c = p.ctrl
            single_input = np.where(p.single_move >= 0, p.m_input[np.maximum(p.single_move, 0)], -1)
            robots.append({"model": np.array(c.robot.to_json()), "lower": c.grid.lower, "eta": c.grid.eta,
                           "shape": np.asarray(c.grid.shape, np.int64), "periodic": np.asarray(c.grid.periodic, bool),
                           "target": np.asarray(c.target, float), "inputs": np.asarray(c.inputs, float),
                           "intersample": np.array(bool(c.intersample)), "reach": np.array(c.method),
                           "source": np.array(c.source), "start": np.asarray(p.state, float),
                           "goal_kind": np.array(p.goal_kind), "park_input": np.array(int(p.park_input)),
                           "cells": p.cells, "value": p.single_value.astype(np.int32),
                           "input": single_input.astype(np.int32), "goal": p.goal, "mask": p.masks})
        tables = []
        for tab in self.tables:
            states = np.full(tab.local.shape, -1, dtype=np.int64)
            inputs = np.full(tab.local.shape, -1, dtype=np.int32)
            for q in tab.robots:
                p = self.plans[q]
                states[:, q] = p.cells[tab.local[:, q]]
                inputs[:, q] = p.m_input[tab.moves[:, q]]
            tables.append({"robots": np.asarray(tab.robots, np.int64), "keys": tab.keys, "states": states,
                           "value": tab.value.astype(np.int32), "input": inputs})
        return joint_arrays(self.ids, self.d, self.gamma, self.intersample, self.map_digest, __version__, group_of,
                            self.arrays.stride, self.blocks.to_npz(), robots, tables, self.stats)


def compose_plans(plans, d, gamma: float, intersample: bool = True, max_states: int = 1_000_000,
                  map_digest: str = "", wait: bool = True, strategy: str = "auto") -> Composition:
    """Decouple, then solve the joint game of every group that interacts (the core of ``compose``)."""
    t0 = time.perf_counter()
    blocks = block_grid_for(plans)
    for p in plans:
        p.masks = future_masks(p, blocks)
    arrays = team_arrays(plans, np.asarray(d, float), blocks)
    groups = decoupled_groups(plans, arrays)
    t1 = time.perf_counter()
    tables, stats = solve_groups(plans, groups, arrays, gamma, intersample, max_states, strategy)
    t2 = time.perf_counter()
    values = []
    for g in groups:
        if len(g) == 1:
            values.append(int(plans[g[0]].single_value[plans[g[0]].start_local]))
        else:
            values.append(next(s["value"] for s in stats["groups"] if s["robots"] == [plans[r].id for r in g]))
    stats.update({"robots": {p.id: p.stats for p in plans}, "decoupling": [[plans[r].id for r in g] for g in groups],
                  "start_value": int(max(values)), "block_shape": list(blocks.shape),
                  "block_size": [float(s) for s in blocks.size], "masks_s": round(t1 - t0, 4),
                  "joint_s": round(t2 - t1, 4), "peak_rss_mb": round(peak_rss_mb(), 1)})
    return Composition(plans=plans, groups=groups, tables=tables, d=np.asarray(d, float), gamma=float(gamma),
                       intersample=bool(intersample), wait=bool(wait), blocks=blocks, arrays=arrays,
                       map_digest=map_digest, stats=stats)


def _config_key(config: dict) -> str:
    """A robot configuration without its quantization and reach method (what ``synth --eta`` may change)."""
    return json.dumps({k: v for k, v in config.items() if k not in ("eta", "reach")}, sort_keys=True)


def match_controllers(specs, team, poses) -> dict:
    """Assign controller files to the team's robots: ``{id: RobotController}``.

    ``specs`` are ``ID=path`` (explicit) or ``path``. A bare path goes to the robot whose id is the file's
    stem (``ctrl/R2.npz``), else to the robot whose configuration (the model JSON stored in the file, ignoring
    eta and reach) it was made for; when several robots share a configuration, the assignment with the
    smallest sum of start values wins (each robot gets the controller of the target nearest to it). Every
    robot needs exactly one controller.
    """

    explicit, bare = {}, []
    for spec in specs:
        spec = str(spec)
        head, sep, tail = spec.partition("=")
        if sep and head in team.ids:
            if head in explicit:
                raise InputError(f"two controllers given for robot {head}", tail)
            explicit[head] = RobotController.from_file(tail)
        else:
            bare.append(spec)
    out = dict(explicit)
    pending = []
    for path in bare:
        stem = Path(path).stem
        if stem in team.ids and stem not in out:
            out[stem] = RobotController.from_file(path)
        else:
            pending.append((path, RobotController.from_file(path)))
    # the rest: by configuration; several robots sharing one get the assignment that minimizes the sum of
    # their start values (each robot the controller of the nearest target), unreachable counting as huge
    by_key: dict = {}
    for path, ctrl in pending:
        by_key.setdefault(_config_key(ctrl.robot.source), []).append((path, ctrl))
    for key, items in by_key.items():
        free = [e for e in team.robots if e.id not in out and _config_key(e.robot.source) == key]
        if len(free) < len(items):
            raise InputError("no robot of the team is left with this controller's robot configuration "
                             "(give ID=path to assign it explicitly)", items[len(free)][0])

        def cost(entry, ctrl):
            state = np.asarray(poses[entry.id], float)[: ctrl.grid.ndim]
            idx = ctrl.grid.cell_of(state)
            if not ctrl.grid.contains(idx)[0] or ctrl.value[tuple(idx[0])] < 0:
                return 10 ** 9
            return int(ctrl.value[tuple(idx[0])])

        if len(free) <= 7:
            best = min(itertools.permutations(free, len(items)),
                       key=lambda robots: sum(cost(e, c) for e, (_, c) in zip(robots, items)))
        else:
            best, left = [], list(free)
            for _, c in items:
                pick = min(left, key=lambda e: cost(e, c))
                best.append(pick)
                left.remove(pick)
        for entry, (_, ctrl) in zip(best, items):
            out[entry.id] = ctrl
    missing = [rid for rid in team.ids if rid not in out]
    if missing:
        raise InputError(f"no controller for robot(s) {missing}; give one per robot (ID=path or ctrl/<id>.npz)")
    for rid, ctrl in out.items():
        if _config_key(ctrl.robot.source) != _config_key(team.entry(rid).robot.source):
            raise InputError(f"controller for {rid} was made for a different robot configuration "
                             f"({ctrl.robot.model.name}, radius {ctrl.robot.radius})", ctrl.source or None)
    return {rid: out[rid] for rid in team.ids}


def _candidates(rid, ctrl: RobotController, targets: dict | None) -> list:
    """The robot's target options, best first: its given controller, then the other ranked targets."""
    options = [{"rank": None, "T": tuple(ctrl.target), "ctrl": ctrl}]
    if not targets:
        return options
    for entry in sorted((targets.get("robots") or {}).get(rid, []), key=lambda e: int(e.get("rank", 0))):
        try:
            (x0, y0), (x1, y1) = entry["T"]
        except (KeyError, TypeError, ValueError):
            raise InputError(f"target rank {entry.get('rank')} of {rid} has no valid T box", None, "T") from None
        box = (float(x0), float(x1), float(y0), float(y1))
        if np.allclose(box, ctrl.target, atol=1e-9):
            options[0]["rank"] = int(entry.get("rank", 0))
            continue
        options.append({"rank": int(entry.get("rank", 0)), "T": box, "ctrl": None})
    return options


def _combinations(counts, limit: int):
    """Index tuples over ``counts`` options, smallest rank sum first (then smallest largest change), at most
    ``limit`` of them; generated lazily, so many robots with many targets cost nothing."""

    start = tuple(0 for _ in counts)
    heap, seen, out = [(0, 0, start)], {start}, []
    while heap and len(out) < limit:
        _, _, combo = heapq.heappop(heap)
        out.append(combo)
        for q in range(len(counts)):
            if combo[q] + 1 < counts[q]:
                nxt = combo[:q] + (combo[q] + 1,) + combo[q + 1:]
                if nxt not in seen:
                    seen.add(nxt)
                    heapq.heappush(heap, (sum(nxt), max(nxt), nxt))
    return out


# The move sets the composition tries, in order, for every target combination: progress only (fast robots,
# small futures, often enough); then waiting too, so robots can yield at crossings; then more moves of each
# kind per cell. Measured on the benchmark's crossings (bench/bench_compose.py): progress alone solves the
# crossings on arena_blocks with fewer joint states and shorter runs, an X crossing in an open room needs
# waiting, one in a 1.2 m high room needs the wider move set.
MOVE_LEVELS = ({"wait": False, "max_progress": 3, "max_wait": 0},
               {"wait": True, "max_progress": 3, "max_wait": 2},
               {"wait": True, "max_progress": 8, "max_wait": 6})


def compose(controllers: dict, team, poses: dict, occ_map=None, targets: dict | None = None,
            max_combinations: int = 8, intersample: bool = True, wait: bool = True, strategy: str = "auto",
            max_states: int = 1_000_000, levels=None, log=None) -> Composition:
    """The joint controller of a team from per-robot controllers and current poses (paper III-C, III-D).

    ``controllers``: ``{id: RobotController}`` for the team's current targets (``match_controllers``);
    ``poses``: ``{id: (3,) pose}``; ``team`` gives ``d_ij`` and ``gamma``. ``occ_map`` is used for the
    transition checks and to synthesize controllers for other targets; ``targets`` (the ``targets.json``
    document) lists them. For every target combination, best ranks first (fewest changed robots first, at
    most ``max_combinations`` in all), the move sets of ``levels`` (default ``MOVE_LEVELS``; without
    ``wait`` only those without waiting) are tried in turn, each with ``max_states`` explored joint states per
    group. Raises ``SymexpFailure`` if nothing works.

    Soundness, in the paper's terms: the joint controller is the reach controller C_B of the composed
    controlled system restricted by the corrected safety controller C_S. Each robot's moves are inputs of its
    abstraction (Definition 3.3), so ``Sigma_i <=_{Q_i} Sigma_hat_i`` makes every concrete successor lie in a
    successor cell and every position between samples in the hull; the joint moves satisfy the corrected
    Definition 3.10 for every pair of a group, so by Lemma 3.8 with the margin (eta_i + eta_j)/2 every pair
    is separated at every sample, and by the hull test between samples; robots of different groups, and the
    components a group splits into, are separated by their future masks, which cover everything they can do;
    joint values strictly decrease along every transition (a ranking function), so the joint target is
    reached in at most the value's number of steps (Theorem 3.13).
    """
    say = log or (lambda message: None)
    ids = list(team.ids)
    inexact = [e.id for e in team.robots if e.robot.localization.any()]
    if inexact:
        raise InputError(f"the paper's composition assumes exact poses; robot(s) {inexact} have a localization "
                         "error bound (use --coordination reservations)", team.path, "localization")
    if levels is None:
        levels = [lv for lv in MOVE_LEVELS if wait or not lv["wait"]]
        if not wait:
            levels = levels + [{"wait": False, "max_progress": 8, "max_wait": 0}]
    digests = {c.map_digest for c in controllers.values()}
    if len(digests) > 1:
        raise InputError("the controllers were made for different maps (map digests differ)")
    digest = digests.pop()
    if occ_map is not None and occ_map.digest != digest:
        raise InputError(f"the controllers were made for map {digest[:12]}, the map given is {occ_map.digest[:12]}")
    if targets and targets.get("map_digest") not in (None, digest):
        raise InputError("targets.json was made for another map (map_digest differs)", None, "map_digest")
    d = np.array([[0.0 if a == b else float(team.d_ij(a, b)) for b in ids] for a in ids])
    options = {rid: _candidates(rid, controllers[rid], targets) for rid in ids}
    if any(len(o) > 1 for o in options.values()) and occ_map is None:
        raise InputError("trying other targets needs the map (--map) to synthesize their controllers")
    plans_cache: dict = {}
    attempts = []
    t0 = time.perf_counter()

    def plan_for(rid, i, level):
        key = (rid, i, tuple(sorted(level.items())))
        if key not in plans_cache:
            opt = options[rid][i]
            if opt["ctrl"] is None:
                base = controllers[rid]
                say(f"compose: synthesizing {rid}'s controller for target rank {opt['rank']} {opt['T']}")
                ctrl = synthesize(occ_map, base.robot, opt["T"], intersample=base.intersample, method=base.method)
                opt["ctrl"] = RobotController.from_synthesis(ctrl, source=f"rank {opt['rank']}")
            try:
                plans_cache[key] = prepare_robot(rid, opt["ctrl"], np.asarray(poses[rid], dtype=float), occ_map,
                                                 **level)
            except SymexpFailure as exc:
                plans_cache[key] = exc
        return plans_cache[key]

    for combo in _combinations([len(options[rid]) for rid in ids], max(1, int(max_combinations))):
        ranks = {rid: options[rid][i]["rank"] for rid, i in zip(ids, combo)}
        for level in levels:
            plans = [plan_for(rid, i, level) for rid, i in zip(ids, combo)]
            bad = [p for p in plans if isinstance(p, SymexpFailure)]
            if bad:
                attempts.append({"ranks": ranks, "moves": level, "result": str(bad[0])})
                say(f"compose: targets {ranks}: {bad[0]}")
                break  # the robot cannot start from its pose: no move set helps
            try:
                comp = compose_plans(plans, d, team.gamma, intersample, max_states, digest, level["wait"], strategy)
            except SymexpFailure as exc:
                attempts.append({"ranks": ranks, "moves": level, "result": str(exc)})
                say(f"compose: targets {ranks}, moves {level}: {exc}")
                continue
            attempts.append({"ranks": ranks, "moves": level, "result": "ok"})
            comp.stats.update({"ranks": ranks, "moves": level, "attempts": attempts, "gamma": float(team.gamma),
                               "compose_s": round(time.perf_counter() - t0, 4),
                               "peak_rss_mb": round(peak_rss_mb(), 1)})
            return comp
    tried = len({json.dumps(a["ranks"], sort_keys=True) for a in attempts})
    reasons = "; ".join(f"{a['ranks']} {'with' if a['moves']['wait'] else 'without'} waiting: {a['result']}"
                        for a in attempts)
    raise SymexpFailure(f"no joint controller for any of {tried} target combination(s) tried: {reasons}")
