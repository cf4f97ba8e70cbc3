"""Coordination of a team by prioritized planning against time-indexed reservations (``tubes``, ``game``):
the default of ``symexp compose`` and of the symbolic planner (``--coordination reservations``); the paper's
distance-function composition stays available as ``--coordination paper`` (``composition.compose``).

``plan_robot`` plans one robot against the plans of others; ``plan_team`` plans a set of robots in turn,
trying priority orders (robots with headings first, then longer trips first, then every other order for up
to four robots) within a wall-time budget. Both only ever add a robot whose plan keeps ``d_ij`` from every
plan made before it, so any set of plans they return is pairwise separated (module docstring of
``tubes``).
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from ..errors import InputError, SymexpFailure
from ..fileio import read_npz
from ..formats.controller_file import value_at
from ..formats.plan_file import FORMAT, JointPlans
from ..maps.raster import summed_area_table
from ..robots.robot import first_step_inputs, robot_config_from_dict
from ..symbolic.abstraction import localization_of, obstacle_cells, target_mask
from ..symbolic.controller_cache import synthesize_with
from ..symbolic.grid import Grid
from ..symbolic.synthesis import ReachController
from .compaction import compact_policy
from .game import GameSetup, forbidden_cells, funnel, funnel_clear, paint_reservations, solve, stencil_slots
from .tubes import PARK, Plan, forward, make_plan, stencils_for

MODES = ("delay", "full")


def plan_robot(pid: str, base: ReachController, state, occ_map, reserved, first_speed: float | None = None,
               deadline: float | None = None, modes=MODES, step0=(), cache=None):
    """Plan robot ``pid`` from ``state`` to its controller's target against ``reserved`` (a list of
    ``(plan, d_ij)``, every plan re-based to step 0). Returns ``(plan or None, info)``.

    ``base`` is the robot's reach controller on its grid (a window); where other robots park for ever its
    static game is re-solved with their cells as extra obstacles. ``first_speed`` restricts the first step's
    speed components (the safety window of the target the robot stands in was computed for those inputs).
    ``step0``: ``(box, d)`` pairs the robot's first step must keep away from (robots still to be planned,
    standing where they are: they may only wait during that step, so they must not be crowded then).
    ``cache``: a ``symbolic.controller_cache.ControllerCache`` for those re-solves (only exact reuse: the same
    obstacle and parked cells).
    """
    t0 = time.perf_counter()
    robot, grid = base.robot, base.grid
    nk = grid.shape3[2]
    inputs = np.asarray(base.inputs, dtype=float)
    first_ok = first_step_inputs(robot, inputs, first_speed)
    forb, forb_inf, K = forbidden_cells(grid, reserved)
    if K == 0 and (first_ok is not None or step0):
        forb, K = forb_inf[None].copy(), 1
    for box, d in step0:
        paint_reservations(forb, 0, np.asarray(box, dtype=float).reshape(1, 4), grid, d)
    obstacles = obstacle_cells(occ_map, grid, robot.radius)
    stencils = stencils_for(robot, grid, inputs, base.intersample, base.method)
    slots = stencil_slots(stencils, nk)
    e = localization_of(robot, grid)
    setup = GameSetup(grid=grid, obstacles=obstacles, stencils=stencils, slots=slots,
                      first_slots=stencil_slots(stencils, nk, first_ok) if first_ok is not None else slots,
                      target_cells=target_mask(grid, base.target, obstacles, e=e).reshape(-1), localization=e)
    vinf = base.value.reshape(-1).astype(np.int64)
    best = base.best_input.reshape(-1).astype(np.int64)
    info = {"robot": pid, "reserved": len(reserved), "horizon_others": int(K), "resynthesized": False}
    probe = Plan(pid, robot, grid, base.target, inputs, base.intersample, base.method, base.map_digest,
                 np.asarray(state, float), *(np.zeros(0, t) for t in (np.int32, np.int64, np.int32, np.int32)),
                 np.zeros((0, 4)))
    start_cell = probe.flat_cell(state)
    if start_cell < 0:
        info.update(result="start outside the controller's grid")
        return None, info
    sat = summed_area_table(obstacles | forb_inf)

    def compact(pair):
        """The pair with a contracting policy (``compact_policy``), if its funnel stays clear of the robots
        parked for ever; else ``pair`` itself, whose funnel the caller made clear (a cell the compacted loop
        reaches may have no admissible move and keep ``pair``'s input, which only ``pair``'s own funnel was
        checked for)."""
        seeds = funnel(setup, pair[0], pair[1], start_cell)
        out = (pair[0], compact_policy(setup, pair, seeds, sat))
        if forb_inf.any() and not funnel_clear(setup, funnel(setup, out[0], out[1], start_cell), out[0], out[1],
                                               forb_inf):
            return pair
        return out

    def resolve():
        """The reach controller re-solved with the robots parked for ever as obstacles."""
        return synthesize_with(cache, occ_map, robot, base.target, grid, intersample=base.intersample,
                               method=base.method, inputs=inputs, extra_obstacles=forb_inf)

    rows, mode = None, None
    if K == 0 and forb_inf.any() and not (vinf[start_cell] >= 0 and funnel_clear(
            setup, funnel(setup, vinf, best, start_cell), vinf, best, forb_inf)):
        # robots parked for ever are obstacles: the reach controller must be re-solved around them
        ctrl = resolve()
        vinf = ctrl.value.reshape(-1).astype(np.int64)
        best = ctrl.best_input.reshape(-1).astype(np.int64)
        info["resynthesized"] = True
    if K == 0:
        if vinf[start_cell] >= 0:
            vinf, best = compact((vinf, best))

            def policy(k, cur):
                v = vinf[cur]
                return v, np.where(v > 0, best[cur], PARK)
            rows, mode = forward(grid, stencils, start_cell, policy), "static"
    else:
        tries = []
        if forb_inf.any() and vinf[start_cell] >= 0 and funnel_clear(setup, funnel(setup, vinf, best, start_cell),
                                                                     vinf, best, forb_inf):
            tries.append(("delay", compact((vinf, best))))  # the controller already avoids the parked robots
        static = None
        for m in modes:
            tries.append((m, None))
        for m, pair in tries:
            if pair is None:
                if static is None:
                    if forb_inf.any():
                        ctrl = resolve()
                        static = (ctrl.value.reshape(-1).astype(np.int64), ctrl.best_input.reshape(-1).astype(np.int64))
                        info["resynthesized"] = True
                    else:
                        static = (vinf, best)
                    static = compact(static)
                pair = static
            rows = solve(setup, pair, start_cell, forb, forb_inf, K, m, deadline=deadline)
            if rows is not None:
                mode = m
                break
            if deadline is not None and time.monotonic() > deadline:
                info["timed_out"] = True
                break
    info["plan_s"] = round(time.perf_counter() - t0, 4)
    if rows is None:
        info.update(result="no plan", static_start_value=int(vinf[start_cell]))
        return None, info
    plan = make_plan(pid, robot, grid, base.target, inputs, base.intersample, base.method, base.map_digest, state,
                      stencils, rows, mode, first_speed, {})
    info.update(result="ok", mode=mode, horizon=plan.horizon, rows=int(len(plan.k)),
                start_value=int(plan.value[0]))
    plan.stats = dict(info)
    return plan, info


def candidate_orders(bases: dict, poses: dict, ids: list[str], limit: int = 24) -> list[list[str]]:
    """Priority orders to try: robots with a heading first (their full game is the costly one), longer trips
    first; then every other permutation (up to four robots) or every rotation."""
    def start_value(rid):
        b = value_at(bases[rid].grid, bases[rid].value, poses[rid])
        return b if b >= 0 else 10 ** 9

    first = sorted(ids, key=lambda r: (-(bases[r].grid.ndim > 2), -start_value(r), ids.index(r)))
    out = [first]
    others = itertools.permutations(first) if len(ids) <= 4 else ([first[i:] + first[:i] for i in range(len(ids))])
    for seq in others:
        seq = list(seq)
        if seq not in out:
            out.append(seq)
        if len(out) >= limit:
            break
    return out


def cell_box(grid: Grid, state, e=None) -> tuple:
    """``(xmin, xmax, ymin, ymax)`` of the grid cell holding a concrete state, grown by the localization error
    ``e`` (positions) when given: where a robot whose estimate that is may truly be."""
    idx = grid.cell_of(np.asarray(state, dtype=float)[: grid.ndim])
    lo, hi = grid.cell_box(idx)
    ex, ey = (0.0, 0.0) if e is None else (float(e[0]), float(e[1]))
    return (float(lo[0, 0]) - ex, float(hi[0, 0]) + ex, float(lo[0, 1]) - ey, float(hi[0, 1]) + ey)


def plan_team(bases: dict, team, poses: dict, occ_map, reserved: dict | None = None, order=None,
              max_wall: float | None = None, first_speed: dict | None = None, log=None):
    """Plan the robots of ``bases`` (``{id: ReachController}``) against the plans ``reserved``
    (``{id: Plan}``, re-based to step 0) and each other. Returns ``(plans, stats)`` with ``plans`` in the
    planning order; raises ``SymexpFailure`` when no order gives every robot a plan within ``max_wall``.
    """
    say = log or (lambda message: None)
    reserved = dict(reserved or {})
    first_speed = first_speed or {}
    ids = [rid for rid in team.ids if rid in bases]
    deadline = None if max_wall is None else time.monotonic() + float(max_wall)
    orders = [list(order)] if order else candidate_orders(bases, poses, ids)
    attempts = []
    for seq in orders:
        made: dict = {}
        failed = None
        for q, rid in enumerate(seq):
            against = [(p, team.d_ij(rid, other)) for other, p in {**reserved, **made}.items()]
            later = [(cell_box(bases[o].grid, poses[o], bases[o].robot.localization_error), team.d_ij(rid, o))
                     for o in seq[q + 1:]]
            say(f"compose: planning {rid} against {len(against)} reservation(s) (order {'>'.join(seq)})")
            plan, info = plan_robot(rid, bases[rid], poses[rid], occ_map, against, first_speed.get(rid),
                                    deadline=deadline, step0=later)
            if plan is None:
                failed = (rid, info)
                break
            made[rid] = plan
        attempts.append({"order": seq, "result": "ok" if failed is None else f"{failed[0]}: {failed[1]['result']}"})
        if failed is None:
            stats = {"order": seq, "attempts": attempts,
                     "robots": {rid: made[rid].stats for rid in seq}}
            return made, stats
        if deadline is not None and time.monotonic() > deadline:
            raise SymexpFailure(f"no joint strategy within the wall-time budget of {max_wall:g} s "
                                f"(tried {len(attempts)} order(s): {attempts[-1]['result']})")
    raise SymexpFailure("no joint strategy in any priority order: "
                        + "; ".join(f"{'>'.join(a['order'])}: {a['result']}" for a in attempts[:6]))


def plan_from_table(table, rid: str, map_digest: str) -> Plan:
    """A ``formats.plan_file.PlanTable`` (a robot's rows of a joint file) as a ``reservations.tubes.Plan``."""

    robot = robot_config_from_dict(table.model)
    grid = Grid(lower=table.lower, eta=table.eta, shape=table.shape, periodic=table.periodic)
    return Plan(id=rid, robot=robot, grid=grid, target=table.target, inputs=table.inputs,
                intersample=table.intersample, method=table.reach, map_digest=map_digest, start=table.start,
                k=table.k, cell=table.cell, value=table.value, action=table.action, hull=table.hull,
                mode=table.mode, first_speed=table.first_speed)


def reserved_from_file(path) -> dict:
    """``{id: Plan}`` of a ``symexp-joint/2`` file (the reservations a decision was planned against)."""

    data = read_npz(path)
    if str(data.get("format", "")) != FORMAT:
        raise InputError(f"not a reservation joint controller (format {str(data.get('format'))!r})", path)
    try:
        jp = JointPlans(data)
    except (KeyError, ValueError) as exc:
        raise InputError(f"joint controller file is missing or has a bad field: {exc}", path) from None
    return {rid: plan_from_table(t, rid, jp.map_digest) for rid, t in zip(jp.ids, jp.tables)}
