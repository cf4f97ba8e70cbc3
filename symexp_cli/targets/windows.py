"""The windows of a safe frontier target: T, S and F (paper section III-A, eqs. 3-5, Theorem 3.1).

* the target window ``T = p + [-tau_win, tau_win]^2`` (positions; any heading), eq. (4);
* the safety window ``S``: the bounding box of the one-step reach boxes of every state of ``T`` (every
  heading) under every input a plan may use at its first step and every disturbance within the bound,
  eq. (5), computed with the symbolic core's over-approximation (``symbolic.reach``; headings split into
  ``HEADING_PIECES`` intervals so the union stays tight);
* the frontier window ``F = hull(T u S) + [-phi_win, phi_win]^2``, eq. (3).

Box tests against summed-area tables: a box *meets* a map cell for the clearance test when the closed sets
intersect (touching counts: conservative); ``cells_in_box`` counts the cells whose square overlaps a box with
positive area. Boxes are ``[[xmin, ymin], [xmax, ymax]]`` in world metres."""

from __future__ import annotations

import math

import numpy as np

from ..maps.raster import box_sum
from ..robots.robot import first_step_inputs
from ..symbolic.reach import reach_box

HEADING_PIECES = 16
# Outward slack (in cells) of the exact clearance test: floating-point division can land a touching cell
# a few ulps on the wrong side of its boundary, and touching must count.
_TOUCH_SLACK = 1e-9


# ------------------------------------------------------------------------------------------ safety window
def _state_boxes(robot, lo_xy, hi_xy, pieces: int):
    """Boxes ``(P, n)`` covering ``[lo_xy, hi_xy] x`` (every value of the non-position states), split into
    ``pieces`` intervals per non-position dimension."""
    n = robot.model.n
    parts = [np.array([[lo_xy[0], hi_xy[0]]]), np.array([[lo_xy[1], hi_xy[1]]])]
    for q in range(2, n):
        edges = np.linspace(robot.lower[q], robot.upper[q], pieces + 1)
        parts.append(np.stack([edges[:-1], edges[1:]], axis=1))
    mesh = np.meshgrid(*[np.arange(len(p)) for p in parts], indexing="ij")
    idx = np.stack([m.ravel() for m in mesh], axis=1)
    lo = np.stack([parts[q][idx[:, q], 0] for q in range(n)], axis=1)
    hi = np.stack([parts[q][idx[:, q], 1] for q in range(n)], axis=1)
    return lo, hi


def first_step_inputs_of(robot, first_speed: float | None) -> np.ndarray:
    """The inputs a plan may use at its first step from a target window: every speed component at most
    ``first_speed`` m/s (all inputs when None). The next plan honours the same bound
    (``robots.robot.first_step_inputs``), so ``S`` may be computed from these inputs only."""

    inputs = robot.inputs
    ok = first_step_inputs(robot, inputs, first_speed)
    return inputs if ok is None else inputs[ok]


def safety_window(robot, T: np.ndarray, pieces: int = HEADING_PIECES, first_speed: float | None = None) -> np.ndarray:
    """``S`` for the target window ``T`` (``(2, 2)``, metres): the bounding box ``(2, 2)`` of the reach boxes of
    ``T x O_i`` (every heading) under every input the next plan may use at its first step
    (``first_step_inputs_of``) and every disturbance (paper eq. 5)."""
    lo, hi = _state_boxes(robot, T[0], T[1], pieces)
    inputs = first_step_inputs_of(robot, first_speed)
    nb_boxes = len(lo)
    lo_rep = np.repeat(lo, len(inputs), axis=0)
    hi_rep = np.repeat(hi, len(inputs), axis=0)
    u_rep = np.tile(inputs, (nb_boxes, 1))
    rlo, rhi = reach_box(robot.model, lo_rep, hi_rep, u_rep, robot.sampling_time, robot.disturbance, robot.reach)
    return np.array([rlo[:, :2].min(axis=0), rhi[:, :2].max(axis=0)])


