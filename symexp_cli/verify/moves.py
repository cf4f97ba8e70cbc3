"""The joint verifier's own view of one robot's moves (DESIGN section 4): every (cell, input) pair a joint
controller file uses, recomputed from the model with the verifier's reach and sweep boxes (``verify.reach``),
the grid cell rule and the map (``verify.controller.obstacle_cells_direct``). Shares no code with the composition."""

from __future__ import annotations

import numba as nb
import numpy as np

from ..robots.robot import robot_config_from_dict
from ..symbolic.grid import Grid
from . import reach as verify_reach
from .controller import box_blocked, heading_cell, obstacle_cells_direct, sweep_cells

# Why a pair is inadmissible (the ``reason`` codes of ``pair_successors``).
PAIR_REASONS = {1: "the input is not one of the robot's inputs or outside its bounds",
                2: "its successor box leaves the grid",
                3: "the cell, its successor box or their hull meets an obstacle",
                4: "a successor cell is outside the robot's universe (no table there)",
                6: "a park input must be the zero input of a model that stays put under it"}


class RobotMoves:
    """The verifier's view of one robot: grid, obstacles, universe cells and the moves used on them."""

    def __init__(self, part, occ_map):
        self.part = part
        self.robot = robot_config_from_dict(part.model)
        self.grid = Grid(lower=part.lower, eta=part.eta, shape=part.shape, periodic=part.periodic)
        self.nx, self.ny, self.nk = self.grid.shape3
        self.periodic_k = bool(self.grid.ndim > 2 and self.grid.periodic[2])
        self.obstacles = obstacle_cells_direct(occ_map, self.grid, self.robot.radius)
        flat = part.cells
        self.k = flat % self.nk
        self.j = (flat // self.nk) % self.ny
        self.i = flat // (self.nk * self.ny)
        self.local_of = np.full(self.nx * self.ny * self.nk, -1, dtype=np.int64)
        self.local_of[flat] = np.arange(len(flat))
        self.center = np.stack([self.grid.lower[0] + (self.i + 0.5) * self.grid.eta[0],
                                self.grid.lower[1] + (self.j + 0.5) * self.grid.eta[1]], axis=1)


def pair_successors(rb: RobotMoves, loc: np.ndarray, inp: np.ndarray):
    """Recompute every (cell, input) pair's successors from the model: returns ``(ok, reason, sp, succ,
    hull)``; ``succ`` local cells in CSR ``sp``; ``hull`` the closed world box (x0, x1, y0, y1) of every
    position between the samples."""
    part, grid = rb.part, rb.grid
    n = len(loc)
    ok = np.ones(n, dtype=bool)
    reason = np.zeros(n, dtype=np.int64)
    idx = np.stack([rb.i[loc], rb.j[loc]] + ([rb.k[loc]] if grid.ndim > 2 else []), axis=1)
    park = (part.goal_kind == "park") & part.goal[loc] & (inp == part.park_input)
    u = part.inputs[np.maximum(inp, 0)]
    bounds = np.ones(n, dtype=bool)
    for q, axis in enumerate(rb.robot.input_axes):
        bounds &= (u[:, q] >= axis.min() - 1e-9) & (u[:, q] <= axis.max() + 1e-9)
    bad = (inp < 0) | (inp >= len(part.inputs)) | ~bounds
    ok &= ~bad
    reason[bad] = 1
    lo, hi = grid.cell_box(idx)
    name, tau, w = rb.robot.model.name, rb.robot.sampling_time, rb.robot.disturbance
    rlo, rhi = verify_reach.reach_box(name, lo, hi, u, tau, w)
    s_first, s_last = sweep_cells(name, grid, idx, lo, hi, u, tau, w)
    first = np.floor((rlo - grid.lower) / grid.eta).astype(np.int64)
    last = np.maximum(np.ceil((rhi - grid.lower) / grid.eta).astype(np.int64) - 1, first)
    if park.any():
        zero = np.all(np.abs(part.inputs[part.park_input]) < 1e-12)
        centre = rb.grid.cell_center(idx[park])
        # the nominal end point of the zero input, without disturbance: all three models' flows are constant
        # under it, so "stays put" at the sample means at every time of the step
        still_lo, still_hi = verify_reach.reach_box(name, centre, centre, np.zeros((len(centre), 2)), tau, 0.0)
        moved = np.maximum(np.abs(still_lo - centre), np.abs(still_hi - centre))[:, :2] - verify_reach.ROUND_OUT
        if not zero or np.abs(moved).max(initial=0.0) > 1e-12:
            ok[park] = False
            reason[park] = 6
        first[park] = idx[park]
        last[park] = idx[park]
        s_first[park] = idx[park, :2]
        s_last[park] = idx[park, :2]
    if grid.ndim == 2:
        first = np.concatenate([first, np.zeros((n, 1), np.int64)], axis=1)
        last = np.concatenate([last, np.zeros((n, 1), np.int64)], axis=1)
        cell_k = np.zeros(n, np.int64)
    else:
        cell_k = idx[:, 2]
    outside = (first[:, 0] < 0) | (last[:, 0] >= rb.nx) | (first[:, 1] < 0) | (last[:, 1] >= rb.ny)
    if not rb.periodic_k:
        outside |= (first[:, 2] < 0) | (last[:, 2] >= rb.nk)
    reason[ok & outside] = 2
    ok &= ~outside
    # every position between the samples: the cell, the successor box and the sweep box (the arc's bulge)
    hx0 = np.minimum(np.minimum(first[:, 0], idx[:, 0]), s_first[:, 0])
    hx1 = np.maximum(np.maximum(last[:, 0], idx[:, 0]), s_last[:, 0])
    hy0 = np.minimum(np.minimum(first[:, 1], idx[:, 1]), s_first[:, 1])
    hy1 = np.maximum(np.maximum(last[:, 1], idx[:, 1]), s_last[:, 1])
    if part.intersample:  # obstacles too between the samples
        box = np.stack([hx0, hx1, hy0, hy1], axis=1)
    else:
        box = np.stack([first[:, 0], last[:, 0], first[:, 1], last[:, 1]], axis=1)
    sp, succ, code = _enumerate(first, last, box, idx[:, :2], cell_k, ok, rb.obstacles, rb.local_of,
                                rb.nx, rb.ny, rb.nk, rb.periodic_k)
    bad = (code > 0) & ok
    reason[bad] = code[bad]
    ok &= code == 0
    eta = grid.eta
    hull = np.stack([grid.lower[0] + hx0 * eta[0], grid.lower[0] + (hx1 + 1) * eta[0],
                     grid.lower[1] + hy0 * eta[1], grid.lower[1] + (hy1 + 1) * eta[1]], axis=1)
    return ok, reason, sp, succ, hull


@nb.njit(cache=True)
def _enumerate(first, last, box, cell, cell_k, ok, obstacles, local_of, nx, ny, nk, periodic_k):
    """Successor local cells of each pair (CSR) and a code: 3 obstacle, 4 successor outside the universe."""
    n = first.shape[0]
    sp = np.zeros(n + 1, dtype=np.int64)
    code = np.zeros(n, dtype=np.int64)
    for p in range(n):
        count = 0
        if ok[p]:
            span = last[p, 2] - first[p, 2] + 1
            if span > nk:
                span = nk
            count = (last[p, 0] - first[p, 0] + 1) * (last[p, 1] - first[p, 1] + 1) * span
        sp[p + 1] = sp[p] + count
    succ = np.full(sp[n], -1, dtype=np.int64)
    for p in range(n):
        if not ok[p]:
            continue
        if obstacles[cell[p, 0], cell[p, 1]]:
            code[p] = 3
            continue
        if box_blocked(obstacles, box[p, 0], box[p, 1], box[p, 2], box[p, 3]):
            code[p] = 3
            continue
        span = min(last[p, 2] - first[p, 2] + 1, nk)
        t = sp[p]
        for a in range(first[p, 0], last[p, 0] + 1):
            for b in range(first[p, 1], last[p, 1] + 1):
                for s in range(span):
                    loc = local_of[(a * ny + b) * nk + heading_cell(first[p, 2], s, nk, periodic_k)]
                    if loc < 0:
                        code[p] = 4
                    succ[t] = loc
                    t += 1
    return sp, succ, code
