"""Tube compaction: narrowing the tube of a robot's static closed loop (``tubes``).

Among the inputs of the controller ``C(x)`` (every successor of smaller value), each cell takes the one whose
successor box lands nearest to where the cell's step goes on average, so the tube stays narrow and leaves
room to the others. A compacted loop is used only if its own funnel keeps clear of the robots parked for
ever (``game.funnel_clear``): an earlier version let a narrowed loop reach a cell whose only move came
0.225 m from a parked robot (d = 0.326), which the verifier caught (``tests/fixtures/compaction_escape``)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ..symbolic.transitions import expand_successors
from .game import GameSetup, move_worst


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
            if move_worst(i, j, h, sc, slot_check[sl], sat, vinf, cur, False, shape3, periodic_k, vinf[c]) >= 0:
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
