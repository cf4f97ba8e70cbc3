"""The transition relation of one robot's abstraction as numba kernels read it (paper Definition 3.3; the
existence rule of ``abstraction``): a *slot* is one pruned (heading cell, input) stencil, and a transition
(cell, slot) exists iff its successor box lies in the grid and its checked box (with inter-sample safety the
sweep box too) meets no obstacle. Cells are flat indices in C order over ``grid.shape3``.

A kernel decodes its cell once (``cell_ijk``) and asks ``transition_range`` for each slot of its heading
cell: that is the per-cell lead-in of the kernels of ``robot_moves``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from .abstraction import prune_stencils, successor_stencils, summed_area_table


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
    return tr.sat[x1 + 1, y1 + 1] - tr.sat[x0, y1 + 1] - tr.sat[x1 + 1, y0] + tr.sat[x0, y0] == 0


@nb.njit(cache=True, inline="always")
def transition_range(tr, i, j, k, s, values, lo_hi):
    """The lead-in of every per-cell kernel: does (cell ``(i, j, k)``, slot ``s``) exist? If so, ``lo_hi`` is
    the min and max of ``values`` (a flat grid array) over its successors and the result their count (else 0).
    A kernel decodes its cell once (``cell_ijk``) and calls this for each slot of its heading cell. (The
    successor loop is ``successors``' own, without its buffer: this is the hottest loop of ``robot_moves``,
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
