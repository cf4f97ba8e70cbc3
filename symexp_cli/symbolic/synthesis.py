"""Reach controllers for one robot (paper section III-B, Theorem 3.6; DESIGN section 3).

``synthesize`` solves the reach game on the symbolic model of ``symbolic.abstraction``: the least fixed point
``value(x) = 1 + min_u max_{x' in F(x, u)} value(x')`` (worst-case steps to the target; 0 in the target,
-1 outside the winning domain), with one minimising ``best_input`` per cell. The permissive controller
``C(x) = {u : every successor has a smaller value}`` is a ranking-function controller, so every closed-loop
run from the domain reaches the target; it is recomputed from ``value`` on demand and never stored.

The fixed point is a breadth-first search backwards from the target with one counter per (cell, kept input):
the number of its successors that are not yet winning. When a cell wins at value v, the counters of its
predecessors are decremented; a counter reaching zero makes its cell win at v + 1 (BFS order makes that the
minimum). Work is proportional to the number of transitions, and no transition is ever stored: predecessors
are enumerated from the stencils. Counters are laid out ``(i, j, slot)``: the slots of neighbouring heading
cells are neighbours, so the counters one popped cell decrements (its predecessor cells under the slots of a few
headings) lie in a few cache lines, which makes the fixed point about twice as fast as ``(slot, i, j)``. The
kernels are compiled ahead of time where ``symexp warmup`` built them (``aot``), and the time to get them
ready is the controller's ``stats["startup_s"]``, apart from ``abstraction_s``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .. import aot, budget
from ..maps.raster import box_sum, summed_area_table
from ..provenance import peak_rss_mb
from .abstraction import (all_stencil_slots, localization_of, obstacle_cells, prune_stencils, successor_stencils,
                          target_mask)
from .grid import Grid, grid_for_robot

_SENTINEL = np.iinfo(np.uint16).max


@dataclass
class ReachController:
    """A solved reach game: ``value`` and ``best_input`` over ``grid`` (shape ``grid.shape``)."""

    robot: object
    grid: Grid
    target: tuple[float, float, float, float]
    value: np.ndarray
    best_input: np.ndarray
    inputs: np.ndarray
    intersample: bool
    method: str
    map_digest: str
    stats: dict = field(default_factory=dict)

    @property
    def winning_cells(self) -> int:
        return int((self.value >= 0).sum())


@aot.ahead_of_time("u2[:, :, ::1](b1[:, ::1], i8[:, ::1], b1[:, :, ::1], b1, i4[::1], i4[:, ::1], i4[:, ::1])")
@nb.njit(cache=True)
def _init_counters(obstacles, sat, target, periodic_k, slot_k, succ, check):
    """Counter per (i, j, slot): successor count if the transition exists, else the sentinel."""
    nx, ny = obstacles.shape
    nslots = slot_k.shape[0]
    nk = target.shape[2]
    counters = np.full((nx, ny, nslots), _SENTINEL, dtype=np.uint16)
    volume = (succ[:, 1] - succ[:, 0] + 1) * (succ[:, 3] - succ[:, 2] + 1) * (succ[:, 5] - succ[:, 4] + 1)
    for i in range(nx):
        for j in range(ny):
            if obstacles[i, j]:
                continue
            for s in range(nslots):
                k = slot_k[s]
                if target[i, j, k] or not (periodic_k or (k + succ[s, 4] >= 0 and k + succ[s, 5] < nk)):
                    continue
                x0, x1, y0, y1 = i + check[s, 0], i + check[s, 1], j + check[s, 2], j + check[s, 3]
                if x0 >= 0 and x1 < nx and y0 >= 0 and y1 < ny and box_sum(sat, x0, x1, y0, y1) == 0:
                    counters[i, j, s] = volume[s]
    return counters


@aot.ahead_of_time("UniTuple(i8, 2)(u2[:, :, ::1], i4[::1], i4[::1], i8[::1], i8, i8, i8, UniTuple(i8, 3), b1, "
                   "i4[::1], i4[:, ::1], i8[::1], i4[::1], i8, i8)")
@nb.njit(cache=True)
def _reach_fixed_point(counters, value, best, queue, head, tail, max_pops, shape3, periodic_k, slot_input, succ,
                       pred_ptr, pred_slot, dmin, dmax):
    """Backward BFS from the cells already queued; pops at most ``max_pops`` cells, returns (head, tail).

    ``value``/``best`` are flat ``(nx*ny*nk)`` arrays (cell ``(i, j, k)`` at ``(i*ny + j)*nk + k``), updated in
    place; ``queue[head:tail]`` holds the cells whose value is final but whose predecessors are not yet done.
    """
    nx, ny, nk = shape3
    nd = dmax - dmin + 1
    stop = min(tail, head + max_pops) if max_pops > 0 else tail
    while head < tail and (max_pops <= 0 or head < stop):
        c = queue[head]
        head += 1
        v = value[c] + 1
        k = c % nk
        ij = c // nk
        j = ij % ny
        i = ij // ny
        for d in range(dmin, dmax + 1):
            kp = k - d
            if periodic_k:
                kp %= nk
            elif kp < 0 or kp >= nk:
                continue
            row = kp * nd + (d - dmin)
            for p in range(pred_ptr[row], pred_ptr[row + 1]):
                s = pred_slot[p]
                ax, bx, ay, by = succ[s, 0], succ[s, 1], succ[s, 2], succ[s, 3]
                pi_lo = max(i - bx, 0)
                pi_hi = min(i - ax, nx - 1)
                pj_lo = max(j - by, 0)
                pj_hi = min(j - ay, ny - 1)
                for pi in range(pi_lo, pi_hi + 1):
                    for pj in range(pj_lo, pj_hi + 1):
                        cnt = counters[pi, pj, s]
                        if cnt == _SENTINEL or cnt == 0:
                            continue
                        cnt -= 1
                        counters[pi, pj, s] = cnt
                        if cnt == 0:
                            pc = (pi * ny + pj) * nk + kp
                            if value[pc] < 0:
                                value[pc] = v
                                best[pc] = slot_input[s]
                                queue[tail] = pc
                                tail += 1
    return head, tail


def _predecessor_index(slot_k, succ, nk, periodic_k):
    """CSR over (source heading kp, heading offset d): the slots of kp whose heading range contains d."""
    dmin = int(succ[:, 4].min())
    dmax = int(succ[:, 5].max())
    nd = dmax - dmin + 1
    rows = []
    for s in range(len(slot_k)):
        for d in range(int(succ[s, 4]), int(succ[s, 5]) + 1):
            rows.append((int(slot_k[s]) * nd + (d - dmin), s))
    rows.sort()
    ptr = np.zeros(nk * nd + 1, dtype=np.int64)
    slots = np.empty(len(rows), dtype=np.int32)
    for n, (row, s) in enumerate(rows):
        ptr[row + 1] += 1
        slots[n] = s
    return np.cumsum(ptr), slots, dmin, dmax


def synthesize(occ_map, robot, target, grid: Grid | None = None, intersample: bool = True, prune: bool = True,
               method: str | None = None, inputs: np.ndarray | None = None, progress=None,
               extra_obstacles: np.ndarray | None = None) -> ReachController:
    """Solve the reach game for ``robot`` on ``occ_map`` towards the position box ``target``.

    ``target`` is ``(xmin, xmax, ymin, ymax)`` in world metres (any heading). The grid defaults to the known
    free space's bounding box plus one cell (``symbolic.grid.grid_for_robot``). ``prune=False`` keeps every stencil
    (same values, slower; used to test that pruning is exact). ``progress(done, total)``, if given, is called
    as the fixed point settles cells (``total`` is the number of obstacle-free cells, an upper bound).
    ``extra_obstacles``: bool ``(nx, ny)`` position cells of ``grid`` that count as obstacles too (the cells
    other robots reserve for ever, ``reservations.tubes``); adding obstacles only removes transitions, so the
    controller stays sound on the map alone.
    """
    method = method or robot.reach
    inputs = robot.inputs if inputs is None else np.asarray(inputs, dtype=float)
    startup_s = aot.prepare(__package__)  # the kernels' load is start-up, not abstraction
    t0 = time.perf_counter()
    if grid is None:
        grid = grid_for_map(occ_map, robot)
    nx, ny, nk = grid.shape3
    what = f"synthesis on a {nx} x {ny} x {nk} grid with {len(inputs)} inputs"
    budget.check(budget.estimate_abstraction(nx, ny, nk, len(inputs)), what)
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    obstacles = obstacle_cells(occ_map, grid, robot.radius)
    if extra_obstacles is not None:
        obstacles = obstacles | np.asarray(extra_obstacles, dtype=bool)

    sat = summed_area_table(obstacles)
    tmask = target_mask(grid, target, obstacles, e=localization_of(robot, grid))
    stencils = successor_stencils(robot, grid, inputs, intersample=intersample, method=method)
    if prune:
        ptr, kept = prune_stencils(stencils, nk)
    else:
        ptr, kept = all_stencil_slots(nk, len(inputs))
    budget.check(budget.estimate_synthesis(nx, ny, nk, len(inputs), len(kept)), what)
    slot_k = np.repeat(np.arange(nk, dtype=np.int32), np.diff(ptr))
    succ = stencils.succ[slot_k, kept]
    check = stencils.check[slot_k, kept]
    volume = (succ[:, 1] - succ[:, 0] + 1) * (succ[:, 3] - succ[:, 2] + 1) * (succ[:, 5] - succ[:, 4] + 1)
    if volume.max(initial=0) >= _SENTINEL:
        raise ValueError("a successor box covers more than 65534 cells; use a coarser grid")
    pred_ptr, pred_slot, dmin, dmax = _predecessor_index(slot_k, succ, nk, periodic_k)
    counters = _init_counters(obstacles, sat, tmask, periodic_k, slot_k, succ, check)
    t1 = time.perf_counter()
    value = np.full(grid.size, -1, dtype=np.int32)
    best = np.full(grid.size, -1, dtype=np.int32)
    queue = np.empty(grid.size, dtype=np.int64)
    seeds = np.flatnonzero(tmask.reshape(-1))
    value[seeds] = 0
    queue[: len(seeds)] = seeds
    head, tail = 0, len(seeds)
    free_cells = int((~obstacles).sum()) * nk
    chunk = 0 if progress is None else 100_000
    while head < tail:
        head, tail = _reach_fixed_point(counters, value, best, queue, head, tail, chunk, (nx, ny, nk), periodic_k,
                                        kept, succ, pred_ptr, pred_slot, dmin, dmax)
        if progress is not None:
            progress(head, free_cells)
    if progress is not None:
        progress(free_cells, free_cells)
    t2 = time.perf_counter()
    del counters
    value = value.reshape(grid.shape)
    best = best.reshape(grid.shape)
    stats = {
        "cells": int(grid.size),
        "grid_shape": list(grid.shape),
        "inputs": int(len(inputs)),
        "inputs_after_pruning": int(len(kept)),
        "inputs_after_pruning_per_heading": [int(n) for n in (int(np.diff(ptr).min()), int(np.diff(ptr).max()))],
        "obstacle_cells": int(obstacles.sum() * nk),
        "target_cells": int(tmask.sum()),
        "winning_cells": int((value >= 0).sum()),
        "max_value": int(value.max()),
        "startup_s": round(startup_s, 4),
        "abstraction_s": round(t1 - t0, 4),
        "synthesis_s": round(t2 - t1, 4),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }
    return ReachController(robot=robot, grid=grid, target=tuple(float(t) for t in target), value=value,
                           best_input=best, inputs=inputs, intersample=intersample, method=method,
                           map_digest=occ_map.digest, stats=stats)


def grid_for_map(occ_map, robot) -> Grid:
    """The robot's grid over the bounding box of the map's known free cells, plus one cell."""
    free = np.argwhere(np.asarray(occ_map.occ) == 0)
    res = float(occ_map.resolution)
    ox, oy = float(occ_map.origin[0]), float(occ_map.origin[1])
    if len(free) == 0:
        lo = np.array([ox, oy])
        hi = lo + res
    else:
        (r0, c0), (r1, c1) = free.min(axis=0), free.max(axis=0)
        lo = np.array([ox + c0 * res, oy + r0 * res])
        hi = np.array([ox + (c1 + 1) * res, oy + (r1 + 1) * res])
    return grid_for_robot(robot, lo, hi)
