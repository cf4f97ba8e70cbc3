"""Time-indexed reservations: robots coordinate by planning against each other's closed-loop tubes
(beyond the paper's section III-C/D; DESIGN "Composition", corrected and extended).

The paper composes the robots' controlled systems and only keeps joint moves of each robot's own reach
controller ``C_i`` (a move must not raise that robot's value). Passing in a corridor needs one robot to step
aside or wait while the other goes by, which ``C_i`` alone does not offer. Here robots are *planned in turn*:

* A robot's **plan** is a time-indexed closed loop: rows ``(k, cell, value, action)`` saying which input
  (``action``, an index into the robot's input grid; ``PARK`` = the zero input, under which a robot stays
  exactly where it is, the modelling assumption of ``simulation``) it applies in ``cell`` at relative step
  ``k``. The rows are closed under the symbolic successors of the chosen actions: they are exactly the cells
  the robot can occupy at step ``k``, for every disturbance within the bound (feedback refinement,
  Definition 3.2). That set, over time, is its **tube**; the box hulls of its moves are its **reservation**.
  Values strictly decrease along every transition (a ranking function), and value 0 means parked in the
  target for ever, so every run reaches the target by step ``value(start)``.
* The **first** robot keeps its reach controller: its plan is the closed loop of ``best_input``.
* A **later** robot plays a reach game on ``(cell, k)`` against the reservations of the robots before it:
  a move at step ``k`` is allowed only if its hull stays at least ``d_ij`` (infinity norm) away from every
  hull robot ``i`` may use at step ``k``, and parking in a cell needs the cell itself that far away.
  Once every earlier tube is parked (step ``K``), the game is static: the earlier robots' parked cells are
  extra obstacles of an ordinary synthesis (``synthesis.synthesize``, ``extra_obstacles``). Backwards from
  ``K``, each layer ``k`` is one pass (time strictly increases), so no fixed point is needed.
  Two move sets are tried: ``delay`` (the robot's own static controller, or waiting in place: cheap, on the
  cells of its static funnel only) and ``full`` (every input of the abstraction, on the whole window,
  restricted to the states reachable from the start by step ``k``: this is what lets a robot step aside).

Soundness: both robots of a pair are in their tubes at every step (each tube is closed under the abstraction's
successors, which contain every concrete successor); the later robot's hulls are at least ``d_ij`` from every
hull of the earlier one at the same step, and a hull contains every position of its step (between samples
too: the stencils' inter-sample check box). So every pair keeps ``||p_i - p_j||_inf >= d_ij`` at all times;
with ``d_ij >= r_i + r_j`` no two footprints touch. The verifier (``verify_plans``) re-checks this from the file
without any of this module's code: for every pair and step, hull-to-hull distances of the two tubes.

Grids: a plan lives on its robot's synthesis grid (a local window, ``windows``); cell ``(i, j, h)`` has the flat
index ``(i * ny + j) * nk + h`` (``nk = 1`` for planar robots), cells half-open as everywhere.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .abstraction import Stencils, box_sum, obstacle_mask, prune_stencils, successor_stencils, summed_area_table
from .grid import Grid

PARK = -1
EPS = 1e-9
# Budget of (cell, step) states of the full game; beyond it only the delay game is tried.
MAX_FULL_STATES = 20_000_000


# ------------------------------------------------------------------------------------------------- plans
@dataclass
class Plan:
    """One robot's time-indexed closed loop (see the module docstring).

    ``k``, ``cell``, ``value``, ``action``: the rows, sorted by ``(k, cell)``; ``hull``: ``(R, 4)`` boxes
    ``(xmin, xmax, ymin, ymax)`` (metres) of the positions during each row's step; ``start``: the state it was
    planned from (its cell is the only row at ``k = 0``). After ``horizon`` every row is parked for ever.
    ``first_speed``: the largest speed component allowed at the first step (None: unrestricted).
    """

    id: str
    robot: object
    grid: Grid
    target: tuple
    inputs: np.ndarray
    intersample: bool
    method: str
    map_digest: str
    start: np.ndarray
    k: np.ndarray
    cell: np.ndarray
    value: np.ndarray
    action: np.ndarray
    hull: np.ndarray
    mode: str = "static"
    first_speed: float | None = None
    stats: dict = field(default_factory=dict)

    @property
    def horizon(self) -> int:
        return int(self.k.max()) if len(self.k) else 0

    @property
    def ncells(self) -> int:
        return int(np.prod(self.grid.shape3))

    def keys(self) -> np.ndarray:
        return self.k.astype(np.int64) * self.ncells + self.cell

    def row(self, k: int, cell: int) -> int:
        """Row index of ``(k, cell)`` (``k`` beyond the horizon means the horizon), -1 when absent."""
        k = min(int(k), self.horizon)
        keys = self.keys()
        key = k * self.ncells + int(cell)
        i = int(np.searchsorted(keys, key))
        return i if i < len(keys) and keys[i] == key else -1

    def rows_at(self, k: int) -> np.ndarray:
        k = min(int(k), self.horizon)
        return np.nonzero(self.k == k)[0]

    def boxes(self, k: int) -> np.ndarray:
        """Hull boxes ``(n, 4)`` the robot may use at relative step ``k`` (parked cells beyond the horizon)."""
        return self.hull[self.rows_at(k)]

    def flat_cell(self, state) -> int:
        """Flat cell index of a concrete state on the plan's grid, -1 outside it."""
        g = self.grid
        idx = g.cell_of(np.asarray(state, dtype=float)[: g.ndim])
        if not g.contains(idx)[0]:
            return -1
        nx, ny, nk = g.shape3
        i, j = int(idx[0, 0]), int(idx[0, 1])
        h = int(idx[0, 2]) if g.ndim > 2 else 0
        return (i * ny + j) * nk + h

    def input_at(self, k: int, state):
        """``(input vector, value)`` at relative step ``k`` in ``state``; ``(None, -1)`` outside the tube."""
        r = self.row(k, self.flat_cell(state))
        if r < 0:
            return None, -1
        a = int(self.action[r])
        u = np.zeros(self.inputs.shape[1]) if a == PARK else self.inputs[a].copy()
        return u, int(self.value[r])


