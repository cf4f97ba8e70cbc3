"""One robot's part of the composition: its allowed moves, goal set, universe and own reach game (paper
section III-C, the per-robot controllers ``C_i`` restricted for the joint game; DESIGN section 3).

From the robot's current cell, ``prepare_robot`` computes its *universe*, the cells reachable under its
allowed moves, which are

* **progress** moves, from the permissive controller ``C_i(x) = {u : every successor has a smaller
  value}`` (recomputed from the per-robot ``value`` and the model via the stencils of ``symbolic.abstraction``; only
  non-dominated stencils, which is exact, and the first few per cell, fastest first, which is a restriction),
* **goal** moves in the robot's goal set ``G_i``: ``G_i`` is the controlled-invariant subset ``H_i`` of its
  target (a greatest fixed point: cells with an input whose successors all stay in ``H_i``) and the goal
  moves keep it there ("hold"). Where ``H_i`` is empty, ``G_i`` is the whole target and the robot
  **parks** there with its zero input, assumed to keep a stopped robot still (the disturbance bound models
  the error of driving, not drift at rest). This is the one modelling assumption beyond the paper, recorded
  in the file (``goal_kind``) and checked by ``verify.joint``. It is needed for the paper's R1: the
  unicycle at eta 0.1 with its disturbance cannot stay inside any target box in the abstraction (every
  step spreads its cell by a neighbour across its heading, which it can only correct by turning),
* **wait** moves (when asked): inputs whose successors all have a value that does not increase and lie
  within one cell of where progress alone would take the robot, so it can yield at a crossing.

Cells are flat indices in C order over ``grid.shape3`` (``(i * ny + j) * nk + k``; see ``grid``). The kernels
read the abstraction as ``symbolic.transitions.Transitions`` (one row per pruned stencil, a *slot*), the same rule as
``symbolic.synthesis``: successor box in the grid, checked box obstacle-free.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..errors import SymexpFailure
from ..symbolic.abstraction import obstacle_cells, successor_stencils
from ..symbolic.controller_files import controller_from_file
from ..symbolic.grid import Grid
from ..symbolic.transitions import (
    Transitions,
    cell_ijk,
    expand_successors,
    hull_offsets,
    pruned_transitions,
    successor_buffer,
    successors,
    transition_range,
)

KIND_PROGRESS, KIND_WAIT, KIND_GOAL, KIND_PARK = 0, 1, 2, 3


@nb.njit(cache=True, inline="always")
def push_unseen(seen, stack, top, c):
    """Depth- or breadth-first search bookkeeping: mark cell ``c`` and push it on ``stack[top]`` unless it was
    seen; returns the new top."""
    if not seen[c]:
        seen[c] = True
        stack[top] = c
        top += 1
    return top


@dataclass
class RobotController:
    """A per-robot reach controller in the form composition needs (from a file or from ``symbolic.synthesis``).

    ``value``: int32 over ``grid.shape`` (-1 outside the winning domain, 0 in the target, k = worst-case
    steps). ``target``: ``(xmin, xmax, ymin, ymax)``. ``intersample``/``method``: how its abstraction was built.
    """

    robot: object
    grid: Grid
    value: np.ndarray
    inputs: np.ndarray
    target: tuple
    intersample: bool
    method: str
    map_digest: str
    source: str = ""

    @staticmethod
    def from_file(path) -> "RobotController":
        """Load a ``symexp synth`` controller file; bad files are ``InputError`` naming the file."""

        return RobotController.from_synthesis(controller_from_file(path), source=str(path))

    @staticmethod
    def from_synthesis(ctrl, source: str = "") -> "RobotController":
        return RobotController(robot=ctrl.robot, grid=ctrl.grid, value=ctrl.value, inputs=ctrl.inputs,
                               target=tuple(ctrl.target), intersample=ctrl.intersample, method=ctrl.method,
                               map_digest=ctrl.map_digest, source=source)


@dataclass
class RobotPlan:
    """One robot's part of the composition: its universe, allowed moves, goal set and future masks.

    Local cell ``l`` is the universe cell of flat grid index ``cells[l]`` (sorted ascending). Moves are CSR:
    the moves of cell ``l`` are ``mv_ptr[l]:mv_ptr[l+1]``, best first; move ``m`` applies input
    ``m_input[m]`` (row of ``inputs``), is of kind ``m_kind[m]`` (progress, wait, goal, park), its successors
    are the local cells ``m_succ[m_sp[m]:m_sp[m+1]]``, ``m_hull[m]`` is the closed box ``(x0, x1, y0, y1)``
    (metres) that the robot sweeps during the move (``m_hull_ij`` the same in cell indices),
    ``m_crange[m]`` the box of its successor cells' centres.
    ``phi`` is the potential (value, offset so that moves inside the target towards the hold set count as
    progress), ``single_value``/``single_move`` the robot's own reach game to its goal set on its universe.
    """

    id: str
    ctrl: RobotController
    state: np.ndarray
    goal_kind: str
    park_input: int
    cells: np.ndarray
    phi: np.ndarray
    goal: np.ndarray
    centers: np.ndarray
    cell_ij: np.ndarray
    mv_ptr: np.ndarray
    m_kind: np.ndarray
    m_input: np.ndarray
    m_hull: np.ndarray
    m_hull_ij: np.ndarray
    m_crange: np.ndarray
    m_sp: np.ndarray
    m_succ: np.ndarray
    single_value: np.ndarray
    single_move: np.ndarray
    start_local: int
    hold_cells: int
    stats: dict = field(default_factory=dict)
    masks: np.ndarray | None = None

    @property
    def size(self) -> int:
        return int(len(self.cells))

    @property
    def grid(self) -> Grid:
        return self.ctrl.grid

    @property
    def robot(self):
        return self.ctrl.robot


@nb.njit(cache=True)
def _hold_set(tr, cand):
    """Greatest fixed point inside ``cand`` (flat bool): cells with a slot whose successors all stay inside."""
    inside = cand.astype(np.int32)
    lo_hi = np.zeros(2, dtype=np.int64)
    changed = True
    while changed:
        changed = False
        for c in range(inside.shape[0]):
            if inside[c] == 0:
                continue
            i, j, k = cell_ijk(c, tr.ny, tr.nk)
            keep = False
            for s in range(tr.k_ptr[k], tr.k_ptr[k + 1]):
                if transition_range(tr, i, j, k, s, inside, lo_hi) > 0 and lo_hi[0] == 1:
                    keep = True
                    break
            if not keep:
                inside[c] = 0
                changed = True
    return inside > 0


@nb.njit(cache=True)
def _inner_potential(tr, target, hold):
    """Steps to the hold set inside the target (flat int32; -1 where it cannot be reached staying inside)."""
    n = target.shape[0]
    w = np.full(n, -1, dtype=np.int32)
    # successors must stay in the target with a known, smaller w: ``rank`` is w where known, huge elsewhere
    rank = np.full(n, 1 << 30, dtype=np.int32)
    for c in range(n):
        if hold[c]:
            w[c] = 0
            rank[c] = 0
    lo_hi = np.zeros(2, dtype=np.int64)
    newly = np.empty(n, dtype=np.int64)
    level = 0
    changed = True
    while changed:
        changed = False
        level += 1
        count = 0
        for c in range(n):
            if not target[c] or w[c] >= 0:
                continue
            i, j, k = cell_ijk(c, tr.ny, tr.nk)
            for s in range(tr.k_ptr[k], tr.k_ptr[k + 1]):
                if transition_range(tr, i, j, k, s, rank, lo_hi) > 0 and lo_hi[1] < level:
                    newly[count] = c
                    count += 1
                    break
        for q in range(count):
            w[newly[q]] = level
            rank[newly[q]] = level
            changed = True
    return w


@nb.njit(cache=True)
def _universe(tr, start, phi, goal_moves, wait_within):
    """Cells reachable from ``start`` under progress moves (all successors have a smaller, defined ``phi``),
    with ``goal_moves`` hold moves (``phi == 0``, all successors at ``phi == 0``), and wait moves (``phi``
    does not increase) whose successors all lie in ``wait_within`` (flat bool; all False: no waiting).
    Returns a flat bool mask."""
    seen = np.zeros(phi.shape[0], dtype=np.bool_)
    stack = np.empty(phi.shape[0], dtype=np.int64)
    buf = successor_buffer(tr)
    lo_hi = np.zeros(2, dtype=np.int64)
    top = push_unseen(seen, stack, 0, start)
    while top > 0:
        top -= 1
        c = stack[top]
        i, j, k = cell_ijk(c, tr.ny, tr.nk)
        p = phi[c]
        for s in range(tr.k_ptr[k], tr.k_ptr[k + 1]):
            count = transition_range(tr, i, j, k, s, phi, lo_hi)
            if count == 0 or lo_hi[0] < 0:
                continue
            if not (lo_hi[1] < p or (goal_moves and p == 0 and lo_hi[1] == 0)):
                if p == 0 or lo_hi[1] > p:
                    continue
                successors(tr, i, j, k, s, buf)
                inside = True
                for q in range(count):
                    if not wait_within[buf[q]]:
                        inside = False
                if not inside:
                    continue
            successors(tr, i, j, k, s, buf)
            for q in range(count):
                top = push_unseen(seen, stack, top, buf[q])
    return seen


@nb.njit(cache=True)
def _collect_moves(tr, cells, local_of, phi, wait, park_input):
    """The allowed moves of every universe cell, classified (see ``RobotPlan``): per move its cell, kind,
    slot (-1: park), largest successor potential and successor count."""
    n = cells.shape[0]
    lo_hi = np.zeros(2, dtype=np.int64)
    local_hi = np.zeros(2, dtype=np.int64)
    cap = n * 8 + 16
    m_cell = np.empty(cap, dtype=np.int64)
    m_kind = np.empty(cap, dtype=np.int8)
    m_slot = np.empty(cap, dtype=np.int64)
    m_smax = np.empty(cap, dtype=np.int64)
    m_cnt = np.empty(cap, dtype=np.int64)
    nm = 0
    for l in range(n):
        c = cells[l]
        i, j, k = cell_ijk(c, tr.ny, tr.nk)
        p = phi[c]
        for s in range(tr.k_ptr[k], tr.k_ptr[k + 1] + 1):
            if s == tr.k_ptr[k + 1]:  # after the slots: the park move, in the goal set of a parker
                if park_input < 0 or p != 0:
                    continue
                kind, slot, smax, count = KIND_PARK, -1, 0, 1
            else:
                count = transition_range(tr, i, j, k, s, phi, lo_hi)
                if count == 0 or lo_hi[0] < 0:
                    continue
                kind = -1
                if lo_hi[1] < p:
                    kind = KIND_PROGRESS
                elif p == 0:
                    # in the goal set: holders hold (successors stay in it); parkers only park
                    if park_input < 0 and lo_hi[1] == 0:
                        kind = KIND_GOAL
                elif wait and lo_hi[1] <= p:
                    transition_range(tr, i, j, k, s, local_of, local_hi)
                    if local_hi[0] >= 0:
                        kind = KIND_WAIT
                if kind < 0:
                    continue
                slot, smax = s, lo_hi[1]
            if nm == cap:
                cap *= 2
                m_cell = np.concatenate((m_cell, np.empty(cap - nm, dtype=np.int64)))
                m_kind = np.concatenate((m_kind, np.empty(cap - nm, dtype=np.int8)))
                m_slot = np.concatenate((m_slot, np.empty(cap - nm, dtype=np.int64)))
                m_smax = np.concatenate((m_smax, np.empty(cap - nm, dtype=np.int64)))
                m_cnt = np.concatenate((m_cnt, np.empty(cap - nm, dtype=np.int64)))
            m_cell[nm] = l
            m_kind[nm] = kind
            m_slot[nm] = slot
            m_smax[nm] = smax
            m_cnt[nm] = count
            nm += 1
    return m_cell[:nm].copy(), m_kind[:nm].copy(), m_slot[:nm].copy(), m_smax[:nm].copy(), m_cnt[:nm].copy()


@nb.njit(cache=True)
def _single_game(order, goal, mv_ptr, m_kind, m_sp, m_succ):
    """The robot's own reach game to its goal set on its universe (cells in increasing potential).

    Progress moves strictly decrease the potential, so one pass in that order is the fixed point.
    Returns ``(value, move)``: value 0 in the goal (move: its first goal or park move), -1 if losing.
    """
    n = goal.shape[0]
    value = np.full(n, -1, dtype=np.int32)
    move = np.full(n, -1, dtype=np.int64)
    for q in range(n):
        l = order[q]
        if goal[l]:
            for m in range(mv_ptr[l], mv_ptr[l + 1]):
                if m_kind[m] >= KIND_GOAL:
                    value[l] = 0
                    move[l] = m
                    break
            continue
        best = -1
        for m in range(mv_ptr[l], mv_ptr[l + 1]):
            if m_kind[m] != KIND_PROGRESS:
                continue
            worst = -1
            ok = True
            for t in range(m_sp[m], m_sp[m + 1]):
                v = value[m_succ[t]]
                if v < 0:
                    ok = False
                    break
                if v > worst:
                    worst = v
            if ok and (best < 0 or worst + 1 < best):
                best = worst + 1
                move[l] = m
        value[l] = best
    return value, move


@nb.njit(cache=True)
def _closure(start, mv_ptr, m_sp, m_succ):
    """Local cells reachable from ``start`` under the moves of the CSR."""
    n = mv_ptr.shape[0] - 1
    seen = np.zeros(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    top = push_unseen(seen, stack, 0, start)
    while top > 0:
        top -= 1
        l = stack[top]
        for m in range(mv_ptr[l], mv_ptr[l + 1]):
            for t in range(m_sp[m], m_sp[m + 1]):
                top = push_unseen(seen, stack, top, m_succ[t])
    return seen


def _zero_input(inputs: np.ndarray) -> int:
    hits = np.nonzero(np.all(np.abs(inputs) < 1e-12, axis=1))[0]
    return int(hits[0]) if len(hits) else -1


def _dilate_cells(mask: np.ndarray, r_xy: int, r_k: int, periodic_k: bool) -> np.ndarray:
    """Chebyshev dilation of a cell mask ``(nx, ny, nk)`` by ``r_xy`` position cells and ``r_k`` headings."""
    out = mask.copy()
    for axis, r in ((0, r_xy), (1, r_xy), (2, r_k)):
        src = out.copy()
        for s in range(1, r + 1):
            if axis == 2 and periodic_k:
                out |= np.roll(src, s, axis=2) | np.roll(src, -s, axis=2)
                continue
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(s, None), slice(None, -s)
            out[tuple(lo)] |= src[tuple(hi)]
            out[tuple(hi)] |= src[tuple(lo)]
    return out


# ------------------------------------------------------------------------------ prepare_robot, step by step
def _start_cell(robot_id: str, ctrl: RobotController, state) -> tuple[np.ndarray, int]:
    """The robot's state (cut to the grid's dimensions) and its flat cell, which must be winning."""
    grid = ctrl.grid
    nx, ny, nk = grid.shape3
    state = np.asarray(state, dtype=float)[: grid.ndim]
    idx = grid.cell_of(state)
    if not grid.contains(idx)[0]:
        raise SymexpFailure(f"robot {robot_id}: state {state.round(3).tolist()} is outside its controller's grid")
    k = int(idx[0, 2]) if grid.ndim > 2 else 0
    start = (int(idx[0, 0]) * ny + int(idx[0, 1])) * nk + k
    if np.asarray(ctrl.value).ravel()[start] < 0:
        raise SymexpFailure(f"robot {robot_id}: state {state.round(3).tolist()} is outside the winning domain of "
                            f"its controller for target {tuple(round(t, 3) for t in ctrl.target)}")
    return state, start


def _transitions(ctrl: RobotController, occ_map):
    """The robot's pruned abstraction: ``(Transitions, Stencils)``.

    ``occ_map`` gives the obstacles; without it, a position cell counts as free only if some cell above it is
    in the controller's winning domain (which synthesis made obstacle-free)."""
    nx, ny, nk = ctrl.grid.shape3
    if occ_map is not None:
        obstacles = obstacle_cells(occ_map, ctrl.grid, ctrl.robot.radius)
    else:
        obstacles = ~(np.asarray(ctrl.value).reshape(nx, ny, nk) >= 0).any(axis=2)
    return pruned_transitions(ctrl.robot, ctrl.grid, np.asarray(ctrl.inputs, dtype=float), obstacles,
                              ctrl.intersample, ctrl.method)


