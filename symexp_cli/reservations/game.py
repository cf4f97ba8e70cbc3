"""The time-indexed reach game of one robot against the reservations of others (``tubes``'s
method; README, "Coordination by time-indexed reservations").

A move of the robot at step ``k`` is allowed only if its hull stays at least ``d_ij`` (infinity norm) from
every hull robot ``i`` may use at step ``k`` (``forbidden_cells`` paints those cells per step), and parking
needs the cell itself that far. From step ``K`` on, when every earlier tube is parked, the game is static:
the parked cells are extra obstacles of an ordinary synthesis. Backwards from ``K`` each layer is one pass
(``_layer``, compiled, parallel over cells), evaluating only the cells the robot can occupy by step ``k``
(``_reach_boxes``), each cell's search capped by its static move's value (``move_worst``). Move sets:
``delay`` (the static controller or waiting, on its funnel) and ``full`` (every input, on the domain)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..maps.raster import box_sum, box_sums, summed_area_table
from ..symbolic.abstraction import Stencils, grown_obstacles, prune_stencils
from ..symbolic.grid import Grid
from ..symbolic.transitions import expand_successors, hull_cells, hull_offsets
from .tubes import EPS, PARK, forward

# Budget of (cell, step) states of the full game; beyond it only the delay game is tried.
MAX_FULL_STATES = 20_000_000


# --------------------------------------------------------------------------------------- forbidden cells
def rect_ranges(lower, eta, n, a, b, d):
    """Cell index ranges (first, last) of cells within infinity-norm gap < d (+EPS) of ``[a, b]`` per box."""
    first = np.floor((a - lower - d - EPS) / eta - 1.0).astype(np.int64) + 1
    last = np.ceil((b + d + EPS - lower) / eta).astype(np.int64) - 1
    return np.clip(first, 0, n), np.clip(last, -1, n - 1)


def paint_reservations(mask2d_stack, layer, boxes, grid: Grid, d: float):
    """Mark, in ``mask2d_stack[layer]`` (or a 2-D mask when layer is None), the position cells of ``grid``
    closer than ``d`` to any of ``boxes`` ``(n, 4)``."""
    if len(boxes) == 0:
        return
    nx, ny = grid.shape3[0], grid.shape3[1]
    i0, i1 = rect_ranges(grid.lower[0], grid.eta[0], nx, boxes[:, 0], boxes[:, 1], d)
    j0, j1 = rect_ranges(grid.lower[1], grid.eta[1], ny, boxes[:, 2], boxes[:, 3], d)
    keep = (i0 <= i1) & (j0 <= j1)
    target = mask2d_stack if layer is None else mask2d_stack[layer]
    for a, b, c, e in zip(i0[keep], i1[keep], j0[keep], j1[keep]):
        target[a:b + 1, c:e + 1] = True


def forbidden_cells(grid: Grid, reserved, horizon: int | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Position cells of ``grid`` that a robot may not use because of the reservations ``reserved``
    (a list of ``(plan, d_ij)``, plans re-based to the same step 0).

    Returns ``(forb, forb_inf, K)``: ``forb`` bool ``(K, nx, ny)`` for steps ``0 .. K-1`` and ``forb_inf``
    ``(nx, ny)`` for every step from ``K`` on, when every reserved plan is parked (``K`` its largest horizon).
    A cell is forbidden at step k when its closed box is closer than d_ij to a hull robot i may use then.
    """
    nx, ny = grid.shape3[0], grid.shape3[1]
    K = max([p.horizon for p, _ in reserved], default=0) if horizon is None else int(horizon)
    forb = np.zeros((K, nx, ny), dtype=bool)
    forb_inf = np.zeros((nx, ny), dtype=bool)
    for plan, d in reserved:
        for k in range(min(K, plan.horizon)):
            paint_reservations(forb, k, plan.boxes(k), grid, d)
        parked = np.zeros((nx, ny), dtype=bool)
        paint_reservations(parked, None, plan.boxes(plan.horizon), grid, d)
        if plan.horizon < K:
            forb[plan.horizon:] |= parked[None]
        forb_inf |= parked
    return forb, forb_inf, K


