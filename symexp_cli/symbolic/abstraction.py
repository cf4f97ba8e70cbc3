"""The symbolic model of one robot on a map (paper Definition 3.3, section II-D; README).

Nothing here stores the transition relation. It is described by three small pieces:

* ``obstacle_mask``: which position cells meet ``Obs_i = ((P_o u P_u) + [-r, r]^2) x O_i`` (unknown counts as
  obstacle, and so does everything outside the map), tested in O(1) per cell with a summed-area table.
* ``successor_stencils``: because the models have translation structure (see ``robots.models``), the successors of
  cell ``(i, j, k)`` under input ``u`` are ``(i, j, k)`` plus an offset box that depends only on ``(k, u)``.
  One stencil per (heading cell, input) replaces one reach computation per (cell, input).
* ``prune_stencils``: duplicate and dominated stencils are dropped per heading cell. An input whose successor
  box and checked cells contain another input's can never help: wherever it is valid the smaller one is valid
  too, and its successors are a subset, so the winning domain and the values are exactly the same without it.
  (Both boxes are compared: the arc's sweep box is not monotone in its successor box.)

A transition ``(cell, u)`` exists iff its successor box lies in the grid (else overflow) and meets no obstacle
cell; with inter-sample safety (default, beyond the paper) the model's sweep box (``robots.models.Model.sweep_box``:
every state between two sampling instants, the arc of the unicycle included) must be obstacle-free too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from .. import aot
from ..maps.raster import box_sums, summed_area_table
from .grid import Grid
from .reach import reach_box, sweep_box


def obstacle_cells(occ_map, grid: Grid, radius: float) -> np.ndarray:
    """Position cells ``(nx, ny)`` whose box meets the inflated obstacle set of the map.

    A map cell is a closed square of side ``resolution``; occupied and unknown cells, and everything outside
    the map, are obstacles, inflated by the box ``[-radius, radius]^2`` (the robot as a point mass, paper
    section II-D). Symbolic cells are half-open, so a cell meets an inflated square iff
    ``cell_lo <= square_hi`` and ``square_lo < cell_hi``.
    """
    occ = np.asarray(occ_map.occ)
    res = float(occ_map.resolution)
    ox, oy = float(occ_map.origin[0]), float(occ_map.origin[1])
    bad = occ != 0  # rows are y, columns are x
    table = summed_area_table(bad)
    rows, cols = bad.shape

    def index_range(lower, eta, count, origin, n_map):
        cell_lo = lower + eta * np.arange(count)
        cell_hi = cell_lo + eta
        # map cells c with  origin + c*res - r < cell_hi  and  origin + (c+1)*res + r >= cell_lo
        first = np.ceil((cell_lo - radius - origin) / res - 1.0).astype(np.int64)
        last = np.ceil((cell_hi + radius - origin) / res).astype(np.int64) - 1
        outside = (first < 0) | (last >= n_map)
        return np.clip(first, 0, n_map - 1), np.clip(last, 0, n_map - 1), outside

    c0, c1, out_x = index_range(grid.lower[0], grid.eta[0], grid.shape[0], ox, cols)
    r0, r1, out_y = index_range(grid.lower[1], grid.eta[1], grid.shape[1], oy, rows)
    counts = box_sums(table, r0[None, :], r1[None, :], c0[:, None], c1[:, None])  # (nx, ny): x is a column
    return (counts > 0) | out_x[:, None] | out_y[None, :]


def target_mask(grid: Grid, box, obstacles: np.ndarray, heading=None, e=None) -> np.ndarray:
    """Cells ``(nx, ny, nk)`` wholly inside the target box ``(xmin, xmax, ymin, ymax)`` and obstacle-free.

    A cell is in the target only if every state of it is, so reaching the cell means reaching the set.
    ``heading`` is an optional ``(min, max)`` interval; by default any heading is in the target. With a
    localization error ``e`` (per dimension) the cell grown by ``e`` must be inside and obstacle-free: an
    estimate in the cell then puts the true state in the target.
    """
    nx, ny, nk = grid.shape3
    e = np.zeros(grid.ndim) if e is None else np.asarray(e, dtype=float)
    xmin, xmax, ymin, ymax = (float(b) for b in box)
    xmin, xmax, ymin, ymax = xmin + e[0], xmax - e[0], ymin + e[1], ymax - e[1]
    if heading is not None and grid.ndim > 2:
        heading = (heading[0] + e[2], heading[1] - e[2])
    obstacles = grown_obstacles(obstacles, grid, e)

    def inside(q, lo, hi):
        cell_lo = grid.lower[q] + grid.eta[q] * np.arange(grid.shape3[q])
        return (cell_lo >= lo - 1e-12) & (cell_lo + grid.eta[q] <= hi + 1e-12)

    mask = inside(0, xmin, xmax)[:, None, None] & inside(1, ymin, ymax)[None, :, None]
    if heading is not None and grid.ndim > 2:
        mask = mask & inside(2, heading[0], heading[1])[None, None, :]
    else:
        mask = np.broadcast_to(mask, (nx, ny, nk))
    return mask & ~obstacles[:, :, None]


def localization_of(robot, grid: Grid) -> np.ndarray:
    """The robot's localization error bound per dimension of ``grid`` (``robots.robot.RobotConfig``; 0 for a
    robot configuration without one)."""
    e = np.zeros(grid.ndim)
    bound = np.asarray(getattr(robot, "localization_error", np.zeros(grid.ndim)), dtype=float)
    e[: min(grid.ndim, len(bound))] = bound[: grid.ndim]
    return e


def localization_step_of(robot, grid: Grid) -> np.ndarray:
    """The largest change of the robot's estimate error between two samples, per grid dimension
    (``RobotConfig.localization_step``: twice the error bound unless the robot file bounds its rate)."""
    m = np.zeros(grid.ndim)
    step = getattr(robot, "localization_step", None)
    if step is not None:
        step = np.asarray(step, dtype=float)
        m[: min(grid.ndim, len(step))] = step[: grid.ndim]
    return m


def grown_cell_offsets(grid: Grid, e) -> np.ndarray:
    """Position cell offsets ``(x0, x1, y0, y1)`` of the cells meeting a cell grown by the error ``e``: where
    the robot may truly be while its estimate is in the cell (half-open cells: a grown face that lands on a
    cell boundary does not reach over it). ``(0, 0, 0, 0)`` for ``e = 0``."""
    out = np.zeros(4, dtype=np.int64)
    for q in range(2):
        out[2 * q] = int(np.floor(-e[q] / grid.eta[q]))
        out[2 * q + 1] = int(np.ceil((grid.eta[q] + e[q]) / grid.eta[q])) - 1
    return out


def _cells_of(lo, hi, grid: Grid) -> np.ndarray:
    """Position cell offsets ``(N, 4)`` covering boxes ``[lo, hi]`` given relative to the cell at the origin."""
    out = np.zeros((len(lo), 4), dtype=np.int64)
    for q in range(2):
        out[:, 2 * q] = np.floor(lo[:, q] / grid.eta[q])
        out[:, 2 * q + 1] = np.maximum(np.ceil(hi[:, q] / grid.eta[q]) - 1, out[:, 2 * q])
    return out


def grown_obstacles(obstacles: np.ndarray, grid: Grid, e) -> np.ndarray:
    """Position cells ``(nx, ny)`` whose cell grown by the error ``e`` meets an obstacle cell (or leaves the
    grid): where a robot whose estimate is in the cell may truly be in an obstacle."""
    x0, x1, y0, y1 = grown_cell_offsets(grid, e)
    if x0 == x1 == y0 == y1 == 0:
        return obstacles
    nx, ny = obstacles.shape
    sat = summed_area_table(obstacles)
    i, j = np.arange(nx), np.arange(ny)
    a0, a1 = np.clip(i + x0, 0, nx - 1), np.clip(i + x1, 0, nx - 1)
    b0, b1 = np.clip(j + y0, 0, ny - 1), np.clip(j + y1, 0, ny - 1)
    hits = box_sums(sat, a0[:, None], a1[:, None], b0[None, :], b1[None, :])
    outside = ((i + x0 < 0) | (i + x1 >= nx))[:, None] | ((j + y0 < 0) | (j + y1 >= ny))[None, :]
    return (hits > 0) | outside


@dataclass(frozen=True)
class Stencils:
    """Successor offsets per (heading cell, input).

    ``succ[k, u] = (ax, bx, ay, by, ak, bk)``: successors of ``(i, j, k)`` are cells ``i+ax..i+bx``,
    ``j+ay..j+by`` and headings ``k+ak..k+bk`` (wrapped; a range covering every heading is ``0..nk-1``).
    ``check[k, u] = (cx0, cx1, cy0, cy1)``: the position offsets that must be obstacle-free for the
    transition to exist (the successor box; under inter-sample safety also the source cell and the cells of
    the sweep box, so every position between the samples).
    """

    succ: np.ndarray
    check: np.ndarray


def successor_stencils(robot, grid: Grid, inputs: np.ndarray, intersample: bool = True, method=None) -> Stencils:
    """Offset boxes of the successors of a cell under every input, one per heading cell.

    Computed once per (heading cell, input) from the model's reach box of the cell at the grid origin; by
    translation structure the reach box of cell ``i`` is the same box shifted by ``i * eta``.
    """
    method = method or robot.reach
    nx, ny, nk = grid.shape3
    nu = len(inputs)
    ndim = grid.ndim
    e = localization_of(robot, grid)
    k_idx = np.repeat(np.arange(nk), nu)
    u_rep = np.tile(inputs, (nk, 1))
    lo = np.zeros((nk * nu, ndim))
    hi = np.zeros((nk * nu, ndim))
    hi[:, 0], hi[:, 1] = grid.eta[0], grid.eta[1]
    if ndim > 2:
        lo[:, 2] = grid.lower[2] + k_idx * grid.eta[2]
        hi[:, 2] = lo[:, 2] + grid.eta[2]
    lo, hi = lo - e, hi + e  # the true states of a cell the estimate is in
    rlo, rhi = reach_box(robot.model, lo, hi, u_rep, robot.sampling_time, robot.disturbance, method)
    # The next estimate: the cell moved by the true motion, plus the change of the error, at most ``m`` (2 e:
    # within e of the next true state, which lies in the reach box of the grown cell; less for a smooth
    # localizer). The reach box of the grown cell is the cell's motion grown by e, so shift its faces back.
    m = localization_step_of(robot, grid)
    s_lo, s_hi = rlo + (e - m), rhi - (e - m)
    succ = np.zeros((nk * nu, 6), dtype=np.int64)
    for q in range(2):
        succ[:, 2 * q] = np.floor(s_lo[:, q] / grid.eta[q])
        succ[:, 2 * q + 1] = np.maximum(np.ceil(s_hi[:, q] / grid.eta[q]) - 1, succ[:, 2 * q])
    if ndim > 2:
        first = np.floor((s_lo[:, 2] - grid.lower[2]) / grid.eta[2]).astype(np.int64)
        last = np.maximum(np.ceil((s_hi[:, 2] - grid.lower[2]) / grid.eta[2]).astype(np.int64) - 1, first)
        succ[:, 4] = first - k_idx
        succ[:, 5] = last - k_idx
        if grid.periodic[2]:
            full = last - first + 1 >= nk
            succ[full, 4] = 0
            succ[full, 5] = nk - 1
    check = _cells_of(rlo, rhi, grid) if e.any() else succ[:, :4].copy()
    if e.any():  # the true current positions: the cell grown by the error
        own = grown_cell_offsets(grid, e)
        check = np.stack([np.minimum(check[:, 0], own[0]), np.maximum(check[:, 1], own[1]),
                          np.minimum(check[:, 2], own[2]), np.maximum(check[:, 3], own[3])], axis=1)
    if intersample:
        # every position between the samples (the model's sweep box: for the arc model more than the hull of
        # the cell and the successor box), and the successor box itself
        slo, shi = sweep_box(robot.model, lo, hi, u_rep, robot.sampling_time, robot.disturbance)
        for q in range(2):
            first_q = np.floor(slo[:, q] / grid.eta[q]).astype(np.int64)
            last_q = np.maximum(np.ceil(shi[:, q] / grid.eta[q]).astype(np.int64) - 1, first_q)
            check[:, 2 * q] = np.minimum(np.minimum(check[:, 2 * q], first_q), 0)
            check[:, 2 * q + 1] = np.maximum(np.maximum(check[:, 2 * q + 1], last_q), 0)
    return Stencils(succ=succ.reshape(nk, nu, 6).astype(np.int32), check=check.reshape(nk, nu, 4).astype(np.int32))


@aot.ahead_of_time("b1[:, ::1](i4[:, :, ::1], i4[:, :, ::1], i8)")
@nb.njit(cache=True)
def _dominated(succ, check, nk_full):
    nk, nu, _ = succ.shape
    drop = np.zeros((nk, nu), dtype=np.bool_)
    for k in range(nk):
        for u in range(nu):
            a = succ[k, u]
            a_full = a[4] == 0 and a[5] == nk_full - 1
            for w in range(nu):
                if w == u or drop[k, w]:
                    continue
                b = succ[k, w]
                inside = b[0] >= a[0] and b[1] <= a[1] and b[2] >= a[2] and b[3] <= a[3]
                if inside:
                    inside = a_full or (b[4] >= a[4] and b[5] <= a[5])
                if inside:  # the checked cells too: a sweep box is not monotone in the successor box
                    ca = check[k, u]
                    cb = check[k, w]
                    inside = cb[0] >= ca[0] and cb[1] <= ca[1] and cb[2] >= ca[2] and cb[3] <= ca[3]
                if not inside:
                    continue
                same = (b[0] == a[0] and b[1] == a[1] and b[2] == a[2] and b[3] == a[3]
                        and b[4] == a[4] and b[5] == a[5] and np.all(check[k, u] == check[k, w]))
                if not same or w < u:
                    drop[k, u] = True
                    break
    return drop


def prune_stencils(stencils: Stencils, nk: int) -> tuple[np.ndarray, np.ndarray]:
    """Per heading cell, the inputs whose stencil is neither a duplicate nor dominated.

    Returns CSR arrays ``(ptr, inputs)``: the kept input indices of heading cell ``k`` are
    ``inputs[ptr[k]:ptr[k+1]]``. Of two identical stencils the lower input index is kept.
    """
    drop = _dominated(stencils.succ, stencils.check, nk)
    keep = ~drop
    ptr = np.zeros(keep.shape[0] + 1, dtype=np.int64)
    ptr[1:] = np.cumsum(keep.sum(axis=1))
    kept = np.nonzero(keep)[1].astype(np.int32)
    return ptr, kept


def all_stencil_slots(nk: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """The CSR ``(ptr, inputs)`` that keeps every input (synthesis without pruning, for tests)."""
    ptr = np.arange(nk + 1, dtype=np.int64) * nu
    return ptr, np.tile(np.arange(nu, dtype=np.int32), nk)