def _sweep_offsets(ctrl: RobotController, stencils) -> np.ndarray:
    """Per (heading cell, input), int64 ``(nk, nu, 4)``: the cell offsets ``(x0, x1, y0, y1)`` of everything the
    robot sweeps during a step: its cell, the successor box and the model's sweep box (the unicycle's arc
    bulges beyond the hull of the other two when its heading crosses an axis). The stencils of a controller
    made without inter-sample checks hold no sweep box, so it is computed here."""
    if not ctrl.intersample:
        stencils = successor_stencils(ctrl.robot, ctrl.grid, np.asarray(ctrl.inputs, dtype=float), intersample=True,
                                      method=ctrl.method)
    return hull_offsets(stencils)


def _potential(robot_id: str, tr: Transitions, flat_value: np.ndarray, inputs: np.ndarray):
    """The goal set and the potential: ``(goal_kind, park_input, phi, hold)``.

    With a hold set (``goal_kind`` "hold") the potential is the value offset by the steps inside the target
    to the hold set, so those steps count as progress; without one the robot parks with its zero input."""
    target = flat_value == 0
    hold = _hold_set(tr, target)
    if hold.any():
        w = _inner_potential(tr, target, hold)
        offset = int(w.max(initial=0))
        phi = np.where(flat_value > 0, flat_value + offset, np.where(target, w, -1)).astype(np.int32)
        return "hold", -1, phi, hold
    park_input = _zero_input(inputs)
    if park_input < 0:
        raise SymexpFailure(f"robot {robot_id}: no cell of its target is controlled invariant and it has no "
                            f"zero input to park with")
    return "park", park_input, flat_value.astype(np.int32), hold