def stencils_for(robot, grid: Grid, inputs, intersample: bool, method: str) -> Stencils:
    return successor_stencils(robot, grid, np.asarray(inputs, dtype=float), intersample=intersample, method=method)


def hull_offsets(stencils: Stencils) -> np.ndarray:
    """Per (heading cell, input): cell offsets ``(x0, x1, y0, y1)`` of the hull of a move (source cell,
    successor box and the inter-sample check box together)."""
    s, c = stencils.succ.astype(np.int64), stencils.check.astype(np.int64)
    return np.stack([np.minimum(np.minimum(s[..., 0], c[..., 0]), 0), np.maximum(np.maximum(s[..., 1], c[..., 1]), 0),
                     np.minimum(np.minimum(s[..., 2], c[..., 2]), 0), np.maximum(np.maximum(s[..., 3], c[..., 3]), 0)],
                    axis=-1)


def hull_cells(shape3, cells: np.ndarray, actions: np.ndarray, hoff: np.ndarray):
    """``(i, j, off)``: the position cell of each row and its move's hull offsets (``hull_offsets``; zero when
    parked), ``off`` ``(R, 4)`` = ``[di_lo, di_hi, dj_lo, dj_hi]``."""
    nx, ny, nk = shape3
    h = cells % nk
    j = (cells // nk) % ny
    i = cells // (nk * ny)
    off = np.zeros((len(cells), 4), dtype=np.int64)
    moving = actions >= 0
    off[moving] = hoff[h[moving], actions[moving]]
    return i, j, off


def row_hulls(grid: Grid, cells: np.ndarray, actions: np.ndarray, hoff: np.ndarray) -> np.ndarray:
    """World hull boxes ``(R, 4)`` of rows: the cell box when parked, else the cell plus its move's hull."""
    i, j, off = hull_cells(grid.shape3, cells, actions, hoff)
    ex, ey = grid.eta[0], grid.eta[1]
    lx, ly = grid.lower[0], grid.lower[1]
    return np.stack([lx + (i + off[:, 0]) * ex, lx + (i + off[:, 1] + 1) * ex,
                     ly + (j + off[:, 2]) * ey, ly + (j + off[:, 3] + 1) * ey], axis=1)


@nb.njit(cache=True)
def expand_successors(cells, actions, succ, shape3, periodic_k):
    """Successor cells of every row: CSR ``(ptr, out)``; a parked row's only successor is its own cell."""
    nx, ny, nk = shape3
    n = cells.shape[0]
    ptr = np.zeros(n + 1, dtype=np.int64)
    total = 0
    for r in range(n):
        a = actions[r]
        if a < 0:
            total += 1
        else:
            h = cells[r] % nk
            s = succ[h, a]
            total += (s[1] - s[0] + 1) * (s[3] - s[2] + 1) * min(s[5] - s[4] + 1, nk)
        ptr[r + 1] = total
    out = np.empty(total, dtype=np.int64)
    for r in range(n):
        c = cells[r]
        a = actions[r]
        t = ptr[r]
        if a < 0:
            out[t] = c
            continue
        h = c % nk
        j = (c // nk) % ny
        i = c // (nk * ny)
        s = succ[h, a]
        span = min(s[5] - s[4] + 1, nk)
        for x in range(i + s[0], i + s[1] + 1):
            for y in range(j + s[2], j + s[3] + 1):
                for q in range(span):
                    kk = h + s[4] + q
                    if periodic_k:
                        kk %= nk
                    if x < 0 or x >= nx or y < 0 or y >= ny or kk < 0 or kk >= nk:
                        out[t] = -1
                    else:
                        out[t] = (x * ny + y) * nk + kk
                    t += 1
    return ptr, out


def _forward(grid: Grid, stencils: Stencils, start_cell: int, policy, max_steps: int = 100_000):
    """Rows of the closed loop from ``start_cell`` at k = 0 under ``policy(k, cells) -> (values, actions)``,
    until every row of a step is parked. Raises ValueError if the policy leaves its domain."""
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    cur = np.array([start_cell], dtype=np.int64)
    ks, cs, vs, acts = [], [], [], []
    for k in range(max_steps):
        values, actions = policy(k, cur)
        if np.any(values < 0):
            raise ValueError(f"the policy has no value at step {k} for a reachable cell")
        ks.append(np.full(len(cur), k, dtype=np.int32))
        cs.append(cur)
        vs.append(values.astype(np.int32))
        acts.append(actions.astype(np.int32))
        if np.all(values == 0):
            break
        ptr, out = expand_successors(cur, actions.astype(np.int64), stencils.succ.astype(np.int64), grid.shape3,
                                     periodic_k)
        if np.any(out < 0):
            raise ValueError("a successor leaves the grid")
        cur = np.unique(out)
    else:
        raise ValueError("the closed loop did not park within the step limit")
    return np.concatenate(ks), np.concatenate(cs), np.concatenate(vs), np.concatenate(acts)


def _make_plan(pid, robot, grid, target, inputs, intersample, method, digest, start, stencils, rows, mode,
               first_speed, stats) -> Plan:
    k, c, v, a = rows
    order = np.lexsort((c, k))
    k, c, v, a = k[order], c[order], v[order], a[order]
    hull = row_hulls(grid, c, a.astype(np.int64), hull_offsets(stencils))
    return Plan(id=pid, robot=robot, grid=grid, target=tuple(float(t) for t in target), inputs=np.asarray(inputs),
                intersample=bool(intersample), method=method, map_digest=digest,
                start=np.asarray(start, dtype=float)[: grid.ndim].copy(), k=k, cell=c, value=v, action=a, hull=hull,
                mode=mode, first_speed=first_speed, stats=stats)


def rebase(plan: Plan, dk: int, state) -> Plan:
    """The plan seen from relative step ``dk`` with the robot in ``state``: the closed loop from its actual
    cell, re-indexed so that ``dk`` is step 0 (a subset of the old tube, shifted). Raises ValueError when the
    state is not in the tube (a guarantee was violated)."""
    cell = plan.flat_cell(state)
    dk = int(dk)
    r = plan.row(dk, cell)
    if r < 0:
        raise ValueError(f"robot {plan.id} is not in its tube at step {dk}")
    stencils = stencils_for(plan.robot, plan.grid, plan.inputs, plan.intersample, plan.method)
    keys = plan.keys()
    n = plan.ncells
    horizon = plan.horizon

    def policy(k, cells):
        kk = min(dk + k, horizon)
        idx = np.searchsorted(keys, kk * n + cells)
        idx = np.minimum(idx, len(keys) - 1)
        ok = keys[idx] == kk * n + cells
        values = np.where(ok, plan.value[idx], -1)
        return values, np.where(ok, plan.action[idx], PARK)

    rows = _forward(plan.grid, stencils, cell, policy)
    return _make_plan(plan.id, plan.robot, plan.grid, plan.target, plan.inputs, plan.intersample, plan.method,
                      plan.map_digest, np.asarray(state, float), stencils, rows, plan.mode, None,
                      {**plan.stats, "rebased_from": dk})


def parked_plan(pid, robot, state, map_digest: str = "") -> Plan:
    """A robot standing still for ever where it is (its zero input): one parked row on a one-cell grid."""
    from .grid import grid_for_robot

    state = np.asarray(state, dtype=float)
    grid = grid_for_robot(robot, state[:2], state[:2], margin=float(np.max(robot.eta[:2])))
    plan_state = state[: grid.ndim]
    probe = Plan(pid, robot, grid, (), robot.inputs, True, robot.reach, map_digest, plan_state,
                 np.zeros(1, np.int32), np.zeros(1, np.int64), np.zeros(1, np.int32), np.full(1, PARK, np.int32),
                 np.zeros((1, 4)))
    cell = probe.flat_cell(plan_state)
    probe.cell[0] = cell
    probe.hull = row_hulls(grid, probe.cell, probe.action.astype(np.int64), np.zeros((grid.shape3[2], 1, 4), np.int64))
    lo, hi = probe.hull[0, [0, 2]], probe.hull[0, [1, 3]]
    probe.target = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    probe.mode = "park"
    return probe


# --------------------------------------------------------------------------------------- forbidden cells
def _rect_ranges(lower, eta, n, a, b, d):
    """Cell index ranges (first, last) of cells within infinity-norm gap < d (+EPS) of ``[a, b]`` per box."""
    first = np.floor((a - lower - d - EPS) / eta - 1.0).astype(np.int64) + 1
    last = np.ceil((b + d + EPS - lower) / eta).astype(np.int64) - 1
    return np.clip(first, 0, n), np.clip(last, -1, n - 1)


def _paint(mask2d_stack, layer, boxes, grid: Grid, d: float):
    """Mark, in ``mask2d_stack[layer]`` (or a 2-D mask when layer is None), the position cells of ``grid``
    closer than ``d`` to any of ``boxes`` ``(n, 4)``."""
    if len(boxes) == 0:
        return
    nx, ny = grid.shape3[0], grid.shape3[1]
    i0, i1 = _rect_ranges(grid.lower[0], grid.eta[0], nx, boxes[:, 0], boxes[:, 1], d)
    j0, j1 = _rect_ranges(grid.lower[1], grid.eta[1], ny, boxes[:, 2], boxes[:, 3], d)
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
            _paint(forb, k, plan.boxes(k), grid, d)
        parked = np.zeros((nx, ny), dtype=bool)
        _paint(parked, None, plan.boxes(plan.horizon), grid, d)
        if plan.horizon < K:
            forb[plan.horizon:] |= parked[None]
        forb_inf |= parked
    return forb, forb_inf, K


# ------------------------------------------------------------------------------------------- the game
@nb.njit(cache=True)
def _move_worst(i, j, h, succ, check, sat, values, local_of, use_local, shape3, periodic_k, bound):
    """The largest value among the successors of cell ``(i, j, h)`` under one move (``succ`` its 6 successor
    offsets, ``check`` its 4 inter-sample check offsets), or -1 when the move's hull leaves the grid or meets a
    blocked cell of ``sat`` (a summed-area table) or a successor has no value, or (the move cannot be what the
    caller looks for) a successor's value is ``>= bound``. ``values`` is indexed by ``local_of[flat cell]`` when
    ``use_local``, else by the flat cell."""
    nx, ny, nk = shape3
    ax, bx, ay, by, ak, bk = succ[0], succ[1], succ[2], succ[3], succ[4], succ[5]
    hx0 = i + min(check[0], ax, 0)
    hx1 = i + max(check[1], bx, 0)
    hy0 = j + min(check[2], ay, 0)
    hy1 = j + max(check[3], by, 0)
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
            worst = _move_worst(i, j, h, static_succ[l], static_check[l], sat_k, V_next, local_of, True, shape3,
                                periodic_k, best - 1)
            if worst >= 0:
                cap = 1 + worst
        if mode == 0:
            for sl in range(slot_ptr[h], slot_ptr[h + 1]):
                worst = _move_worst(i, j, h, slot_succ[sl], slot_check[sl], sat_k, V_next, local_of, True, shape3,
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


def _slots(stencils: Stencils, nk: int, allowed: np.ndarray | None = None):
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


def first_step_inputs(robot, inputs: np.ndarray, speed: float | None) -> np.ndarray | None:
    """Which inputs a robot may apply at the first step of a plan: every speed component (``v``, ``vx``,
    ``vy``; turn rates are free) at most ``speed`` m/s. None: no restriction."""
    if speed is None:
        return None
    names = robot.model.input_names
    ok = np.ones(len(inputs), dtype=bool)
    for q, name in enumerate(names):
        if name.startswith("v"):
            ok &= np.abs(inputs[:, q]) <= speed + 1e-12
    return ok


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
    hits = sat[x1 + 1, y1 + 1] - sat[x0, y1 + 1] - sat[x1 + 1, y0] + sat[x0, y0]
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
    for k in range(K - 1, -1, -1):
        park_ok[k] = park_ok[k + 1] & target & ~forb[k][ci, cj]
    static_act = np.where(vinf[cells] > 0, best[cells], PARK).astype(np.int64)
    h = cells % nk
    moving = static_act >= 0
    static_succ = np.zeros((L, 6), dtype=np.int32)
    static_check = np.zeros((L, 4), dtype=np.int32)
    static_succ[moving] = succ_full[h[moving], static_act[moving]]
    static_check[moving] = check_full[h[moving], static_act[moving]]
    # per layer: obstacles + forbidden cells as a summed-area table; the full game only on reachable cells
    obst = setup.obstacles
    sats = np.zeros((max(K, 1), nx + 1, ny + 1), dtype=np.int32)
    for k in range(K):
        np.cumsum(np.cumsum(obst | forb[k], axis=0, dtype=np.int32), axis=1, out=sats[k, 1:, 1:])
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
        _layer(V[k + 1], V[k], A[k], order, cells, local_of, park_ok[k], forb[k], sats[k], sl[0], sl[1], sl[2],
               sl[3], static_act, static_succ, static_check, layer_mode, k > 0, (nx, ny, nk), periodic_k)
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

    rows = _forward(grid, setup.stencils, start_cell, policy)
    return rows


# -------------------------------------------------------------------------------------------- compaction
@nb.njit(cache=True)
def _compact_step(cur, vinf, best, slot_ptr, slot_input, slot_succ, slot_check, succ_full, sat, shape3, periodic_k):
    """One step of ``compact_policy``: per cell of ``cur``, the input of C(x) (a slot whose move is clear with
    every successor of smaller static value) whose successor box centre is nearest, in the infinity norm,
    to the mean of the centres under ``best`` (lowest input index on ties); ``best`` where C(x) is empty."""
    nx, ny, nk = shape3
    L = cur.shape[0]
    gx = 0.0
    gy = 0.0
    for r in range(L):
        c = cur[r]
        s = succ_full[c % nk, best[c]]
        gx += c // (nk * ny) + 0.5 * (s[0] + s[1])
        gy += (c // nk) % ny + 0.5 * (s[2] + s[3])
    gx /= L
    gy /= L
    choice = np.empty(L, dtype=np.int64)
    for r in range(L):
        c = cur[r]
        h = c % nk
        j = (c // nk) % ny
        i = c // (nk * ny)
        pick = best[c]
        nearest = np.inf
        for sl in range(slot_ptr[h], slot_ptr[h + 1]):
            sc = slot_succ[sl]
            d = max(abs(i + 0.5 * (sc[0] + sc[1]) - gx), abs(j + 0.5 * (sc[2] + sc[3]) - gy))
            if d > nearest or (d == nearest and slot_input[sl] > pick):
                continue
            if _move_worst(i, j, h, sc, slot_check[sl], sat, vinf, cur, False, shape3, periodic_k, vinf[c]) >= 0:
                nearest = d
                pick = slot_input[sl]
        choice[r] = pick
    return choice


def compact_policy(setup: GameSetup, static, starts, obstacles_sat, max_steps: int = 10_000):
    """A static policy with a narrow closed loop: from ``starts`` forward, every cell of a step picks, among
    its inputs of the permissive controller C(x) (successors all of smaller value, so the values still rank
    every run), the one whose successors land nearest to where the step's cells go on average under
    ``best``: leading cells slow down, trailing and straying ones catch up, and the tube contracts.
    Returns a copy of ``best`` changed only on the cells visited. A narrow tube leaves room to pass."""
    vinf, best = static
    best = best.copy()
    grid = setup.grid
    nx, ny, nk = grid.shape3
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    ptr, inp, ssucc, schk = setup.slots
    succ_full = setup.stencils.succ.astype(np.int64)
    done = np.zeros(len(vinf), dtype=bool)
    cur = np.unique(np.asarray(starts, dtype=np.int64))
    for _ in range(max_steps):
        cur = cur[(vinf[cur] > 0) & ~done[cur]]
        if not len(cur):
            break
        choice = _compact_step(cur, vinf, best, ptr, inp, ssucc, schk, succ_full, obstacles_sat, (nx, ny, nk),
                               periodic_k)
        best[cur] = choice
        done[cur] = True
        _, out = expand_successors(cur, choice.astype(np.int64), succ_full, grid.shape3, periodic_k)
        cur = np.unique(out[out >= 0])
    return best