# ------------------------------------------------------------------------------------------- the game
@nb.njit(cache=True)
def move_worst(i, j, h, succ, check, sat, values, local_of, use_local, shape3, periodic_k, bound):
    """The largest value among the successors of cell ``(i, j, h)`` under one move (``succ`` its 6 successor
    offsets, ``check`` its 4 inter-sample check offsets), or -1 when the move's hull leaves the grid or meets a
    blocked cell of ``sat`` (a summed-area table) or a successor has no value, or (the move cannot be what the
    caller looks for) a successor's value is ``>= bound``. ``values`` is indexed by ``local_of[flat cell]`` when
    ``use_local``, else by the flat cell."""
    nx, ny, nk = shape3
    ax, bx, ay, by, ak, bk = succ[0], succ[1], succ[2], succ[3], succ[4], succ[5]
    hx0 = i + min(check[0], 0)
    hx1 = i + max(check[1], 0)
    hy0 = j + min(check[2], 0)
    hy1 = j + max(check[3], 0)
    if hx0 < 0 or hy0 < 0 or hx1 >= nx or hy1 >= ny:
        return -1
    if box_sum(sat, hx0, hx1, hy0, hy1) != 0:
        return -1
    worst = np.int64(0)
    span = min(bk - ak + 1, nk)
    for x in range(i + ax, i + bx + 1):
        for y in range(j + ay, j + by + 1):
            for t in range(span):
                kk = h + ak + t
                if periodic_k:
                    kk %= nk
                elif kk < 0 or kk >= nk:
                    return -1
                flat = (x * ny + y) * nk + kk
                if use_local:
                    flat = local_of[flat]
                    if flat < 0:
                        return -1
                v = values[flat]
                if v < 0 or v >= bound:
                    return -1
                if v > worst:
                    worst = v
    return worst


@nb.njit(cache=True)
def _reach_boxes(i0, j0, h0, K, slot_ptr, slot_succ, first_ptr, first_succ, shape3, periodic_k):
    """Per step ``k < K`` and heading cell ``h``, the position box ``[i_lo, i_hi, j_lo, j_hi]`` holding every cell
    the robot can occupy at step ``k`` from the start ``(i0, j0, h0)`` (empty: ``i_lo > i_hi``). Obstacles and
    reservations are ignored, so the boxes over-approximate the reachable cells; only those need a value."""
    nx, ny, nk = shape3
    box = np.empty((max(K, 1), nk, 4), dtype=np.int64)
    box[:, :, 0] = nx
    box[:, :, 1] = -1
    box[:, :, 2] = ny
    box[:, :, 3] = -1
    box[0, h0, 0] = i0
    box[0, h0, 1] = i0
    box[0, h0, 2] = j0
    box[0, h0, 3] = j0
    for k in range(K - 1):
        ptr, succ = (first_ptr, first_succ) if k == 0 else (slot_ptr, slot_succ)
        for h in range(nk):
            b = box[k, h]
            if b[0] > b[1]:
                continue
            for w in range(4):  # waiting keeps the box
                box[k + 1, h, w] = min(box[k + 1, h, w], b[w]) if w % 2 == 0 else max(box[k + 1, h, w], b[w])
            for s in range(ptr[h], ptr[h + 1]):
                sc = succ[s]
                for t in range(min(sc[5] - sc[4] + 1, nk)):
                    kk = h + sc[4] + t
                    if periodic_k:
                        kk %= nk
                    elif kk < 0 or kk >= nk:
                        continue
                    nb_ = box[k + 1, kk]
                    nb_[0] = max(min(nb_[0], b[0] + sc[0]), 0)
                    nb_[1] = min(max(nb_[1], b[1] + sc[1]), nx - 1)
                    nb_[2] = max(min(nb_[2], b[2] + sc[2]), 0)
                    nb_[3] = min(max(nb_[3], b[3] + sc[3]), ny - 1)
    return box