def _universe_cells(tr: Transitions, shape3, start: int, phi, holds: bool, wait: bool, wait_cells: int):
    """Flat cells reachable under the allowed moves, and how many progress (and hold) moves alone reach."""
    nx, ny, nk = shape3
    seen = _universe(tr, start, phi, holds, np.zeros(phi.shape[0], dtype=np.bool_))
    funnel = int(seen.sum())
    if wait and wait_cells > 0:
        near = _dilate_cells(seen.reshape(nx, ny, nk), wait_cells, 1 if nk > 1 else 0, tr.periodic_k).ravel()
        seen = _universe(tr, start, phi, holds, near & (phi >= 0))
    return np.nonzero(seen)[0].astype(np.int64), funnel


def _cell_centers(grid: Grid, cells: np.ndarray):
    """Position indices ``(n, 2)`` and centres ``(n, 2)`` (metres) of flat cells."""
    nx, ny, nk = grid.shape3
    ci = cells // (nk * ny)
    cj = (cells // nk) % ny
    eta = grid.eta
    return (np.stack([ci, cj], axis=1),
            np.stack([grid.lower[0] + (ci + 0.5) * eta[0], grid.lower[1] + (cj + 0.5) * eta[1]], axis=1))


def _move_order(ctrl, tr, centers, start_local, r_cell, r_kind, r_slot, r_smax, r_cnt, max_progress, max_wait):
    """The moves kept, best first within each cell, as indices into the collected moves.

    Best first: progress, wait, goal, park; progress: fastest, then heading for the target's centre; wait:
    fewest successors, then closest to where the robot is now (so a waiting robot hovers around its start
    instead of drifting). The joint search tries moves in this order. Only the first ``max_progress``
    progress and ``max_wait`` wait moves of each cell are kept."""
    eta = ctrl.grid.eta
    box = tr.succ[np.maximum(r_slot, 0), :4].astype(float)
    box[r_slot < 0] = 0.0
    shift = np.stack([(box[:, 0] + box[:, 1]) / 2 * eta[0], (box[:, 2] + box[:, 3]) / 2 * eta[1]], axis=1)
    aim = np.array([(ctrl.target[0] + ctrl.target[1]) / 2, (ctrl.target[2] + ctrl.target[3]) / 2])
    to_target = np.hypot(*(centers[r_cell] + shift - aim).T)
    spread = np.hypot(*(centers[r_cell] + shift - centers[start_local]).T)
    tie1 = np.where(r_kind == KIND_PROGRESS, r_smax, r_cnt).astype(float)
    tie2 = np.where(r_kind == KIND_PROGRESS, to_target, spread)
    order = np.lexsort((r_cnt, tie2, tie1, r_kind, r_cell))
    first = np.r_[True, (r_cell[order][1:] != r_cell[order][:-1]) | (r_kind[order][1:] != r_kind[order][:-1])]
    start_of_run = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
    rank = np.arange(len(order)) - start_of_run
    limit = np.select([r_kind[order] == KIND_PROGRESS, r_kind[order] == KIND_WAIT], [max_progress, max_wait],
                      default=2 ** 30)
    return order[rank < limit]


def _emit_moves(order, r_cell, r_kind, r_slot, cells, local_of, tr, stencils, sweep, shape3, park_input):
    """CSR arrays of the moves in ``order`` (grouped by cell): ``(mv_ptr, kind, input, box, hull, sp, succ)``,
    with ``box`` the successor box ``(i0, i1, j0, j1)`` of each move and ``hull`` the cells it sweeps
    (``experiments.sweep`` offsets; both its own cell for a park move), and ``succ`` the successor local cells
    (``symbolic.transitions.expand_successors``)."""
    nx, ny, nk = shape3
    m_cell = r_cell[order]
    slot = r_slot[order]
    park = slot < 0
    mv_ptr = np.zeros(len(cells) + 1, dtype=np.int64)
    mv_ptr[1:] = np.cumsum(np.bincount(m_cell, minlength=len(cells)))
    m_input = np.where(park, park_input, tr.input[np.maximum(slot, 0)]).astype(np.int32)
    flat = cells[m_cell]
    i = flat // (nk * ny)
    j = (flat // nk) % ny
    off = tr.succ[np.maximum(slot, 0), :4].copy()
    off[park] = 0
    swept = sweep[flat % nk, np.maximum(m_input, 0)]
    swept[park] = 0
    box = np.stack([i + off[:, 0], i + off[:, 1], j + off[:, 2], j + off[:, 3]], axis=1)
    hull = np.stack([i + swept[:, 0], i + swept[:, 1], j + swept[:, 2], j + swept[:, 3]], axis=1)
    actions = np.where(park, -1, m_input).astype(np.int64)
    sp, succ = expand_successors(flat, actions, stencils.succ.astype(np.int64), shape3, tr.periodic_k)
    return mv_ptr, r_kind[order].astype(np.int8), m_input, box, hull, sp, local_of[succ].astype(np.int32)


def _move_geometry(grid: Grid, m_box, m_hull_ij):
    """Per move, in metres: the closed box it sweeps (from its hull cells) and the box of its successor cells'
    centres."""
    eta, lower = grid.eta, grid.lower
    hull = np.stack([lower[0] + m_hull_ij[:, 0] * eta[0], lower[0] + (m_hull_ij[:, 1] + 1) * eta[0],
                     lower[1] + m_hull_ij[:, 2] * eta[1], lower[1] + (m_hull_ij[:, 3] + 1) * eta[1]], axis=1)
    crange = np.stack([lower[0] + (m_box[:, 0] + 0.5) * eta[0], lower[0] + (m_box[:, 1] + 0.5) * eta[0],
                       lower[1] + (m_box[:, 2] + 0.5) * eta[1], lower[1] + (m_box[:, 3] + 0.5) * eta[1]], axis=1)
    return hull, crange


def prepare_robot(robot_id: str, ctrl: RobotController, state, occ_map=None, wait: bool = True,
                  wait_cells: int = 1, max_progress: int = 2 ** 30, max_wait: int = 2 ** 30) -> RobotPlan:
    """Universe, allowed moves, goal set and own reach game of one robot from its current ``state``.

    ``occ_map`` gives the obstacles for the transition checks; without it, a position cell counts as free only
    if some cell above it is in the controller's winning domain (which synthesis made obstacle-free).
    ``wait``: also allow wait moves, whose successors must lie within ``wait_cells`` position cells (and one
    heading cell) of the cells the robot reaches by progress alone, so waiting never takes a robot far from
    where it would go anyway. ``max_progress``/``max_wait`` keep only the first moves of each kind per cell
    (best first: fastest progress, then heading for the target's centre; waiting: staying closest to the
    cell), and the universe shrinks to what those reach: fewer choices, smaller futures, earlier decoupling.
    Raises ``SymexpFailure`` when the state is outside the controller's winning domain or the robot has no
    goal set (no hold set and no zero input to park with).
    """
    t0 = time.perf_counter()
    grid = ctrl.grid
    shape3 = grid.shape3
    state, start = _start_cell(robot_id, ctrl, state)
    flat_value = np.asarray(ctrl.value, dtype=np.int32).ravel()
    tr, stencils = _transitions(ctrl, occ_map)
    sweep = _sweep_offsets(ctrl, stencils)
    goal_kind, park_input, phi, hold = _potential(robot_id, tr, flat_value, np.asarray(ctrl.inputs, dtype=float))
    if phi[start] < 0:
        raise SymexpFailure(f"robot {robot_id}: its cell is in the target but cannot reach the target's hold set")
    cells, funnel = _universe_cells(tr, shape3, start, phi, goal_kind == "hold", wait, wait_cells)
    local_of = np.full(phi.shape[0], -1, dtype=np.int32)
    local_of[cells] = np.arange(len(cells), dtype=np.int32)
    r_cell, r_kind, r_slot, r_smax, r_cnt = _collect_moves(tr, cells, local_of, phi, bool(wait), park_input)
    cell_ij, centers = _cell_centers(grid, cells)
    order = _move_order(ctrl, tr, centers, int(local_of[start]), r_cell, r_kind, r_slot, r_smax, r_cnt,
                        max_progress, max_wait)
    moves = _emit_moves(order, r_cell, r_kind, r_slot, cells, local_of, tr, stencils, sweep, shape3,
                        park_input)
    reach = _closure(int(local_of[start]), moves[0], moves[5], moves[6])
    if not reach.all():  # the universe shrinks to what the kept moves reach
        keep_cells = np.nonzero(reach)[0]
        cells = cells[keep_cells]
        local_of[:] = -1
        local_of[cells] = np.arange(len(cells), dtype=np.int32)
        order = order[reach[r_cell[order]]]
        r_cell = np.searchsorted(keep_cells, r_cell)
        moves = _emit_moves(order, r_cell, r_kind, r_slot, cells, local_of, tr, stencils, sweep, shape3,
                            park_input)
        cell_ij, centers = _cell_centers(grid, cells)
    mv_ptr, m_kind, m_input, m_box, m_hull_ij, m_sp, m_succ = moves
    m_hull, m_crange = _move_geometry(grid, m_box, m_hull_ij)
    lphi = phi[cells]
    goal = lphi == 0
    single_value, single_move = _single_game(np.argsort(lphi, kind="stable"), goal, mv_ptr, m_kind, m_sp, m_succ)
    start_local = int(local_of[start])
    if single_value[start_local] < 0:
        raise SymexpFailure(f"robot {robot_id}: cannot reach its goal set from its state on its own")
    kinds = np.bincount(m_kind, minlength=4)
    stats = {"universe_cells": int(len(cells)), "progress_cells": funnel, "moves": int(len(m_kind)),
             "progress_moves": int(kinds[0]), "wait_moves": int(kinds[1]), "goal_moves": int(kinds[2] + kinds[3]),
             "goal_kind": goal_kind, "hold_cells": int(hold.sum()), "target_cells": int((flat_value == 0).sum()),
             "start_value": int(flat_value[start]), "single_value": int(single_value[start_local]),
             "prepare_s": round(time.perf_counter() - t0, 4)}
    return RobotPlan(id=robot_id, ctrl=ctrl, state=state, goal_kind=goal_kind, park_input=park_input, cells=cells,
                     phi=lphi, goal=goal, centers=centers, cell_ij=cell_ij, mv_ptr=mv_ptr, m_kind=m_kind,
                     m_input=m_input, m_hull=m_hull, m_hull_ij=m_hull_ij, m_crange=m_crange, m_sp=m_sp,
                     m_succ=m_succ, single_value=single_value, single_move=single_move, start_local=start_local,
                     hold_cells=int(hold.sum()), stats=stats)
