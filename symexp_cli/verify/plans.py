"""Independent re-check of a reservation joint controller (``symexp-joint/2``, ``formats.plan_file``).

Shares no code with ``reservations.tubes`` or ``reservations.coordination``: obstacles come from ``verify.controller.obstacle_cells_direct``
(direct window tests on the map), successor boxes from the verifier's own reach arithmetic
(``verify.reach``), cell by cell. A file passes iff, for every robot,

* its only row at step 0 is the cell of its recorded start; every row's cell lies in its grid;
* a parked row (action -1) with value 0 lies wholly in the target box and stays parked at the next step; a
  waiting row (action -1, value v > 0) has its own cell at the next step with a smaller value;
* a moving row has an input inside the robot's bounds (the recorded first-step speed bound at step 0), its
  hull (cell, successor box and the positions in between) stays in the grid and meets no obstacle cell, and
  every successor cell has a row at the next step with a smaller value;
* the stored hull of every row contains the recomputed one (a later plan uses the stored hulls as
  reservations, so a shrunken tube is rejected);
* its grid covers its robot's state space (``verify.controller.grid_geometry_problem``).

With a localization error ``e`` (the file's robot acts on estimates within ``e``) a row's cell stands for the
true states of its box grown by ``e``: the recomputed hull of a moving row is the grown cell with its reach and
sweep boxes, its successors are the cells the estimate can move to (the cell moved by the true motion, grown by
the largest change of the error between two samples: ``2 e`` unless the robot file bounds its rate), the hull
of a row at rest is
the grown cell and a value-0 row's grown cell lies in the target. A robot at rest stays exactly where it is,
so while it rests it keeps looking its rows up with the state it stopped in (its row's cell at the next step,
as the file's waiting and parked rows say), whatever its estimate does meanwhile.

and, for every pair of robots and every step (the last rows repeated for ever), the recomputed hulls of the
two tubes are at least the file's d_ij apart (infinity norm); with ``team`` the file's d_ij must be at least
the team's, and in any case at least r_i + r_j. Then each robot reaches its target (values are a ranking
function) and no two robots come closer than d_ij at any time, between samples included.
"""

from __future__ import annotations

import json

import numpy as np

from ..robots.robot import robot_config_from_dict
from ..symbolic.grid import Grid
from .controller import Verdict, grid_geometry_problem, obstacle_cells_direct
from .reach import reach_box, sweep_box

EPS = 1e-9


def _reach(model_name, lo, hi, u, tau, w):
    rlo, rhi = reach_box(model_name, lo, hi, u, tau, w)
    slo, shi = sweep_box(model_name, lo, hi, u, tau, w)
    return rlo, rhi, slo, shi