@nb.njit(cache=True, parallel=True)
def _layer(V_next, V_cur, A_cur, order, cells, local_of, park_ok, forb_k, sat_k, slot_ptr, slot_input,
           slot_succ, slot_check, static_act, static_succ, static_check, mode, static_ok, shape3, periodic_k):
    """One backward layer of the time-indexed reach game over the local cells ``order`` (see ``solve``); the
    cells of a layer are independent (they read layer ``k + 1`` only), so they are evaluated in parallel.
    ``mode`` 0: the moves of the slots (and waiting), 1: the static controller's move (and waiting).
    ``static_ok``: the static controller's input is allowed at this step (not at a restricted first step)."""
    nx, ny, nk = shape3
    for n in nb.prange(order.shape[0]):
        l = order[n]
        c = cells[l]
        h = c % nk
        j = (c // nk) % ny
        i = c // (nk * ny)
        V_cur[l] = -1
        A_cur[l] = -2
        if park_ok[l]:
            V_cur[l] = 0
            A_cur[l] = -1
            continue
        best = np.int64(1 << 40)
        act = -2
        if not forb_k[i, j] and V_next[l] >= 0:
            best = 1 + V_next[l]
            act = -1
        # the static controller's move is evaluated first: its value caps the search over the other moves, which
        # stop at the first successor that cannot reach the cap (the choice stays that of the plain minimum:
        # waiting, else the first move of least value)
        cap = np.int64(1 << 40)
        u = static_act[l] if static_ok else -1
        if u >= 0:
            worst = move_worst(i, j, h, static_succ[l], static_check[l], sat_k, V_next, local_of, True, shape3,
                                periodic_k, best - 1)
            if worst >= 0:
                cap = 1 + worst
        if mode == 0:
            for sl in range(slot_ptr[h], slot_ptr[h + 1]):
                worst = move_worst(i, j, h, slot_succ[sl], slot_check[sl], sat_k, V_next, local_of, True, shape3,
                                    periodic_k, min(best, cap + 1) - 1)
                if worst >= 0:
                    best = 1 + worst
                    act = slot_input[sl]
        if cap < best:
            best = cap
            act = u
        if act != -2:
            V_cur[l] = best
            A_cur[l] = act


@dataclass
class GameSetup:
    """What the time-indexed game of one robot needs on its grid (built by ``plan_robot``)."""

    grid: Grid
    obstacles: np.ndarray
    stencils: Stencils
    slots: tuple
    first_slots: tuple
    target_cells: np.ndarray  # bool over the flat grid: cells wholly in the target and obstacle-free
    localization: np.ndarray | None = None  # the robot's localization error per grid dimension (None: 0)


def stencil_slots(stencils: Stencils, nk: int, allowed: np.ndarray | None = None):
    """Pruned slots ``(ptr, input, succ, check)`` per heading cell, among ``allowed`` inputs (all if None)."""
    if allowed is None:
        ptr, kept = prune_stencils(stencils, nk)
        index = kept.astype(np.int64)
    else:
        cols = np.nonzero(allowed)[0]
        sub = Stencils(succ=np.ascontiguousarray(stencils.succ[:, cols]),
                       check=np.ascontiguousarray(stencils.check[:, cols]))
        ptr, kept = prune_stencils(sub, nk)
        index = cols[kept].astype(np.int64)
    slot_k = np.repeat(np.arange(nk), np.diff(ptr))
    return (ptr.astype(np.int64), index, stencils.succ[slot_k, index].astype(np.int64),
            stencils.check[slot_k, index].astype(np.int64))


def funnel(setup: GameSetup, vinf, best, start_cell: int) -> np.ndarray:
    """The static funnel (sorted flat cells): what the robot can reach from the start's first-step moves and
    then under the static controller ``(vinf, best)``; the cells of the delay game."""
    grid = setup.grid
    nk = grid.shape3[2]
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    succ_full = setup.stencils.succ.astype(np.int64)
    seeds = [start_cell]
    ptr0, inp0, _, _ = setup.first_slots
    h0 = start_cell % nk
    for s in range(ptr0[h0], ptr0[h0 + 1]):
        _, out = expand_successors(np.array([start_cell]), np.array([inp0[s]]), succ_full, grid.shape3, periodic_k)
        seeds.extend(int(o) for o in out if o >= 0)
    seen = set(seeds)
    frontier = np.unique(np.array(seeds, dtype=np.int64))
    while len(frontier):
        acts = np.where(vinf[frontier] > 0, best[frontier], PARK).astype(np.int64)
        _, out = expand_successors(frontier, acts, succ_full, grid.shape3, periodic_k)
        new = [int(o) for o in np.unique(out) if o >= 0 and int(o) not in seen]
        seen.update(new)
        frontier = np.array(new, dtype=np.int64)
    return np.array(sorted(c for c in seen if not setup.obstacles.reshape(-1)[c // nk]), dtype=np.int64)


def funnel_clear(setup: GameSetup, cells: np.ndarray, vinf, best, forb_inf) -> bool:
    """Whether the static controller's moves (or parking) in ``cells`` never touch ``forb_inf``: then the
    controller needs no re-synthesis on these cells for the reservations that hold for ever."""
    grid = setup.grid
    nx, ny, nk = grid.shape3
    if not forb_inf.any():
        return True
    acts = np.where(vinf[cells] > 0, best[cells], PARK).astype(np.int64)
    i, j, off = hull_cells(grid.shape3, cells, acts, hull_offsets(setup.stencils))
    sat = summed_area_table(forb_inf)
    x0, x1 = np.clip(i + off[:, 0], 0, nx - 1), np.clip(i + off[:, 1], 0, nx - 1)
    y0, y1 = np.clip(j + off[:, 2], 0, ny - 1), np.clip(j + off[:, 3], 0, ny - 1)
    hits = box_sums(sat, x0, x1, y0, y1)
    return bool(np.all(hits == 0) and np.all(vinf[cells] >= 0))


def solve(setup: GameSetup, static, start_cell: int, forb, forb_inf, K: int, mode: str, deadline=None,
          max_states: int = MAX_FULL_STATES):
    """The time-indexed reach game of one robot; returns the rows of its plan, or None when the start loses.

    ``static``: ``(value, best)`` flat arrays of the static game (the robot's reach controller on the grid
    with ``forb_inf`` as extra obstacles): the game from step ``K`` on. ``mode``: ``delay`` (the static
    controller's input or waiting, on the static funnel) or ``full`` (every input, on the window).
    Step 0 uses ``setup.first_slots`` (the inputs allowed at the first step) or waiting. None also when
    ``deadline`` (``time.monotonic()``) passes.
    """
    grid = setup.grid
    nx, ny, nk = grid.shape3
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    vinf, best = static
    succ_full = setup.stencils.succ.astype(np.int64)
    check_full = setup.stencils.check.astype(np.int64)
    if mode == "delay":
        cells = funnel(setup, vinf, best, start_cell)
    else:
        free = ~setup.obstacles
        cells = np.nonzero(np.repeat(free.reshape(-1), nk))[0].astype(np.int64)
        if len(cells) * (K + 1) > max_states:
            return None
    L = len(cells)
    local_of = np.full(nx * ny * nk, -1, dtype=np.int64)
    local_of[cells] = np.arange(L)
    if local_of[start_cell] < 0:
        return None
    target = setup.target_cells[cells]
    V = np.full((K + 1, L), -1, dtype=np.int32)
    A = np.full((max(K, 1), L), -2, dtype=np.int32)
    V[K] = vinf[cells]
    park_ok = np.zeros((K + 1, L), dtype=bool)
    park_ok[K] = target & (vinf[cells] == 0)
    ci = cells // (nk * ny)
    cj = (cells // nk) % ny
    # a robot at rest is truly within its localization error of its cell: waiting there must keep that clear
    e = setup.localization if setup.localization is not None else np.zeros(grid.ndim)
    forb_wait = np.stack([grown_obstacles(f, grid, e) for f in forb]) if e.any() and K else forb
    for k in range(K - 1, -1, -1):
        park_ok[k] = park_ok[k + 1] & target & ~forb_wait[k][ci, cj]
    static_act = np.where(vinf[cells] > 0, best[cells], PARK).astype(np.int64)
    h = cells % nk
    moving = static_act >= 0
    static_succ = np.zeros((L, 6), dtype=np.int32)
    static_check = np.zeros((L, 4), dtype=np.int32)
    static_succ[moving] = succ_full[h[moving], static_act[moving]]
    static_check[moving] = check_full[h[moving], static_act[moving]]
    # per layer: obstacles + forbidden cells as a summed-area table, one per run of equal layers (the others'
    # tubes often leave the grid or park for many steps); the full game only on reachable cells
    obst = setup.obstacles
    layer_sat = np.zeros(max(K, 1), dtype=np.int64)
    firsts = []
    for k in range(K):
        if not firsts or not np.array_equal(forb[k], forb[firsts[-1]]):
            firsts.append(k)
        layer_sat[k] = len(firsts) - 1
    sats = np.zeros((max(len(firsts), 1), nx + 1, ny + 1), dtype=np.int32)
    for q, k in enumerate(firsts):
        np.cumsum(np.cumsum(obst | forb[k], axis=0, dtype=np.int32), axis=1, out=sats[q, 1:, 1:])
    start_local = int(local_of[start_cell])
    if mode == "full":
        boxes = _reach_boxes(start_cell // (nk * ny), (start_cell // nk) % ny, start_cell % nk, K, setup.slots[0],
                             setup.slots[2], setup.first_slots[0], setup.first_slots[2], (nx, ny, nk), periodic_k)
        ci, cj, ch = cells // (nk * ny), (cells // nk) % ny, cells % nk
    everywhere = np.arange(L, dtype=np.int64)
    for k in range(K - 1, -1, -1):
        if deadline is not None and time.monotonic() > deadline:
            return None
        if k == 0:
            sl, layer_mode, order = setup.first_slots, 0, np.array([start_local], dtype=np.int64)
        elif mode == "full":
            b = boxes[k][ch]
            inside = (ci >= b[:, 0]) & (ci <= b[:, 1]) & (cj >= b[:, 2]) & (cj <= b[:, 3])
            sl, layer_mode, order = setup.slots, 0, np.nonzero(inside)[0].astype(np.int64)
        else:
            sl, layer_mode, order = setup.slots, 1, everywhere
        _layer(V[k + 1], V[k], A[k], order, cells, local_of, park_ok[k], forb_wait[k], sats[layer_sat[k]], sl[0],
               sl[1], sl[2], sl[3], static_act, static_succ, static_check, layer_mode, k > 0, (nx, ny, nk), periodic_k)
    if K == 0 and vinf[start_cell] < 0:
        return None
    if K > 0 and V[0][int(local_of[start_cell])] < 0:
        return None
    vinf_local = vinf[cells]

    def policy(k, cur):
        loc = local_of[cur]
        if k < K:
            return V[k][loc], A[k][loc]
        values = np.where(loc >= 0, vinf_local[np.maximum(loc, 0)], -1)
        acts = np.where(values > 0, best[cur], PARK)
        return values, acts

    rows = forward(grid, setup.stencils, start_cell, policy)
    return rows
