"""Hand-over: a robot drives through its target into its next decision (sequential composition of reach
controllers; beyond the paper's stop-and-decide loop).

While a robot drives to its target ``T``, its next decision is prepared from the set it will arrive in: the
cells of its plan that have value 0 (``arrival_boxes``: every cell of ``T`` it can end in, for every
disturbance). The next reach controller is kept only if its winning domain contains all of them **under the
first-step bound** (``covers``): from every arrival cell some input allowed at a plan's first step (speed
components at most the team's ``first_step_speed`` when ``T`` has a safety window ``S``, paper Theorem 3.1;
any input for a transit target) has every successor winning. On arrival the robot is planned with that
controller against the others' reservations (``reservations.coordination.plan_robot``) and continues without
parking; the plan is written like every decision and ``symexp verify`` re-checks it. When the target has
lost its purpose before the robot gets there (a transit waypoint, or a target whose frontier a scan has
already revealed) and the robot's state is already winning for the next controller, the hand-over happens
there and then, from the robot's cell (no first-step bound: it does not start from a target)."""

from __future__ import annotations

import numpy as np

from ..formats.controller_file import value_at
from ..reservations.game import move_worst, stencil_slots
from ..reservations.tubes import stencils_for
from ..robots.robot import first_step_inputs
from ..symbolic.abstraction import obstacle_cells
from ..maps.raster import summed_area_table


def arrival_boxes(plan) -> np.ndarray:
    """World boxes ``(n, 2 * ndim)`` ``(lo..., hi...)`` of the cells where ``plan`` (a
    ``reservations.tubes.Plan``) parks: its rows of value 0, every state it can end in."""
    cells = np.unique(plan.cell[plan.value == 0])
    idx = np.stack(np.unravel_index(cells, plan.grid.shape), axis=1)
    lo, hi = plan.grid.cell_box(idx)
    return np.concatenate([lo, hi], axis=1)


def covers(ctrl, known, boxes: np.ndarray, first_speed: float | None) -> bool:
    """Whether the winning domain of the reach controller ``ctrl`` holds every state of the cell ``boxes``
    (``arrival_boxes``) under the first-step bound ``first_speed`` (module docstring): each of its grid cells
    that meets a box is obstacle-free and has a first-step input whose move is valid on ``known`` and whose
    successors are all winning (or, without a bound, is winning)."""
    grid = ctrl.grid
    nx, ny, nk = grid.shape3
    ndim = grid.ndim
    first, last = grid.box_to_cells(boxes[:, :ndim], boxes[:, ndim:] - 1e-9)
    value = ctrl.value.reshape(-1).astype(np.int64)
    allowed = first_step_inputs(ctrl.robot, np.asarray(ctrl.inputs, float), first_speed)
    stencils = stencils_for(ctrl.robot, grid, ctrl.inputs, ctrl.intersample, ctrl.method)
    ptr, _, succ, check = stencil_slots(stencils, nk, allowed)
    sat = summed_area_table(obstacle_cells(known, grid, ctrl.robot.radius)).astype(np.int32)
    periodic_k = bool(ndim > 2 and grid.periodic[2])
    dummy = np.zeros(1, dtype=np.int64)
    for lo, hi in zip(first, last):
        if np.any(lo[:2] < 0) or lo[0] > hi[0] or hi[0] >= nx or hi[1] >= ny:
            return False
        headings = range(lo[2], hi[2] + 1) if ndim > 2 else [0]
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for h in headings:
                    h %= nk
                    if value[(i * ny + j) * nk + h] < 0:
                        return False
                    if allowed is None:
                        continue
                    if not any(move_worst(i, j, h, succ[s], check[s], sat, value, dummy, False, (nx, ny, nk),
                                          periodic_k, np.int64(1 << 40)) >= 0 for s in range(ptr[h], ptr[h + 1])):
                        return False
    return True


def winning(ctrl, state) -> bool:
    """Whether a concrete state is in the winning domain of ``ctrl``."""
    return value_at(ctrl.grid, ctrl.value, state) >= 0