def safety_offsets(robot, tau_win: float, pieces: int = HEADING_PIECES, first_speed: float | None = None) -> np.ndarray:
    """``S`` of the window centred at the origin: ``(2, 2)`` offsets, so ``S(p) = p + offsets`` (metres).

    Exact up to rounding for models with translation structure (every model in ``robots.models``).
    """
    T = np.array([[-tau_win, -tau_win], [tau_win, tau_win]], dtype=float)
    return safety_window(robot, T, pieces, first_speed)


def target_boxes(robot, center, tau_win: float, phi_win: float, pieces: int = HEADING_PIECES,
                 first_speed: float | None = None):
    """``(T, S, F)`` of the candidate centre ``center`` ``(2,)``, each ``(2, 2)`` in metres (paper eqs. 3-5).

    ``F`` is the bounding box of ``T u S`` grown by ``phi_win`` (a superset of the paper's F).
    """
    center = np.asarray(center, dtype=float)
    T = np.array([center - tau_win, center + tau_win])
    S = safety_window(robot, T, pieces, first_speed)
    hull = np.array([np.minimum(T[0], S[0]), np.maximum(T[1], S[1])])
    F = np.array([hull[0] - phi_win, hull[1] + phi_win])
    return T, S, F


# ------------------------------------------------------------------------------------------ box tests
def _closed_range(lo, hi, origin, res):
    """Map cell indices (first, last, inclusive) whose closed squares meet the closed interval ``[lo, hi]``."""
    first = math.ceil((lo - origin) / res - 1.0 - _TOUCH_SLACK)
    last = math.floor((hi - origin) / res + _TOUCH_SLACK)
    return first, last


def _open_range(lo, hi, origin, res):
    """Map cell indices (first, last, inclusive) whose squares overlap ``(lo, hi)`` with positive length."""
    return math.floor((lo - origin) / res), math.ceil((hi - origin) / res) - 1


def box_is_clear(sat_bad: np.ndarray, shape, resolution: float, origin, box: np.ndarray) -> bool:
    """Whether every map cell meeting the closed ``box`` ``(2, 2)`` is inside the map and not in ``sat_bad``.

    ``sat_bad``: ``summed_area_table(occ != 0)`` of a map of ``shape``.
    """
    rows, cols = shape
    c0, c1 = _closed_range(box[0, 0], box[1, 0], origin[0], resolution)
    r0, r1 = _closed_range(box[0, 1], box[1, 1], origin[1], resolution)
    if c0 < 0 or r0 < 0 or c1 >= cols or r1 >= rows:
        return False
    return int(box_sum(sat_bad, r0, r1, c0, c1)) == 0


def cells_in_box(sat: np.ndarray, shape, resolution: float, origin, box: np.ndarray) -> int:
    """Number of marked map cells (``sat`` a summed-area table) whose squares overlap ``box`` ``(2, 2)``."""
    rows, cols = shape
    c0, c1 = _open_range(box[0, 0], box[1, 0], origin[0], resolution)
    r0, r1 = _open_range(box[0, 1], box[1, 1], origin[1], resolution)
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, cols - 1), min(r1, rows - 1)
    if c1 < c0 or r1 < r0:
        return 0
    return int(box_sum(sat, r0, r1, c0, c1))


def target_windows(robot, tau_win: float) -> list[float]:
    """Target half-widths tried, largest first: the team's ``tau_win``, then smaller ones where the clearance
    is small, down to the robot's largest position quantization plus its localization error (so ``T`` shrunk
    by the error still holds a whole cell: an estimate there puts the robot in ``T``)."""
    floor = float(np.max(robot.eta[:2])) + float(np.max(robot.localization[:2]))
    out = [max(float(tau_win), floor) if robot.localization[:2].any() else float(tau_win)]
    for t in (0.1, 0.075, 0.05):
        if t < out[-1] - 1e-12 and t >= floor - 1e-12:
            out.append(t)
    return out
