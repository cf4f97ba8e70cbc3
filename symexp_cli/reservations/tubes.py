"""Time-indexed reservations: robots coordinate by planning against each other's closed-loop tubes
(beyond the paper's section III-C/D; DESIGN "Composition", corrected and extended).

The paper composes the robots' controlled systems and only keeps joint moves of each robot's own reach
controller ``C_i`` (a move must not raise that robot's value). Passing in a corridor needs one robot to step
aside or wait while the other goes by, which ``C_i`` alone does not offer. Here robots are *planned in turn*:

* A robot's **plan** is a time-indexed closed loop: rows ``(k, cell, value, action)`` saying which input
  (``action``, an index into the robot's input grid; ``PARK`` = the zero input, under which a robot stays
  exactly where it is, the modelling assumption of ``sim.episode``) it applies in ``cell`` at relative step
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
  extra obstacles of an ordinary synthesis (``symbolic.synthesis.synthesize``, ``extra_obstacles``). Backwards from
  ``K``, each layer ``k`` is one pass (time strictly increases), so no fixed point is needed.
  Two move sets are tried: ``delay`` (the robot's own static controller, or waiting in place: cheap, on the
  cells of its static funnel only) and ``full`` (every input of the abstraction, on the whole window,
  restricted to the states reachable from the start by step ``k``: this is what lets a robot step aside).

Soundness: both robots of a pair are in their tubes at every step (each tube is closed under the abstraction's
successors, which contain every concrete successor); the later robot's hulls are at least ``d_ij`` from every
hull of the earlier one at the same step, and a hull contains every position of its step (between samples
too: the stencils' inter-sample check box). So every pair keeps ``||p_i - p_j||_inf >= d_ij`` at all times;
with ``d_ij >= r_i + r_j`` no two footprints touch. The verifier (``verify.plans``) re-checks this from the file
without any of this module's code: for every pair and step, hull-to-hull distances of the two tubes.

Grids: a plan lives on its robot's synthesis grid (a local window, ``symbolic.domains``); cell ``(i, j, h)`` has the flat
index ``(i * ny + j) * nk + h`` (``nk = 1`` for planar robots), cells half-open as everywhere.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..formats.plan_file import FORMAT, PARK
from ..symbolic.abstraction import Stencils, grown_cell_offsets, localization_of, successor_stencils
from ..symbolic.grid import Grid, grid_for_robot
from ..symbolic.transitions import expand_successors, hull_cells, hull_offsets


def plans_to_arrays(plans, d: np.ndarray, ids, order, map_digest: str, stats: dict | None = None) -> dict:
    """The arrays of a ``formats.plan_file`` joint file for ``plans`` (``{id: reservations.Plan}``, all re-based to step 0)."""

    out = {"format": np.array(FORMAT), "version": np.array(__version__), "coordination": np.array("reservations"),
           "ids": np.array(list(ids)), "order": np.array(list(order)), "d": np.asarray(d, dtype=float),
           "intersample": np.array(all(bool(plans[i].intersample) for i in ids)),
           "map_digest": np.array(map_digest), "stats": np.array(json.dumps(stats or {}, default=str))}
    for q, rid in enumerate(ids):
        p = plans[rid]
        pre = f"r{q}_"
        out.update({pre + "model": np.array(p.robot.to_json()), **{pre + k: v for k, v in p.grid.to_npz().items()},
                    pre + "target": np.asarray(p.target, dtype=float), pre + "inputs": np.asarray(p.inputs, float),
                    pre + "intersample": np.array(bool(p.intersample)), pre + "reach": np.array(p.method),
                    pre + "start": np.asarray(p.start, float), pre + "mode": np.array(p.mode),
                    pre + "first_speed": np.array(np.nan if p.first_speed is None else float(p.first_speed)),
                    pre + "k": p.k.astype(np.int32), pre + "cell": p.cell.astype(np.int64),
                    pre + "value": p.value.astype(np.int32), pre + "action": p.action.astype(np.int32),
                    pre + "hull": np.asarray(p.hull, dtype=float)})
    return out


EPS = 1e-9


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


def row_hulls(grid: Grid, cells: np.ndarray, actions: np.ndarray, hoff: np.ndarray, park_off=None) -> np.ndarray:
    """World hull boxes ``(R, 4)`` of rows: when parked the cells ``park_off`` around the cell (default the cell
    box; with a localization error the cells the grown cell meets: ``park_offsets``), else the cell plus its
    move's hull."""
    i, j, off = hull_cells(grid.shape3, cells, actions, hoff, park_off)
    ex, ey = grid.eta[0], grid.eta[1]
    lx, ly = grid.lower[0], grid.lower[1]
    return np.stack([lx + (i + off[:, 0]) * ex, lx + (i + off[:, 1] + 1) * ex,
                     ly + (j + off[:, 2]) * ey, ly + (j + off[:, 3] + 1) * ey], axis=1)


def park_offsets(robot, grid: Grid) -> np.ndarray:
    """Cell offsets ``(x0, x1, y0, y1)`` of where a robot at rest in a cell truly is: the cell grown by its
    localization error (``symbolic.abstraction.grown_cell_offsets``; the cell itself without an error)."""
    return grown_cell_offsets(grid, localization_of(robot, grid))


def forward(grid: Grid, stencils: Stencils, start_cell: int, policy, max_steps: int = 100_000):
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


def make_plan(pid, robot, grid, target, inputs, intersample, method, digest, start, stencils, rows, mode,
               first_speed, stats) -> Plan:
    k, c, v, a = rows
    order = np.lexsort((c, k))
    k, c, v, a = k[order], c[order], v[order], a[order]
    hull = row_hulls(grid, c, a.astype(np.int64), hull_offsets(stencils), park_offsets(robot, grid))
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

    rows = forward(plan.grid, stencils, cell, policy)
    return make_plan(plan.id, plan.robot, plan.grid, plan.target, plan.inputs, plan.intersample, plan.method,
                      plan.map_digest, np.asarray(state, float), stencils, rows, plan.mode, None,
                      {**plan.stats, "rebased_from": dk})


def parked_plan(pid, robot, state, map_digest: str = "") -> Plan:
    """A robot standing still for ever where it is (its zero input): one parked row on a one-cell grid."""

    state = np.asarray(state, dtype=float)
    grid = grid_for_robot(robot, state[:2], state[:2], margin=float(np.max(robot.eta[:2])))
    plan_state = state[: grid.ndim]
    probe = Plan(pid, robot, grid, (), robot.inputs, True, robot.reach, map_digest, plan_state,
                 np.zeros(1, np.int32), np.zeros(1, np.int64), np.zeros(1, np.int32), np.full(1, PARK, np.int32),
                 np.zeros((1, 4)))
    cell = probe.flat_cell(plan_state)
    probe.cell[0] = cell
    probe.hull = row_hulls(grid, probe.cell, probe.action.astype(np.int64), np.zeros((grid.shape3[2], 1, 4), np.int64),
                           park_offsets(robot, grid))
    lo, hi = probe.hull[0, [0, 2]], probe.hull[0, [1, 3]]
    probe.target = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    probe.mode = "park"
    return probe
