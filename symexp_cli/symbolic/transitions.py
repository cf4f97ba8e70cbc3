"""The transition relation of one robot's abstraction as numba kernels read it (paper Definition 3.3; the
existence rule of ``symbolic.abstraction``): a *slot* is one pruned (heading cell, input) stencil, and a transition
(cell, slot) exists iff its successor box lies in the grid and its checked box (with inter-sample safety the
sweep box too) meets no obstacle. Cells are flat indices in C order over ``grid.shape3``.

A kernel decodes its cell once (``cell_ijk``) and asks ``transition_range`` for each slot of its heading
cell: that is the per-cell lead-in of the kernels of ``composition.controlled_robot``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from ..maps.raster import box_sum, summed_area_table
from .abstraction import Stencils, prune_stencils, successor_stencils


def hull_offsets(stencils: Stencils) -> np.ndarray:
    """Per (heading cell, input): cell offsets ``(x0, x1, y0, y1)`` of the hull of a move: every position the
    robot may truly be in during the step (the stencil's check box: the source cell, grown by the
    localization error if there is one, the successor box and the positions between the samples) and the
    source cell itself. Without a localization error the check box holds the successor box."""
    c = stencils.check.astype(np.int64)
    return np.stack([np.minimum(c[..., 0], 0), np.maximum(c[..., 1], 0),
                     np.minimum(c[..., 2], 0), np.maximum(c[..., 3], 0)], axis=-1)


def hull_cells(shape3, cells: np.ndarray, actions: np.ndarray, hoff: np.ndarray, park_off=None):
    """``(i, j, off)``: the position cell of each row and its move's hull offsets (``hull_offsets``;
    ``park_off`` when parked, default the cell itself), ``off`` ``(R, 4)`` = ``[di_lo, di_hi, dj_lo, dj_hi]``."""
    nx, ny, nk = shape3
    h = cells % nk
    j = (cells // nk) % ny
    i = cells // (nk * ny)
    off = np.zeros((len(cells), 4), dtype=np.int64)
    moving = actions >= 0
    off[moving] = hoff[h[moving], actions[moving]]
    if park_off is not None:
        off[~moving] = np.asarray(park_off, dtype=np.int64)
    return i, j, off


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


class Transitions(NamedTuple):
    """A robot's abstraction as the move kernels read it. A *slot* is one pruned (heading cell, input)
    stencil; the slots of heading cell ``k`` are ``k_ptr[k]:k_ptr[k+1]``."""

    k_ptr: np.ndarray
    """int64 ``(nk + 1,)``: CSR of the slots per heading cell."""
    succ: np.ndarray
    """int64 ``(S, 6)``: successor offsets of each slot, ``Stencils.succ``."""
    check: np.ndarray
    """int64 ``(S, 4)``: position offsets that must be obstacle-free, ``Stencils.check``."""
    input: np.ndarray
    """int64 ``(S,)``: the input (row of the controller's ``inputs``) of each slot."""
    sat: np.ndarray
    """int64 ``(nx + 1, ny + 1)``: summed-area table of ``obstacles``."""
    obstacles: np.ndarray
    """bool ``(nx, ny)``: blocked position cells."""
    ny: int
    nk: int
    periodic_k: bool


@nb.njit(cache=True, inline="always")
def cell_ijk(c, ny, nk):
    """Grid indices ``(i, j, k)`` of flat cell ``c``."""
    return c // (nk * ny), (c // nk) % ny, c % nk


@nb.njit(cache=True, inline="always")
def successor_count(tr, s):
    """How many successor cells slot ``s`` has."""
    span = min(tr.succ[s, 5] - tr.succ[s, 4] + 1, tr.nk)
    return (tr.succ[s, 1] - tr.succ[s, 0] + 1) * (tr.succ[s, 3] - tr.succ[s, 2] + 1) * span


@nb.njit(cache=True, inline="always")
def successors(tr, i, j, k, s, out):
    """Write the flat successor cells of (cell ``(i, j, k)``, slot ``s``) to ``out``; returns their count."""
    span = min(tr.succ[s, 5] - tr.succ[s, 4] + 1, tr.nk)
    q = 0
    for a in range(i + tr.succ[s, 0], i + tr.succ[s, 1] + 1):
        for b in range(j + tr.succ[s, 2], j + tr.succ[s, 3] + 1):
            for t in range(span):
                kk = k + tr.succ[s, 4] + t
                if tr.periodic_k:
                    kk %= tr.nk
                out[q] = (a * tr.ny + b) * tr.nk + kk
                q += 1
    return q


@nb.njit(cache=True, inline="always")
def transition_exists(tr, i, j, k, s):
    """Does the transition (cell ``(i, j, k)``, slot ``s``) exist (successors in the grid, checked box
    obstacle-free)?"""
    nx, ny = tr.obstacles.shape
    if tr.obstacles[i, j]:
        return False
    x0 = i + tr.check[s, 0]
    x1 = i + tr.check[s, 1]
    y0 = j + tr.check[s, 2]
    y1 = j + tr.check[s, 3]
    if x0 < 0 or y0 < 0 or x1 >= nx or y1 >= ny:
        return False
    if i + tr.succ[s, 0] < 0 or i + tr.succ[s, 1] >= nx or j + tr.succ[s, 2] < 0 or j + tr.succ[s, 3] >= ny:
        return False
    if not tr.periodic_k and (k + tr.succ[s, 4] < 0 or k + tr.succ[s, 5] >= tr.nk):
        return False
    return box_sum(tr.sat, x0, x1, y0, y1) == 0


@nb.njit(cache=True, inline="always")
def transition_range(tr, i, j, k, s, values, lo_hi):
    """The lead-in of every per-cell kernel: does (cell ``(i, j, k)``, slot ``s``) exist? If so, ``lo_hi`` is
    the min and max of ``values`` (a flat grid array) over its successors and the result their count (else 0).
    A kernel decodes its cell once (``cell_ijk``) and calls this for each slot of its heading cell. (The
    successor loop is ``successors``' own, without its buffer: this is the hottest loop of ``composition.controlled_robot``,
    about 15% faster so.)"""
    if not transition_exists(tr, i, j, k, s):
        return 0
    span = min(tr.succ[s, 5] - tr.succ[s, 4] + 1, tr.nk)
    lo = np.int64(2 ** 40)
    hi = np.int64(-(2 ** 40))
    for a in range(i + tr.succ[s, 0], i + tr.succ[s, 1] + 1):
        for b in range(j + tr.succ[s, 2], j + tr.succ[s, 3] + 1):
            for t in range(span):
                kk = k + tr.succ[s, 4] + t
                if tr.periodic_k:
                    kk %= tr.nk
                v = values[(a * tr.ny + b) * tr.nk + kk]
                if v < lo:
                    lo = v
                if v > hi:
                    hi = v
    lo_hi[0] = lo
    lo_hi[1] = hi
    return successor_count(tr, s)


@nb.njit(cache=True)
def successor_buffer(tr):
    """Room for the successors of any slot."""
    most = 1
    for s in range(tr.succ.shape[0]):
        most = max(most, successor_count(tr, s))
    return np.empty(most, dtype=np.int64)


def pruned_transitions(robot, grid, inputs: np.ndarray, obstacles: np.ndarray, intersample: bool, method: str):
    """The pruned abstraction of ``robot`` on ``grid`` with position cells ``obstacles`` (bool ``(nx, ny)``)
    blocked: ``(Transitions, Stencils)``."""
    nx, ny, nk = grid.shape3
    stencils = successor_stencils(robot, grid, inputs, intersample=intersample, method=method)
    ptr, kept = prune_stencils(stencils, nk)
    slot_k = np.repeat(np.arange(nk), np.diff(ptr))
    tr = Transitions(k_ptr=ptr, succ=stencils.succ[slot_k, kept].astype(np.int64),
                     check=stencils.check[slot_k, kept].astype(np.int64), input=kept.astype(np.int64),
                     sat=summed_area_table(obstacles), obstacles=obstacles, ny=int(ny), nk=int(nk),
                     periodic_k=bool(grid.ndim > 2 and grid.periodic[2]))
    return tr, stencils
