"""Independent re-check of a reach controller file (DESIGN section 4).

Shares no code path with synthesis: obstacles are recomputed from the map by direct window tests (no
summed-area tables), and every successor box is recomputed cell by cell with the verifier's own reach and
sweep boxes (``verify.reach``, written independently of ``robots.models``; no stencils, no translation structure,
no pruning). A controller passes iff

* the map digest matches the map it is checked against, and the grid covers the robot's state space (a
  periodic dimension has exactly ``round(period / eta)`` cells that cover the period, the non-position bounds
  are the robot's: ``grid_geometry_problem``),
* every cell with value 0 lies wholly inside the target box and every domain cell is obstacle-free,
* every cell with value v > 0 has an admissible stored input whose successor box stays in the grid, meets no
  obstacle (nor does the sweep box of the motion between the samples, when the file says inter-sample
  safety), and contains only cells of value in [0, v - 1].

With a localization error ``e`` (the robot acts on an estimate within ``e`` of its true state) every cell
stands for the true states of its box grown by ``e``: the value-0 cells grown by ``e`` lie in the target, the
grown cell of a domain cell, its reach box and its sweep box meet no obstacle, and the successors are the cells
the estimate can move to: the cell moved by the true motion, grown by the largest change of the error between
two samples (``2 e``, or less when the robot file bounds the error's rate).

What is certified. Without a specification the file is only checked against itself (the model, target and
flags it stores): *self-consistent only*. With a ``Specification`` (the user's robot file, optionally a
target box and whether inter-sample safety is required) the stored model must be the user's or stronger
(same dynamics, sampling time and state bounds; radius and disturbance at least the user's; inputs within
the user's bounds; stored target inside the user's; inter-sample safety on when required), and every check
above runs with the user's radius, disturbance, input bounds and target.

Then ``value`` is a ranking function: from any state of the domain, the stored input reaches the target in
at most ``value`` steps for every disturbance within the bound (Theorem 3.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..formats.controller_file import Controller
from ..robots.robot import RobotConfig, robot_config_from_dict
from ..symbolic.grid import Grid
from . import reach as verify_reach


@dataclass
class Verdict:
    ok: bool
    checked_cells: int
    message: str
    counterexample: dict | None = None
    specification: dict | None = None    # what was certified (``describe_specification``); None: self only


@dataclass(frozen=True)
class Specification:
    """What the user asks a controller to guarantee: their robot (``robots.robot.RobotConfig``), optionally the
    target box ``(xmin, xmax, ymin, ymax)``, and whether inter-sample safety is required; ``source`` names
    where it came from (a robot file, or a team file and id) for messages."""

    robot: RobotConfig
    target: tuple | None = None
    intersample: bool = True
    source: str = ""


def describe_specification(spec: Specification) -> dict:
    """The certified specification as plain data (printed by ``symexp verify``)."""
    r = spec.robot
    return {"source": spec.source, "model": r.model.name, "radius": r.radius,
            "disturbance": [float(w) for w in r.disturbance], "sampling_time": r.sampling_time,
            "inputs": {name: [float(ax.min()), float(ax.max())] for name, ax in zip(r.model.input_names,
                                                                                   r.input_axes)},
            "intersample": bool(spec.intersample),
            "target": None if spec.target is None else [float(t) for t in spec.target]}


def weaker_than(stored: RobotConfig, ctrl: Controller, spec: Specification) -> str | None:
    """Why the file's stored specification is weaker than the user's, or None when it is at least as strong."""
    user = spec.robot
    tol = 1e-12
    if stored.model.name != user.model.name:
        return f"dynamics {stored.model.name!r} in the file, the robot is {user.model.name!r}"
    if abs(stored.sampling_time - user.sampling_time) > tol:
        return f"sampling time {stored.sampling_time:g} s in the file, the robot's is {user.sampling_time:g} s"
    if stored.radius < user.radius - tol:
        return f"radius {stored.radius:g} m in the file, below the robot's {user.radius:g} m"
    if np.any(stored.disturbance < user.disturbance - tol):
        return (f"disturbance {stored.disturbance.tolist()} in the file, below the robot's "
                f"{user.disturbance.tolist()}")
    for q, name in enumerate(user.model.state_names[2:], start=2):
        if (stored.periodic[q] != user.periodic[q] or abs(stored.lower[q] - user.lower[q]) > 1e-9
                or abs(stored.upper[q] - user.upper[q]) > 1e-9):
            return f"state {name} bounds in the file differ from the robot's"
    for q, (name, axis) in enumerate(zip(user.model.input_names, user.input_axes)):
        col = ctrl.inputs[:, q]
        if col.min(initial=0.0) < axis.min() - 1e-9 or col.max(initial=0.0) > axis.max() + 1e-9:
            return (f"input {name} in the file spans [{col.min():g}, {col.max():g}], outside the robot's "
                    f"[{axis.min():g}, {axis.max():g}]")
    if np.any(stored.localization < user.localization - tol):
        return (f"localization error bound {stored.localization.tolist()} in the file, below the robot's "
                f"{user.localization.tolist()}")
    if np.any(stored.localization_step < user.localization_step - tol):
        return (f"the file assumes the localization error changes by at most {stored.localization_step.tolist()} "
                f"per step, the robot's by up to {user.localization_step.tolist()}")
    if spec.intersample and not ctrl.intersample:
        return "inter-sample safety is off in the file (sampling instants only) but required"
    if spec.target is not None:
        x0, x1, y0, y1 = ctrl.target
        u0, u1, v0, v1 = spec.target
        if x0 < u0 - 1e-9 or x1 > u1 + 1e-9 or y0 < v0 - 1e-9 or y1 > v1 + 1e-9:
            return f"target {list(ctrl.target)} in the file is not inside the required {list(spec.target)}"
    return None


def grid_geometry_problem(grid: Grid, robot: RobotConfig) -> str | None:
    """Why ``grid`` does not cover the robot's state space, or None: its periodic flags are the robot's; a
    periodic dimension has exactly ``round(period / eta)`` cells, which cover the period; every non-position
    dimension starts at the robot's lower bound and ``lower + eta * shape`` is its upper bound. (A grid with 62
    heading cells of 2 pi / 63 leaves a band of headings that every lookup would take for cell 0.)"""
    if grid.ndim != robot.model.n:
        return f"the grid has {grid.ndim} dimensions, the robot's model {robot.model.n}"
    names = robot.model.state_names
    for q in range(grid.ndim):
        if bool(grid.periodic[q]) != bool(robot.periodic[q]):
            return f"dimension {names[q]} is {'' if grid.periodic[q] else 'not '}periodic in the file, not in the robot"
    for q in range(2, grid.ndim):
        lo, hi, eta, n = float(robot.lower[q]), float(robot.upper[q]), float(grid.eta[q]), int(grid.shape[q])
        span = hi - lo
        tol = 1e-9 * max(1.0, abs(span))
        if abs(float(grid.lower[q]) - lo) > tol:
            return f"{names[q]} cells start at {float(grid.lower[q]):g}, the robot's bound is {lo:g}"
        if grid.periodic[q] and n != int(round(span / eta)):
            return (f"{names[q]} has {n} cells of {eta:.6g}, but its period {span:.6g} needs "
                    f"{int(round(span / eta))}")
        if abs(eta * n - span) > tol:
            return f"{names[q]}'s {n} cells of {eta:.6g} cover {eta * n:.6g}, not the robot's {span:.6g}"
    return None


def box_cells(grid: Grid, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """First and last position cells ``(N, 2)`` (inclusive, half-open cells) meeting the world boxes
    ``[lo, hi]`` (``(N, >=2)``)."""
    first = np.floor((lo[:, :2] - grid.lower[:2]) / grid.eta[:2]).astype(np.int64)
    last = np.maximum(np.ceil((hi[:, :2] - grid.lower[:2]) / grid.eta[:2]).astype(np.int64) - 1, first)
    return first, last


def grown_cells(grid: Grid, idx, e) -> tuple[np.ndarray, np.ndarray]:
    """First and last position cells ``(N, 2)`` meeting the cells ``idx`` grown by ``e``: a true position is
    in ``[lo - e, hi + e)`` for an estimate in ``[lo, hi)``. Counted in cells from the cell's own index (its
    faces are cell boundaries, which world coordinates would put on either side)."""
    idx = np.asarray(idx, dtype=np.int64)[:, :2]
    below = np.array([int(np.floor(-e[q] / grid.eta[q])) for q in range(2)])
    above = np.array([int(np.ceil((grid.eta[q] + e[q]) / grid.eta[q])) - 1 for q in range(2)])
    return idx + below, idx + above


def obstacle_cells_direct(occ_map, grid: Grid, radius: float) -> np.ndarray:
    """Position cells ``(nx, ny)`` whose box meets an inflated occupied/unknown/outside map cell.

    Written independently of ``symbolic.abstraction.obstacle_cells``: for each symbolic cell, the map cells whose
    closed inflated square meets the half-open cell are tested directly.
    """
    occ = np.asarray(occ_map.occ)
    res = float(occ_map.resolution)
    ox, oy = (float(o) for o in occ_map.origin)
    rows, cols = occ.shape
    nx, ny = grid.shape[0], grid.shape[1]
    xs = grid.lower[0] + grid.eta[0] * np.arange(nx + 1)
    ys = grid.lower[1] + grid.eta[1] * np.arange(ny + 1)
    # map column c spans [ox + c*res - r, ox + (c+1)*res + r] after inflation
    col_lo_edge = ox + np.arange(cols) * res - radius
    col_hi_edge = ox + (np.arange(cols) + 1) * res + radius
    row_lo_edge = oy + np.arange(rows) * res - radius
    row_hi_edge = oy + (np.arange(rows) + 1) * res + radius
    out = np.zeros((nx, ny), dtype=bool)
    bad = occ != 0
    for i in range(nx):
        lo, hi = xs[i], xs[i + 1]
        # the unknown outside the map: columns -1 and cols, inflated like any other obstacle
        x_outside = lo <= ox + radius or hi > ox + cols * res - radius
        cmask = (col_lo_edge < hi) & (col_hi_edge >= lo)
        row_hit = bad[:, cmask].any(axis=1)
        for j in range(ny):
            ylo, yhi = ys[j], ys[j + 1]
            if x_outside or ylo <= oy + radius or yhi > oy + rows * res - radius:
                out[i, j] = True
                continue
            rmask = (row_lo_edge < yhi) & (row_hi_edge >= ylo)
            out[i, j] = bool(row_hit[rmask].any())
    return out


@nb.njit(cache=True, inline="always")
def box_blocked(obstacles, a0, a1, b0, b1) -> bool:
    """Whether the position cells ``a0..a1 x b0..b1`` (inclusive) leave the grid or meet an obstacle cell."""
    nx, ny = obstacles.shape
    for a in range(a0, a1 + 1):
        for b in range(b0, b1 + 1):
            if a < 0 or a >= nx or b < 0 or b >= ny or obstacles[a, b]:
                return True
    return False


@nb.njit(cache=True, inline="always")
def heading_cell(first, t, nk, periodic) -> int:
    """The ``t``-th heading cell of a successor range starting at ``first`` (wrapped when periodic)."""
    c = first + t
    return c % nk if periodic else c


@nb.njit(cache=True)
def _check_successors(cells, values, first, last, hull_first, hull_last, shape3, periodic_k, obstacles):
    """Forward check of each domain cell; returns (index of the first failing cell or -1, reason code)."""
    nx, ny, nk = shape3
    for n in range(cells.shape[0]):
        i, j, k = cells[n, 0], cells[n, 1], cells[n, 2]
        v = values[i, j, k]
        if first[n, 0] < 0 or last[n, 0] >= nx or first[n, 1] < 0 or last[n, 1] >= ny:
            return n, 1  # successor box leaves the grid
        if not periodic_k and (first[n, 2] < 0 or last[n, 2] >= nk):
            return n, 1
        if box_blocked(obstacles, hull_first[n, 0], hull_last[n, 0], hull_first[n, 1], hull_last[n, 1]):
            return n, 2  # successor box (or its hull with the cell) meets an obstacle
        span = min(last[n, 2] - first[n, 2] + 1, nk)
        for a in range(first[n, 0], last[n, 0] + 1):
            for b in range(first[n, 1], last[n, 1] + 1):
                for t in range(span):
                    w = values[a, b, heading_cell(first[n, 2], t, nk, periodic_k)]
                    if w < 0 or w >= v:
                        return n, 3  # a successor outside the domain or without a smaller value
    return -1, 0


def sweep_cells(name, grid: Grid, idx, lo, hi, u, tau, w, e=None) -> tuple[np.ndarray, np.ndarray]:
    """First and last position cells ``(N, 2)`` (inclusive) of the sweep boxes of cells ``idx`` (their
    positions grown by the localization error ``e``; ``lo``, ``hi`` hold the non-position bounds).

    The sweep box includes the cell itself, whose upper faces are cell boundaries exactly, where the world
    coordinates ``lower + (i + 1) eta`` may round either way. Positions enter the dynamics additively, so
    the box is computed for the cell moved to the origin (``[0, eta)``, exact) and shifted back by index.
    """
    ex, ey = (0.0, 0.0) if e is None else (float(e[0]), float(e[1]))
    rel_lo = lo.copy()
    rel_hi = hi.copy()
    rel_lo[:, 0], rel_lo[:, 1] = -ex, -ey
    rel_hi[:, 0], rel_hi[:, 1] = grid.eta[0] + ex, grid.eta[1] + ey
    slo, shi = verify_reach.sweep_box(name, rel_lo, rel_hi, u, tau, w)
    first = np.floor(slo[:, :2] / grid.eta[:2]).astype(np.int64)
    last = np.maximum(np.ceil(shi[:, :2] / grid.eta[:2]).astype(np.int64) - 1, first)
    return idx[:, :2] + first, idx[:, :2] + last


_REASONS = {1: "a successor leaves the grid (overflow)",
            2: "a successor box (or the sweep box between the samples) meets an obstacle",
            3: "a successor is outside the winning domain or has no smaller value"}


def verify_controller(ctrl: Controller, occ_map, check_digest: bool = True,
                      spec: Specification | None = None) -> Verdict:
    """Re-check every guarantee of a loaded controller on ``occ_map`` from scratch; with ``spec``, against the
    user's specification (see the module), else against the file's own (self-consistent only)."""
    verdict = _verify(ctrl, occ_map, check_digest, spec)
    verdict.specification = None if spec is None else describe_specification(spec)
    return verdict


def _verify(ctrl: Controller, occ_map, check_digest: bool, spec: Specification | None) -> Verdict:
    if check_digest and ctrl.map_digest != occ_map.digest:
        return Verdict(False, 0, f"map digest mismatch: controller made for {ctrl.map_digest[:12]}, "
                                 f"map is {occ_map.digest[:12]}")
    stored = robot_config_from_dict(ctrl.model)
    robot = stored
    targets = [tuple(ctrl.target)]
    if spec is not None:
        reason = weaker_than(stored, ctrl, spec)
        if reason is not None:
            return Verdict(False, 0, f"weaker than the specification ({spec.source}): {reason}")
        robot = spec.robot
        if spec.target is not None:
            targets.append(tuple(spec.target))
    if robot.model.name not in verify_reach.MODEL_NAMES:
        return Verdict(False, 0, f"model {robot.model.name!r} has no independent reach check")
    grid = Grid(lower=ctrl.lower, eta=ctrl.eta, shape=ctrl.shape, periodic=ctrl.periodic)
    problem = grid_geometry_problem(grid, robot) or grid_geometry_problem(grid, stored)
    if problem is not None:
        return Verdict(False, 0, f"the controller's grid does not fit the robot: {problem}")
    nx, ny, nk = grid.shape3
    values = ctrl.values.reshape(nx, ny, nk)
    best = ctrl.best_input.reshape(nx, ny, nk)
    obstacles = obstacle_cells_direct(occ_map, grid, robot.radius)
    # the file's error bound (at least the user's, checked above): every cell stands for its grown box, and
    # the error changes by at most ``step`` between two samples
    e = np.asarray(stored.localization, dtype=float)[: grid.ndim].copy()
    step = np.asarray(stored.localization_step, dtype=float)[: grid.ndim].copy()

    def fail(reason, idx, extra=None):
        cell = tuple(int(c) for c in idx[: grid.ndim])
        centre = grid.cell_center(np.asarray(cell)).ravel().round(4).tolist()
        info = {"cell": list(cell), "cell_centre": centre, "value": int(ctrl.values[cell]), **(extra or {})}
        return Verdict(False, 0, f"cell {list(cell)} (centre {centre}): {reason}", info)

    domain = np.argwhere(values >= 0)
    in_obstacle = obstacles[domain[:, 0], domain[:, 1]]
    if e.any():  # the true position may be anywhere in the grown cell
        g0, g1 = grown_cells(grid, domain, e)
        in_obstacle = np.array([box_blocked(obstacles, a0, a1, b0, b1) for (a0, b0), (a1, b1) in zip(g0, g1)],
                               dtype=bool) if len(domain) else in_obstacle
    if in_obstacle.any():
        return fail("a cell of the winning domain meets an obstacle", domain[np.argmax(in_obstacle)])

    zero = domain[values[domain[:, 0], domain[:, 1], domain[:, 2]] == 0]
    lo0, hi0 = grid.cell_box(zero[:, : grid.ndim])
    lo0, hi0 = lo0 - e, hi0 + e
    for xmin, xmax, ymin, ymax in targets:
        if not all(math.isfinite(t) for t in (xmin, xmax, ymin, ymax)):
            return Verdict(False, 0, f"target box {[xmin, xmax, ymin, ymax]} is not finite")
        inside = ((lo0[:, 0] >= xmin - 1e-9) & (hi0[:, 0] <= xmax + 1e-9) & (lo0[:, 1] >= ymin - 1e-9)
                  & (hi0[:, 1] <= ymax + 1e-9))
        if not inside.all():
            return fail(f"value 0 but the cell is not inside the target box {[xmin, xmax, ymin, ymax]}",
                        zero[np.argmin(inside)])

    cells = domain[values[domain[:, 0], domain[:, 1], domain[:, 2]] > 0]
    if len(cells) == 0:
        return Verdict(True, len(zero), f"ok: {len(zero)} target cells, no other domain cells")
    chosen = best[cells[:, 0], cells[:, 1], cells[:, 2]]
    bad_input = (chosen < 0) | (chosen >= len(ctrl.inputs))
    if bad_input.any():
        return fail("no admissible stored input", cells[np.argmax(bad_input)])
    u = ctrl.inputs[chosen]
    ok_u = np.ones(len(u), dtype=bool)
    for q, axis in enumerate(robot.input_axes):
        ok_u &= (u[:, q] >= axis.min() - 1e-9) & (u[:, q] <= axis.max() + 1e-9)
    if not ok_u.all():
        return fail("stored input outside the robot's input bounds", cells[np.argmin(ok_u)])
    lo, hi = grid.cell_box(cells[:, : grid.ndim])
    lo, hi = lo - e, hi + e  # the true states of the cell
    # the verifier's own boxes (verify_reach), exact, whatever reach method synthesis used
    name, tau, w = robot.model.name, robot.sampling_time, robot.disturbance
    rlo, rhi = verify_reach.reach_box(name, lo, hi, u, tau, w)
    # the next estimate: the estimate moved by the true motion (the reach box of the grown cell less the
    # growth) plus the change of the error (at most ``step``, never more than 2 e)
    first = np.floor((rlo + e - step - grid.lower) / grid.eta).astype(np.int64)
    last = np.maximum(np.ceil((rhi - e + step - grid.lower) / grid.eta).astype(np.int64) - 1, first)
    if grid.ndim == 2:
        first = np.concatenate([first, np.zeros((len(first), 1), np.int64)], axis=1)
        last = np.concatenate([last, np.zeros((len(last), 1), np.int64)], axis=1)
    # where the robot truly is: the next true positions, the grown cell and (inter-sample) the sweep box
    hull_first, hull_last = box_cells(grid, rlo, rhi)
    if e.any():
        g0, g1 = grown_cells(grid, cells, e)
        hull_first, hull_last = np.minimum(hull_first, g0), np.maximum(hull_last, g1)
    if ctrl.intersample:
        s_first, s_last = sweep_cells(name, grid, cells[:, : grid.ndim], lo, hi, u, tau, w, e)
        hull_first = np.minimum(np.minimum(hull_first, cells[:, :2]), s_first)
        hull_last = np.maximum(np.maximum(hull_last, cells[:, :2]), s_last)
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    n, code = _check_successors(cells.astype(np.int64), values, first, last, hull_first, hull_last,
                                (nx, ny, nk), periodic_k, obstacles)
    if n >= 0:
        return fail(_REASONS[code], cells[n], {"input": u[n].tolist()})
    total = len(cells) + len(zero)
    return Verdict(True, total, f"ok: {total} domain cells checked ({len(zero)} in the target)")