def _check_robot(jp, q, occ_map, team):
    t = jp.tables[q]
    rid = jp.ids[q]
    robot = robot_config_from_dict(t.model)
    if team is not None:
        entry = team.entry(rid) if rid in team.ids else None
        if entry is None:
            return f"robot {rid} is not in the team"
        mine = {k: v for k, v in t.model.items() if k not in ("eta", "reach", "localization")}
        theirs = {k: v for k, v in entry.robot.source.items() if k not in ("eta", "reach", "localization")}
        if json.dumps(mine, sort_keys=True) != json.dumps(theirs, sort_keys=True):
            return f"robot {rid}: the file's robot model differs from the team's ({entry.path})"
        if np.any(robot.localization < entry.robot.localization - 1e-12) or np.any(
                robot.localization_step < entry.robot.localization_step - 1e-12):
            return (f"robot {rid}: localization error bound {robot.localization.tolist()} (changing by "
                    f"{robot.localization_step.tolist()} per step) in the file, below the team's "
                    f"{entry.robot.localization.tolist()} ({entry.robot.localization_step.tolist()})")
    grid = Grid(lower=t.lower, eta=t.eta, shape=t.shape, periodic=t.periodic)
    problem = grid_geometry_problem(grid, robot)
    if problem is not None:
        return f"robot {rid}: its grid does not fit the robot: {problem}"
    e = np.asarray(robot.localization, dtype=float)[: grid.ndim]
    step = np.asarray(robot.localization_step, dtype=float)[: grid.ndim]
    nx, ny, nk = grid.shape3
    n = len(t.k)
    if n == 0:
        return f"robot {rid}: no rows"
    if np.any(np.diff(t.keys) <= 0):
        return f"robot {rid}: rows are not sorted by (step, cell) or repeat"
    if np.any((t.cell < 0) | (t.cell >= nx * ny * nk)):
        return f"robot {rid}: a row's cell lies outside its grid"
    if np.any(t.k < 0):
        return f"robot {rid}: negative step"
    start_cell = t.flat_cell(t.start)
    first = np.nonzero(t.k == 0)[0]
    if len(first) != 1 or t.cell[first[0]] != start_cell:
        return f"robot {rid}: step 0 must hold exactly the cell of its start {np.round(t.start, 4).tolist()}"
    obstacles = obstacle_cells_direct(occ_map, grid, robot.radius)
    h = t.cell % nk
    j = (t.cell // nk) % ny
    i = t.cell // (nk * ny)
    idx = np.stack([i, j, h], axis=1)[:, : grid.ndim]
    lo, hi = grid.cell_box(idx)
    lo, hi = lo - e, hi + e  # the true states of each row's cell
    # A robot resting in its start cell cannot run into a static obstacle: it is physically there and does
    # not move. Its cell may still meet an obstacle cell of a conservative map (a wall's hit band grown by
    # the localization error, unknown cells next to it), so those rows are exempt; every other row, and
    # every move out of the start cell (its hull holds the grown start cell), is checked.
    resting_start = (t.action < 0) & (t.cell == start_cell)
    if np.any(obstacles[i, j] & ~resting_start):
        return f"robot {rid}: a row's cell meets an obstacle"
    horizon = t.horizon
    keyset = t.keys
    ncell = t.ncells

    def has(kk, cells, below):
        """Do rows (min(kk, horizon), cells) exist with values < below?"""
        kk = np.minimum(kk, horizon)
        key = kk.astype(np.int64) * ncell + cells
        pos = np.clip(np.searchsorted(keyset, key), 0, n - 1)
        found = keyset[pos] == key
        return found & (t.value[pos] < below)

    park = t.action < 0
    recomputed = np.zeros((n, 4))
    recomputed[:, 0], recomputed[:, 1] = lo[:, 0], hi[:, 0]
    recomputed[:, 2], recomputed[:, 3] = lo[:, 1], hi[:, 1]
    # parked / waiting rows
    zero = park & (t.value == 0)
    x0, x1, y0, y1 = t.target
    if np.any(zero & ~((lo[:, 0] >= x0 - EPS) & (hi[:, 0] <= x1 + EPS) & (lo[:, 1] >= y0 - EPS) & (hi[:, 1] <= y1 + EPS))):
        return f"robot {rid}: parked with value 0 outside its target box"
    if np.any(zero & (t.k < horizon) & ~has(t.k + 1, t.cell, 1)):
        return f"robot {rid}: a parked row does not stay parked"
    wait = park & (t.value > 0)
    if np.any(wait & ~has(t.k + 1, t.cell, t.value)):
        return f"robot {rid}: a waiting row has no row of smaller value at the next step"
    if np.any((t.k == horizon) & (t.value != 0)):
        return f"robot {rid}: its last step is not parked in the target"
    moving = np.nonzero(~park)[0]
    if len(moving):
        a = t.action[moving]
        if np.any((a < 0) | (a >= len(t.inputs))):
            return f"robot {rid}: an input index is out of range"
        u = t.inputs[a]
        for qd, axis in enumerate(robot.input_axes):
            if np.any((u[:, qd] < axis.min() - EPS) | (u[:, qd] > axis.max() + EPS)):
                return f"robot {rid}: an input lies outside the robot's bounds"
        if t.first_speed is not None:
            at0 = t.k[moving] == 0
            speed_dims = [qd for qd, name in enumerate(robot.model.input_names) if name.startswith("v")]
            if np.any(at0[:, None] & (np.abs(u[:, speed_dims]) > t.first_speed + EPS)):
                return f"robot {rid}: a first-step input exceeds the first-step speed {t.first_speed:g}"
        rlo, rhi, slo, shi = _reach(robot.model.name, lo[moving], hi[moving], u, robot.sampling_time,
                                    robot.disturbance)
        hlo = np.minimum(np.minimum(lo[moving], rlo), slo)
        hhi = np.maximum(np.maximum(hi[moving], rhi), shi)
        recomputed[moving] = np.stack([hlo[:, 0], hhi[:, 0], hlo[:, 1], hhi[:, 1]], axis=1)
        first_c = np.floor((rlo + e - step - grid.lower) / grid.eta).astype(np.int64)
        last_c = np.maximum(np.ceil((rhi - e + step - grid.lower) / grid.eta).astype(np.int64) - 1, first_c)
        # the cells the hull meets: the source cell (known exactly) and the cells of the reach and sweep
        # boxes under the half-open rule, nudged inward by 1e-9 of a cell against floating-point noise on cell
        # boundaries (far inside the reach code's outward rounding of 1e-9 m)
        src = np.stack([i[moving], j[moving]], axis=1)
        blo = np.minimum(np.minimum(rlo, slo), lo[moving])[:, :2]
        bhi = np.maximum(np.maximum(rhi, shi), hi[moving])[:, :2]
        hf = np.minimum(np.floor((blo - grid.lower[:2]) / grid.eta[:2] + 1e-9).astype(np.int64), src)
        hl = np.maximum(np.ceil((bhi - grid.lower[:2]) / grid.eta[:2] - 1e-9).astype(np.int64) - 1, src)
        for r in range(len(moving)):
            row = moving[r]
            if hf[r, 0] < 0 or hf[r, 1] < 0 or hl[r, 0] >= nx or hl[r, 1] >= ny:
                return f"robot {rid}: step {int(t.k[row])}: a move leaves the grid"
            if obstacles[hf[r, 0]:hl[r, 0] + 1, hf[r, 1]:hl[r, 1] + 1].any():
                return (f"robot {rid}: step {int(t.k[row])}: the move from cell {idx[row].tolist()} with input "
                        f"{np.round(u[r], 4).tolist()} meets an obstacle (cells {hf[r].tolist()}..{hl[r].tolist()})")
            xs = np.arange(first_c[r, 0], last_c[r, 0] + 1)
            ys = np.arange(first_c[r, 1], last_c[r, 1] + 1)
            if grid.ndim > 2:
                span = min(last_c[r, 2] - first_c[r, 2] + 1, nk)
                hs = (first_c[r, 2] + np.arange(span))
                hs = hs % nk if grid.periodic[2] else hs
            else:
                hs = np.zeros(1, dtype=np.int64)
            if xs.min() < 0 or ys.min() < 0 or xs.max() >= nx or ys.max() >= ny or hs.min() < 0 or hs.max() >= nk:
                return f"robot {rid}: step {int(t.k[row])}: a successor leaves the grid"
            cells = ((xs[:, None, None] * ny + ys[None, :, None]) * nk + hs[None, None, :]).ravel()
            ok = has(np.full(len(cells), t.k[row] + 1), cells, t.value[row])
            if not ok.all() or t.k[row] >= horizon:
                return (f"robot {rid}: step {int(t.k[row])}: a successor has no row of smaller value at the next "
                        f"step (value {int(t.value[row])})")
    stored = t.hull
    if stored.shape != (n, 4) or np.any(stored[:, [0, 2]] > recomputed[:, [0, 2]] + EPS) or np.any(
            stored[:, [1, 3]] < recomputed[:, [1, 3]] - EPS):
        return f"robot {rid}: a stored hull is smaller than where the robot may be (shrunken tube)"
    return None, recomputed


def verify_plans(jp, occ_map, team=None, check_digest: bool = True) -> Verdict:
    """Re-check every guarantee of a loaded ``formats.plan_file.JointPlans`` on ``occ_map`` (see the module docstring)."""
    if check_digest and jp.map_digest != occ_map.digest:
        return Verdict(False, 0, f"map digest mismatch: file made for {jp.map_digest[:12]}, map is {occ_map.digest[:12]}")
    n = len(jp.ids)
    hulls, tables = [], jp.tables
    rows = 0
    for q in range(n):
        out = _check_robot(jp, q, occ_map, team)
        if isinstance(out, str):
            return Verdict(False, rows, out)
        hulls.append(out[1])
        rows += len(tables[q].k)
    radii = [float(robot_config_from_dict(t.model).radius) for t in tables]
    for a in range(n):
        for b in range(a + 1, n):
            d = float(jp.d[a, b])
            if not d >= radii[a] + radii[b] - EPS:
                return Verdict(False, rows, f"d_{jp.ids[a]}{jp.ids[b]} = {d:g} is below r_i + r_j")
            if team is not None:
                need = team.d_ij(jp.ids[a], jp.ids[b])
                if d < need - EPS:
                    return Verdict(False, rows, f"d between {jp.ids[a]} and {jp.ids[b]} is {d:g} in the file, "
                                                f"below the team's {need:g}")
            ta, tb = tables[a], tables[b]
            for s in range(max(ta.horizon, tb.horizon) + 1):
                A = hulls[a][ta.k == min(s, ta.horizon)]
                B = hulls[b][tb.k == min(s, tb.horizon)]
                gx = np.maximum(np.maximum(B[None, :, 0] - A[:, None, 1], A[:, None, 0] - B[None, :, 1]), 0.0)
                gy = np.maximum(np.maximum(B[None, :, 2] - A[:, None, 3], A[:, None, 2] - B[None, :, 3]), 0.0)
                gap = np.maximum(gx, gy)
                if gap.size and gap.min() < d - EPS:
                    return Verdict(False, rows, f"robots {jp.ids[a]} and {jp.ids[b]} may come {gap.min():.4f} m "
                                                f"close at step {s} (d = {d:g})")
    return Verdict(True, rows, f"ok: {rows} rows of {n} robot(s) checked, every pair kept apart at every step")
