"""Composition of the robots' controlled systems with a distance function, and the joint reach controller
C_B (paper sections III-C and III-D, Theorem 3.13; DESIGN section 3, "Composition and distance, corrected").

Inputs are the per-robot reach controllers of ``synthesis`` (one per robot, each for its current target), the
robots' current states, the prescribed distances ``d_ij`` and ``gamma`` of the team. The output is a joint
controller (``joint`` describes the file) under which, from the current joint state, every robot reaches its
target, no robot touches an obstacle, and every pair keeps ``||p_i - p_j||_inf >= d_ij`` at every sampling
instant and, with ``intersample`` (the default), during every step in between (straight motion between
samples: robot i's positions during a step lie in the box hull of its cell and its successor box).

Two corrections of the paper (both needed for Lemma 3.8, Lemma 3.11 and Theorem 3.13 to hold)
-------------------------------------------------------------------------------------------------
* **Quantization margin.** ``dist(x_ij) = ||p_i - p_j||_inf - d_ij`` depends on the difference of two
  positions. For ``p_i`` in a cell of centre ``c_i`` (half-width ``eta_i / 2``) and ``p_j`` in a cell of
  centre ``c_j``, ``|| (p_i - p_j) - (c_i - c_j) || <= (eta_i + eta_j) / 2``: dist is 2-Lipschitz in the
  stacked state, not 1-Lipschitz, so the sound symbolic distance is
  ``dist_hat = dist(c_ij) - (eta_i + eta_j) / 2`` (``sound_margin``), not the paper's
  ``dist(c_ij) - max(eta_i, eta_j) / 2`` (``paper_margin``). Counterexample to Lemma 3.8 as printed: eta 0.1
  for both robots, d = 0.3, centres 0.35 apart: ``0.35 - 0.3 - 0.05 = 0`` meets the paper's condition, but
  the points ``c_i + 0.05`` and ``c_j - 0.05`` of the two cells are 0.25 < d apart (``tests/test_composition``).
* **Every successor.** Definition 3.10 keeps an input if the *max* over successors of the change of dist is
  at least ``-gamma * dist_hat``; the proof of Lemma 3.11 uses the inequality for the successor that is
  actually reached, which the adversary (the disturbance) chooses. So the condition must hold for *every*
  successor: ``min_{x' in F(x, u)} dist_hat(x') >= (1 - gamma) * dist_hat(x)`` (``safety_condition``), which
  with ``gamma in (0, 1]`` and ``dist_hat(x) >= 0`` gives ``dist_hat(x') >= 0`` for every successor, hence
  ``dist >= 0`` for every concrete state in it (Lemma 3.8 with the sound margin).

Never the whole product: structure first
----------------------------------------
For each robot (``prepare_robot``) we compute, from its current cell, its *universe*: the cells reachable
under its allowed moves, which are

* **progress** moves, from the permissive controller ``C_i(x) = {u : every successor has a smaller
  value}`` (recomputed from the per-robot ``value`` and the model via the stencils of ``abstraction``; only
  non-dominated stencils, which is exact, and the first few per cell, fastest first, which is a restriction),
* **goal** moves in the robot's goal set ``G_i``: ``G_i`` is the controlled-invariant subset ``H_i`` of its
  target (a greatest fixed point: cells with an input whose successors all stay in ``H_i``) and the goal
  moves keep it there ("hold"). Where ``H_i`` is empty, ``G_i`` is the whole target and the robot
  **parks** there with its zero input, assumed to keep a stopped robot still (the disturbance bound models
  the error of driving, not drift at rest). This is the one modelling assumption beyond the paper, recorded
  in the file (``goal_kind``) and checked by ``verify_joint``. It is needed for the paper's R1: the
  unicycle at eta 0.1 with its disturbance cannot stay inside any target box in the abstraction (every
  step spreads its cell by a neighbour across its heading, which it can only correct by turning),
* **wait** moves (when asked): inputs whose successors all have a value that does not increase and lie
  within one cell of where progress alone would take the robot, so it can yield at a crossing.

and its *future masks*: for every universe cell, the blocks (the position cells) that the robot can sweep
from that cell on, hulls between samples included (a fixed point over the allowed moves). Robots whose masks
at the current cells are at least ``d_ij`` apart (exact box-to-box infinity-norm distance of unions of
cells) are decoupled: each keeps its own controller (its own reach game to ``G_i`` on its universe), and the
others can do anything allowed without ever coming within ``d_ij``. Only groups whose masks meet play a
joint game, built on the fly from the current joint cell by a depth-first AND-OR search over joint cells
keyed by int64 (``_joint_search``), restricted to joint moves of the per-robot allowed moves that satisfy
the corrected safety condition for every pair of the group and the hull separation between samples. The
joint graph is acyclic: every joint move makes at least one robot progress and none regress, so the sum of
the robots' potentials strictly decreases, and the backward fixed point of the reach game is one
post-order pass (a state's value is final when its successors' are). Joint cells whose robots' masks split
into mutually separated components are leaves: their value is the max of the components' values, each
component solved on its own (recursively; a single robot by its own game), so the search stops exploring
the product as soon as the robots can no longer interact. The joint target is every robot in its goal set
with all masks mutually separated (then holding and parking are safe forever).

The search takes the first joint move that wins, so the order in which it tries moves decides how large
the closed loop (and the search) gets. In a *priority* order the leading robot progresses first and the
others try waiting first; which robot leads is settled by small pair games (``priority_orders``); the
*concurrent* order tries progress first for everyone. ``compose`` tries move sets from the leanest
(progress only) to the widest (``MOVE_LEVELS``) and then lower-ranked targets.

Soundness (Theorem 3.13 with the corrections) is argued in ``compose``; ``verify_joint`` re-checks every
claim of a joint controller file independently of this module.
"""

from __future__ import annotations

import itertools
import json
import math
import resource
import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .abstraction import obstacle_mask, prune_stencils, successor_stencils, summed_area_table
from .errors import InputError, SymexpFailure
from .grid import Grid

# Float comparisons of distances are made this much on the safe side (metres).
EPS = 1e-9
KIND_PROGRESS, KIND_WAIT, KIND_GOAL, KIND_PARK = 0, 1, 2, 3
_MAX_MASK_WORDS = 192


# ------------------------------------------------------------------------------------------ distance function
def position_eta(eta) -> np.ndarray:
    """The position part ``(eta_x, eta_y)`` of a quantization vector."""
    return np.asarray(eta, dtype=float)[:2]


def sound_margin(eta_i, eta_j) -> float:
    """The corrected quantization margin of Lemma 3.8: ``max_q (eta_i,q + eta_j,q) / 2`` over positions.

    For states ``p_i``, ``p_j`` in cells of centres ``c_i``, ``c_j``:
    ``||p_i - p_j||_inf >= ||c_i - c_j||_inf - sound_margin(eta_i, eta_j)``.

    >>> sound_margin([0.1, 0.1, 0.0997], [0.1, 0.1])
    0.1
    """
    return float(np.max(position_eta(eta_i) + position_eta(eta_j)) / 2.0)


def paper_margin(eta_i, eta_j) -> float:
    """The margin Lemma 3.8 prints, ``max(eta_i, eta_j) / 2`` (unsound: kept to exhibit the counterexample)."""
    return float(max(np.max(position_eta(eta_i)), np.max(position_eta(eta_j))) / 2.0)


def dist(p_i, p_j, d_ij: float) -> float:
    """Paper eq. (6) on positions: ``||p_i - p_j||_inf - d_ij`` (metres; >= 0 means separated)."""
    return float(np.max(np.abs(np.asarray(p_i, float)[:2] - np.asarray(p_j, float)[:2])) - d_ij)


def dist_hat(c_i, c_j, d_ij: float, eta_i, eta_j) -> float:
    """The symbolic distance of two cells with centres ``c_i``, ``c_j``: ``dist(c) - sound_margin``.

    ``dist_hat >= 0`` implies ``dist(p_i, p_j) >= 0`` for every point of the two cells (Lemma 3.8, corrected).
    """
    return dist(c_i, c_j, d_ij) - sound_margin(eta_i, eta_j)


def box_distance(lo_a, hi_a, lo_b, hi_b) -> float:
    """Infinity-norm distance between the closed boxes ``[lo_a, hi_a]`` and ``[lo_b, hi_b]`` (positions)."""
    lo_a, hi_a, lo_b, hi_b = (np.asarray(v, dtype=float)[:2] for v in (lo_a, hi_a, lo_b, hi_b))
    gap = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return float(gap.max())


def safety_condition(h_now: float, h_next_min: float, gamma: float) -> bool:
    """Definition 3.10, corrected: keep a joint input iff ``min over successors of dist_hat`` is at least
    ``(1 - gamma) * dist_hat(now)`` (and, to be safe against rounding, positive)."""
    return h_next_min >= (1.0 - gamma) * h_now and h_next_min >= EPS


# ------------------------------------------------------------------------------------ per-robot controllers
@dataclass
class RobotController:
    """A per-robot reach controller in the form composition needs (from a file or from ``synthesis``).

    ``value``: int32 over ``grid.shape`` (-1 outside the winning domain, 0 in the target, k = worst-case
    steps). ``target``: ``(xmin, xmax, ymin, ymax)``. ``intersample``/``method``: how its abstraction was built.
    """

    robot: object
    grid: Grid
    value: np.ndarray
    inputs: np.ndarray
    target: tuple
    intersample: bool
    method: str
    map_digest: str
    source: str = ""

    @staticmethod
    def from_file(path) -> "RobotController":
        """Load a ``symexp synth`` controller file; bad files are ``InputError`` naming the file."""
        from .coordination import controller_from_file

        return RobotController.from_synthesis(controller_from_file(path), source=str(path))

    @staticmethod
    def from_synthesis(ctrl, source: str = "") -> "RobotController":
        return RobotController(robot=ctrl.robot, grid=ctrl.grid, value=ctrl.value, inputs=ctrl.inputs,
                               target=tuple(ctrl.target), intersample=ctrl.intersample, method=ctrl.method,
                               map_digest=ctrl.map_digest, source=source)


@dataclass
class RobotPlan:
    """One robot's part of the composition: its universe, allowed moves, goal set and future masks.

    Local cell ``l`` is the universe cell of flat grid index ``cells[l]`` (sorted ascending). Moves are CSR:
    the moves of cell ``l`` are ``mv_ptr[l]:mv_ptr[l+1]``, best first; move ``m`` applies input
    ``m_input[m]`` (row of ``inputs``), is of kind ``m_kind[m]`` (progress, wait, goal, park), its successors
    are the local cells ``m_succ[m_sp[m]:m_sp[m+1]]``, ``m_hull[m]`` is the closed box ``(x0, x1, y0, y1)``
    (metres) hull of the cell and its successor cells, ``m_crange[m]`` the range of their centres.
    ``phi`` is the potential (value, offset so that moves inside the target towards the hold set count as
    progress), ``single_value``/``single_move`` the robot's own reach game to its goal set on its universe.
    """

    id: str
    ctrl: RobotController
    state: np.ndarray
    goal_kind: str
    park_input: int
    cells: np.ndarray
    phi: np.ndarray
    goal: np.ndarray
    centers: np.ndarray
    cell_ij: np.ndarray
    mv_ptr: np.ndarray
    m_kind: np.ndarray
    m_input: np.ndarray
    m_hull: np.ndarray
    m_hull_ij: np.ndarray
    m_crange: np.ndarray
    m_sp: np.ndarray
    m_succ: np.ndarray
    single_value: np.ndarray
    single_move: np.ndarray
    start_local: int
    hold_cells: int
    stats: dict = field(default_factory=dict)
    masks: np.ndarray | None = None

    @property
    def size(self) -> int:
        return int(len(self.cells))

    @property
    def grid(self) -> Grid:
        return self.ctrl.grid

    @property
    def robot(self):
        return self.ctrl.robot


@nb.njit(cache=True)
def _slot_ok(i, j, k, s, slot_succ, slot_check, sat, obstacles, nk, periodic_k):
    """Does the transition (cell (i, j, k), slot s) exist (successors in the grid, checked box obstacle-free)?"""
    nx, ny = obstacles.shape
    if obstacles[i, j]:
        return False
    x0 = i + slot_check[s, 0]
    x1 = i + slot_check[s, 1]
    y0 = j + slot_check[s, 2]
    y1 = j + slot_check[s, 3]
    if x0 < 0 or y0 < 0 or x1 >= nx or y1 >= ny:
        return False
    if i + slot_succ[s, 0] < 0 or i + slot_succ[s, 1] >= nx or j + slot_succ[s, 2] < 0 or j + slot_succ[s, 3] >= ny:
        return False
    if not periodic_k and (k + slot_succ[s, 4] < 0 or k + slot_succ[s, 5] >= nk):
        return False
    return sat[x1 + 1, y1 + 1] - sat[x0, y1 + 1] - sat[x1 + 1, y0] + sat[x0, y0] == 0


@nb.njit(cache=True)
def _succ_range(i, j, k, s, slot_succ, flat, ny, nk, periodic_k, lo_hi):
    """Min and max of ``flat`` (an int32 grid array) over the successors of (i, j, k) under slot s."""
    lo = np.int64(2 ** 40)
    hi = np.int64(-(2 ** 40))
    span = slot_succ[s, 5] - slot_succ[s, 4] + 1
    if span > nk:
        span = nk
    for a in range(i + slot_succ[s, 0], i + slot_succ[s, 1] + 1):
        for b in range(j + slot_succ[s, 2], j + slot_succ[s, 3] + 1):
            for t in range(span):
                kk = k + slot_succ[s, 4] + t
                if periodic_k:
                    kk %= nk
                v = flat[(a * ny + b) * nk + kk]
                if v < lo:
                    lo = v
                if v > hi:
                    hi = v
    lo_hi[0] = lo
    lo_hi[1] = hi


@nb.njit(cache=True)
def _hold_set(cand, slot_k_ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k):
    """Greatest fixed point inside ``cand`` (flat bool): cells with a slot whose successors all stay inside."""
    nx, ny, nk = shape3
    inside = cand.astype(np.int32)
    lo_hi = np.zeros(2, dtype=np.int64)
    changed = True
    while changed:
        changed = False
        for c in range(inside.shape[0]):
            if inside[c] == 0:
                continue
            k = c % nk
            j = (c // nk) % ny
            i = c // (nk * ny)
            keep = False
            for s in range(slot_k_ptr[k], slot_k_ptr[k + 1]):
                if not _slot_ok(i, j, k, s, slot_succ, slot_check, sat, obstacles, nk, periodic_k):
                    continue
                _succ_range(i, j, k, s, slot_succ, inside, ny, nk, periodic_k, lo_hi)
                if lo_hi[0] == 1:
                    keep = True
                    break
            if not keep:
                inside[c] = 0
                changed = True
    return inside > 0


@nb.njit(cache=True)
def _inner_potential(target, hold, slot_k_ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k):
    """Steps to the hold set inside the target (flat int32; -1 where it cannot be reached staying inside)."""
    nx, ny, nk = shape3
    w = np.full(target.shape[0], -1, dtype=np.int32)
    for c in range(target.shape[0]):
        if hold[c]:
            w[c] = 0
    # successors must stay in the target with a known, smaller w: use a shifted copy where outside = huge
    lo_hi = np.zeros(2, dtype=np.int64)
    rank = np.full(target.shape[0], 1 << 30, dtype=np.int32)
    for c in range(target.shape[0]):
        if hold[c]:
            rank[c] = 0
    level = 0
    changed = True
    while changed:
        changed = False
        level += 1
        newly = np.empty(0, dtype=np.int64)
        count = 0
        buf = np.empty(target.shape[0], dtype=np.int64)
        for c in range(target.shape[0]):
            if not target[c] or w[c] >= 0:
                continue
            k = c % nk
            j = (c // nk) % ny
            i = c // (nk * ny)
            for s in range(slot_k_ptr[k], slot_k_ptr[k + 1]):
                if not _slot_ok(i, j, k, s, slot_succ, slot_check, sat, obstacles, nk, periodic_k):
                    continue
                _succ_range(i, j, k, s, slot_succ, rank, ny, nk, periodic_k, lo_hi)
                if lo_hi[1] < level:
                    buf[count] = c
                    count += 1
                    break
        newly = buf[:count]
        for c in newly:
            w[c] = level
            rank[c] = level
            changed = True
    return w


@nb.njit(cache=True)
def _universe(start, phi, slot_k_ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k, goal_moves,
              wait_within):
    """Cells reachable from ``start`` under progress moves (all successors have a smaller, defined ``phi``),
    with ``goal_moves`` hold moves (``phi == 0``, all successors at ``phi == 0``), and wait moves (``phi``
    does not increase) whose successors all lie in ``wait_within`` (flat bool; all False: no waiting).
    Returns a flat bool mask."""
    nx, ny, nk = shape3
    seen = np.zeros(phi.shape[0], dtype=np.bool_)
    stack = np.empty(phi.shape[0], dtype=np.int64)
    top = 0
    seen[start] = True
    stack[top] = start
    top += 1
    lo_hi = np.zeros(2, dtype=np.int64)
    while top > 0:
        top -= 1
        c = stack[top]
        k = c % nk
        j = (c // nk) % ny
        i = c // (nk * ny)
        p = phi[c]
        for s in range(slot_k_ptr[k], slot_k_ptr[k + 1]):
            if not _slot_ok(i, j, k, s, slot_succ, slot_check, sat, obstacles, nk, periodic_k):
                continue
            _succ_range(i, j, k, s, slot_succ, phi, ny, nk, periodic_k, lo_hi)
            if lo_hi[0] < 0:
                continue
            if not (lo_hi[1] < p or (goal_moves and p == 0 and lo_hi[1] == 0)):
                if p == 0 or lo_hi[1] > p:
                    continue
                inside = True
                span = min(slot_succ[s, 5] - slot_succ[s, 4] + 1, nk)
                for a in range(i + slot_succ[s, 0], i + slot_succ[s, 1] + 1):
                    for b in range(j + slot_succ[s, 2], j + slot_succ[s, 3] + 1):
                        for t in range(span):
                            kk = k + slot_succ[s, 4] + t
                            if periodic_k:
                                kk %= nk
                            if not wait_within[(a * ny + b) * nk + kk]:
                                inside = False
                if not inside:
                    continue
            span = slot_succ[s, 5] - slot_succ[s, 4] + 1
            if span > nk:
                span = nk
            for a in range(i + slot_succ[s, 0], i + slot_succ[s, 1] + 1):
                for b in range(j + slot_succ[s, 2], j + slot_succ[s, 3] + 1):
                    for t in range(span):
                        kk = k + slot_succ[s, 4] + t
                        if periodic_k:
                            kk %= nk
                        cc = (a * ny + b) * nk + kk
                        if not seen[cc]:
                            seen[cc] = True
                            stack[top] = cc
                            top += 1
    return seen


@nb.njit(cache=True)
def _collect_moves(cells, local_of, phi, slot_k_ptr, slot_succ, slot_check, slot_input, sat, obstacles, shape3,
                   periodic_k, wait, park_input):
    """The allowed moves of every universe cell, classified (see ``RobotPlan``): per move its cell, kind,
    slot (-1: park), largest successor potential and successor count."""
    nx, ny, nk = shape3
    n = cells.shape[0]
    lo_hi = np.zeros(2, dtype=np.int64)
    cap = n * 8 + 16
    m_cell = np.empty(cap, dtype=np.int64)
    m_kind = np.empty(cap, dtype=np.int8)
    m_slot = np.empty(cap, dtype=np.int64)
    m_smax = np.empty(cap, dtype=np.int64)
    m_cnt = np.empty(cap, dtype=np.int64)
    nm = 0
    for l in range(n):
        c = cells[l]
        k = c % nk
        j = (c // nk) % ny
        i = c // (nk * ny)
        p = phi[c]
        for s in range(slot_k_ptr[k], slot_k_ptr[k + 1]):
            if not _slot_ok(i, j, k, s, slot_succ, slot_check, sat, obstacles, nk, periodic_k):
                continue
            _succ_range(i, j, k, s, slot_succ, phi, ny, nk, periodic_k, lo_hi)
            if lo_hi[0] < 0:
                continue
            kind = -1
            if lo_hi[1] < p:
                kind = 0
            elif p == 0:
                # in the goal set: holders hold (successors stay in it); parkers only park
                if park_input < 0 and lo_hi[1] == 0:
                    kind = 2
            elif wait and lo_hi[1] <= p:
                _succ_range(i, j, k, s, slot_succ, local_of, ny, nk, periodic_k, lo_hi)
                if lo_hi[0] >= 0:
                    kind = 1
                _succ_range(i, j, k, s, slot_succ, phi, ny, nk, periodic_k, lo_hi)
            if kind < 0:
                continue
            if nm == cap:
                cap *= 2
                m_cell = np.concatenate((m_cell, np.empty(cap - nm, dtype=np.int64)))
                m_kind = np.concatenate((m_kind, np.empty(cap - nm, dtype=np.int8)))
                m_slot = np.concatenate((m_slot, np.empty(cap - nm, dtype=np.int64)))
                m_smax = np.concatenate((m_smax, np.empty(cap - nm, dtype=np.int64)))
                m_cnt = np.concatenate((m_cnt, np.empty(cap - nm, dtype=np.int64)))
            span = min(slot_succ[s, 5] - slot_succ[s, 4] + 1, nk)
            m_cell[nm] = l
            m_kind[nm] = kind
            m_slot[nm] = s
            m_smax[nm] = lo_hi[1]
            m_cnt[nm] = (slot_succ[s, 1] - slot_succ[s, 0] + 1) * (slot_succ[s, 3] - slot_succ[s, 2] + 1) * span
            nm += 1
        if park_input >= 0 and p == 0:
            if nm == cap:
                cap *= 2
                m_cell = np.concatenate((m_cell, np.empty(cap - nm, dtype=np.int64)))
                m_kind = np.concatenate((m_kind, np.empty(cap - nm, dtype=np.int8)))
                m_slot = np.concatenate((m_slot, np.empty(cap - nm, dtype=np.int64)))
                m_smax = np.concatenate((m_smax, np.empty(cap - nm, dtype=np.int64)))
                m_cnt = np.concatenate((m_cnt, np.empty(cap - nm, dtype=np.int64)))
            m_cell[nm] = l
            m_kind[nm] = 3
            m_slot[nm] = -1
            m_smax[nm] = 0
            m_cnt[nm] = 1
            nm += 1
    return m_cell[:nm].copy(), m_kind[:nm].copy(), m_slot[:nm].copy(), m_smax[:nm].copy(), m_cnt[:nm].copy()


@nb.njit(cache=True)
def _emit_moves(order, m_cell, m_kind, m_slot, m_cnt, cells, local_of, slot_succ, slot_input, shape3, periodic_k,
                park_input):
    """CSR arrays of the moves in ``order`` (grouped by cell): kinds, inputs, successor index boxes and the
    successor local cells."""
    nx, ny, nk = shape3
    n = cells.shape[0]
    nm = order.shape[0]
    mv_ptr = np.zeros(n + 1, dtype=np.int64)
    out_kind = np.empty(nm, dtype=np.int8)
    out_input = np.empty(nm, dtype=np.int32)
    out_box = np.empty((nm, 4), dtype=np.int64)
    sp = np.zeros(nm + 1, dtype=np.int64)
    for q in range(nm):
        m = order[q]
        mv_ptr[m_cell[m] + 1] += 1
        sp[q + 1] = sp[q] + m_cnt[m]
    for l in range(n):
        mv_ptr[l + 1] += mv_ptr[l]
    succ = np.empty(sp[nm], dtype=np.int32)
    for q in range(nm):
        m = order[q]
        l = m_cell[m]
        c = cells[l]
        k = c % nk
        j = (c // nk) % ny
        i = c // (nk * ny)
        out_kind[q] = m_kind[m]
        s = m_slot[m]
        if s < 0:
            out_input[q] = park_input
            out_box[q, 0] = i
            out_box[q, 1] = i
            out_box[q, 2] = j
            out_box[q, 3] = j
            succ[sp[q]] = l
            continue
        out_input[q] = slot_input[s]
        out_box[q, 0] = i + slot_succ[s, 0]
        out_box[q, 1] = i + slot_succ[s, 1]
        out_box[q, 2] = j + slot_succ[s, 2]
        out_box[q, 3] = j + slot_succ[s, 3]
        span = min(slot_succ[s, 5] - slot_succ[s, 4] + 1, nk)
        t0 = sp[q]
        for a in range(i + slot_succ[s, 0], i + slot_succ[s, 1] + 1):
            for b in range(j + slot_succ[s, 2], j + slot_succ[s, 3] + 1):
                for t in range(span):
                    kk = k + slot_succ[s, 4] + t
                    if periodic_k:
                        kk %= nk
                    succ[t0] = local_of[(a * ny + b) * nk + kk]
                    t0 += 1
    return mv_ptr, out_kind, out_input, out_box, sp, succ


@nb.njit(cache=True)
def _single_game(order, goal, mv_ptr, m_kind, m_sp, m_succ):
    """The robot's own reach game to its goal set on its universe (cells in increasing potential).

    Progress moves strictly decrease the potential, so one pass in that order is the fixed point.
    Returns ``(value, move)``: value 0 in the goal (move: its first goal or park move), -1 if losing.
    """
    n = goal.shape[0]
    value = np.full(n, -1, dtype=np.int32)
    move = np.full(n, -1, dtype=np.int64)
    for q in range(n):
        l = order[q]
        if goal[l]:
            for m in range(mv_ptr[l], mv_ptr[l + 1]):
                if m_kind[m] >= 2:
                    value[l] = 0
                    move[l] = m
                    break
            continue
        best = -1
        for m in range(mv_ptr[l], mv_ptr[l + 1]):
            if m_kind[m] != 0:
                continue
            worst = -1
            ok = True
            for t in range(m_sp[m], m_sp[m + 1]):
                v = value[m_succ[t]]
                if v < 0:
                    ok = False
                    break
                if v > worst:
                    worst = v
            if ok and (best < 0 or worst + 1 < best):
                best = worst + 1
                move[l] = m
        value[l] = best
    return value, move


def _zero_input(inputs: np.ndarray) -> int:
    hits = np.nonzero(np.all(np.abs(inputs) < 1e-12, axis=1))[0]
    return int(hits[0]) if len(hits) else -1


def _dilate_cells(mask: np.ndarray, r_xy: int, r_k: int, periodic_k: bool) -> np.ndarray:
    """Chebyshev dilation of a cell mask ``(nx, ny, nk)`` by ``r_xy`` position cells and ``r_k`` headings."""
    out = mask.copy()
    nx, ny, nk = mask.shape
    for axis, r in ((0, r_xy), (1, r_xy), (2, r_k)):
        src = out.copy()
        for s in range(1, r + 1):
            if axis == 2 and periodic_k:
                out |= np.roll(src, s, axis=2) | np.roll(src, -s, axis=2)
                continue
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(s, None), slice(None, -s)
            out[tuple(lo)] |= src[tuple(hi)]
            out[tuple(hi)] |= src[tuple(lo)]
    return out


@nb.njit(cache=True)
def _closure(start, mv_ptr, m_sp, m_succ):
    """Local cells reachable from ``start`` under the moves of the CSR."""
    n = mv_ptr.shape[0] - 1
    seen = np.zeros(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    seen[start] = True
    stack[0] = start
    top = 1
    while top > 0:
        top -= 1
        l = stack[top]
        for m in range(mv_ptr[l], mv_ptr[l + 1]):
            for t in range(m_sp[m], m_sp[m + 1]):
                s = m_succ[t]
                if not seen[s]:
                    seen[s] = True
                    stack[top] = s
                    top += 1
    return seen


def prepare_robot(robot_id: str, ctrl: RobotController, state, occ_map=None, wait: bool = True,
                  wait_cells: int = 1, max_progress: int = 2 ** 30, max_wait: int = 2 ** 30) -> RobotPlan:
    """Universe, allowed moves, goal set and own reach game of one robot from its current ``state``.

    ``occ_map`` gives the obstacles for the transition checks; without it, a position cell counts as free only
    if some cell above it is in the controller's winning domain (which synthesis made obstacle-free).
    ``wait``: also allow wait moves, whose successors must lie within ``wait_cells`` position cells (and one
    heading cell) of the cells the robot reaches by progress alone, so waiting never takes a robot far from
    where it would go anyway. ``max_progress``/``max_wait`` keep only the first moves of each kind per cell
    (best first: fastest progress, then heading for the target's centre; waiting: staying closest to the
    cell), and the universe shrinks to what those reach: fewer choices, smaller futures, earlier decoupling.
    Raises ``SymexpFailure`` when the state is outside the controller's winning domain or the robot has no
    goal set (no hold set and no zero input to park with).
    """
    t0 = time.perf_counter()
    robot, grid = ctrl.robot, ctrl.grid
    nx, ny, nk = grid.shape3
    periodic_k = bool(grid.ndim > 2 and grid.periodic[2])
    value = np.asarray(ctrl.value, dtype=np.int32).reshape(nx, ny, nk)
    state = np.asarray(state, dtype=float)[: grid.ndim]
    idx = grid.cell_of(state)
    if not grid.contains(idx)[0]:
        raise SymexpFailure(f"robot {robot_id}: state {state.round(3).tolist()} is outside its controller's grid")
    if grid.ndim == 2:
        start = (int(idx[0, 0]) * ny + int(idx[0, 1])) * nk
    else:
        start = (int(idx[0, 0]) * ny + int(idx[0, 1])) * nk + int(idx[0, 2])
    if value.ravel()[start] < 0:
        raise SymexpFailure(f"robot {robot_id}: state {state.round(3).tolist()} is outside the winning domain of "
                            f"its controller for target {tuple(round(t, 3) for t in ctrl.target)}")
    if occ_map is not None:
        obstacles = obstacle_mask(occ_map, grid, robot.radius)
    else:
        obstacles = ~(value >= 0).any(axis=2)
    sat = summed_area_table(obstacles)
    inputs = np.asarray(ctrl.inputs, dtype=float)
    stencils = successor_stencils(robot, grid, inputs, intersample=ctrl.intersample, method=ctrl.method)
    ptr, kept = prune_stencils(stencils, nk)
    slot_k = np.repeat(np.arange(nk), np.diff(ptr))
    slot_succ = stencils.succ[slot_k, kept].astype(np.int64)
    slot_check = stencils.check[slot_k, kept].astype(np.int64)
    slot_input = kept.astype(np.int64)
    shape3 = (nx, ny, nk)
    flat_value = value.ravel()
    target = flat_value == 0
    hold = _hold_set(target, ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k)
    park_input = -1
    if hold.any():
        goal_kind = "hold"
        w = _inner_potential(target, hold, ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k)
        offset = int(w.max(initial=0))
        phi = np.where(flat_value > 0, flat_value + offset, np.where(target, w, -1)).astype(np.int32)
    else:
        park_input = _zero_input(inputs)
        if park_input < 0:
            raise SymexpFailure(f"robot {robot_id}: no cell of its target is controlled invariant and it has no "
                                f"zero input to park with")
        goal_kind = "park"
        phi = flat_value.astype(np.int32)
    if phi[start] < 0:
        raise SymexpFailure(f"robot {robot_id}: its cell is in the target but cannot reach the target's hold set")
    no_wait = np.zeros(phi.shape[0], dtype=np.bool_)
    seen = _universe(start, phi, ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k,
                     goal_kind == "hold", no_wait)
    funnel = int(seen.sum())
    if wait and wait_cells > 0:
        near = _dilate_cells(seen.reshape(nx, ny, nk), wait_cells, 1 if nk > 1 else 0, periodic_k).ravel()
        seen = _universe(start, phi, ptr, slot_succ, slot_check, sat, obstacles, shape3, periodic_k,
                         goal_kind == "hold", near & (phi >= 0))
    cells = np.nonzero(seen)[0].astype(np.int64)
    local_of = np.full(seen.shape[0], -1, dtype=np.int32)
    local_of[cells] = np.arange(len(cells), dtype=np.int32)
    r_cell, r_kind, r_slot, r_smax, r_cnt = _collect_moves(
        cells, local_of, phi, ptr, slot_succ, slot_check, slot_input, sat, obstacles, shape3, periodic_k,
        bool(wait), park_input)
    ci = cells // (nk * ny)
    cj = (cells // nk) % ny
    cell_ij = np.stack([ci, cj], axis=1)
    eta = grid.eta
    centers = np.stack([grid.lower[0] + (ci + 0.5) * eta[0], grid.lower[1] + (cj + 0.5) * eta[1]], axis=1)
    # best first: progress, wait, goal, park; progress: fastest, then heading for the target's centre; wait:
    # fewest successors, then closest to where the robot is now (so a waiting robot hovers around its
    # start instead of drifting). The joint search tries moves in this order.
    box = slot_succ[np.maximum(r_slot, 0), :4].astype(float)
    box[r_slot < 0] = 0.0
    shift = np.stack([(box[:, 0] + box[:, 1]) / 2 * eta[0], (box[:, 2] + box[:, 3]) / 2 * eta[1]], axis=1)
    aim = np.array([(ctrl.target[0] + ctrl.target[1]) / 2, (ctrl.target[2] + ctrl.target[3]) / 2])
    to_target = np.hypot(*(centers[r_cell] + shift - aim).T)
    anchor = centers[int(local_of[start])]
    spread = np.hypot(*(centers[r_cell] + shift - anchor).T)
    tie1 = np.where(r_kind == KIND_PROGRESS, r_smax, r_cnt).astype(float)
    tie2 = np.where(r_kind == KIND_PROGRESS, to_target, spread)
    order = np.lexsort((r_cnt, tie2, tie1, r_kind, r_cell))
    # keep the first moves of each kind per cell, then the cells reachable under the kept moves
    first = np.r_[True, (r_cell[order][1:] != r_cell[order][:-1]) | (r_kind[order][1:] != r_kind[order][:-1])]
    start_of_run = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
    rank = np.arange(len(order)) - start_of_run
    limit = np.select([r_kind[order] == KIND_PROGRESS, r_kind[order] == KIND_WAIT], [max_progress, max_wait],
                      default=2 ** 30)
    order = order[rank < limit]
    mv_ptr, m_kind, m_input, m_box, m_sp, m_succ = _emit_moves(
        order, r_cell, r_kind, r_slot, r_cnt, cells, local_of, slot_succ, slot_input, shape3, periodic_k, park_input)
    reach = _closure(int(local_of[start]), mv_ptr, m_sp, m_succ)
    if not reach.all():
        keep_cells = np.nonzero(reach)[0]
        cells = cells[keep_cells]
        local_of[:] = -1
        local_of[cells] = np.arange(len(cells), dtype=np.int32)
        keep = reach[r_cell[order]]
        order = order[keep]
        r_cell = np.searchsorted(keep_cells, r_cell)
        mv_ptr, m_kind, m_input, m_box, m_sp, m_succ = _emit_moves(
            order, r_cell, r_kind, r_slot, r_cnt, cells, local_of, slot_succ, slot_input, shape3, periodic_k,
            park_input)
        ci = cells // (nk * ny)
        cj = (cells // nk) % ny
        cell_ij = np.stack([ci, cj], axis=1)
        centers = np.stack([grid.lower[0] + (ci + 0.5) * eta[0], grid.lower[1] + (cj + 0.5) * eta[1]], axis=1)
    mcell = np.repeat(np.arange(len(cells)), np.diff(mv_ptr))
    hi0 = np.minimum(m_box[:, 0], ci[mcell])
    hi1 = np.maximum(m_box[:, 1], ci[mcell])
    hj0 = np.minimum(m_box[:, 2], cj[mcell])
    hj1 = np.maximum(m_box[:, 3], cj[mcell])
    m_hull_ij = np.stack([hi0, hi1, hj0, hj1], axis=1)
    m_hull = np.stack([grid.lower[0] + hi0 * eta[0], grid.lower[0] + (hi1 + 1) * eta[0],
                       grid.lower[1] + hj0 * eta[1], grid.lower[1] + (hj1 + 1) * eta[1]], axis=1)
    m_crange = np.stack([grid.lower[0] + (m_box[:, 0] + 0.5) * eta[0], grid.lower[0] + (m_box[:, 1] + 0.5) * eta[0],
                         grid.lower[1] + (m_box[:, 2] + 0.5) * eta[1], grid.lower[1] + (m_box[:, 3] + 0.5) * eta[1]],
                        axis=1)
    lphi = phi[cells]
    goal = lphi == 0
    order = np.argsort(lphi, kind="stable")
    single_value, single_move = _single_game(order, goal, mv_ptr, m_kind, m_sp, m_succ)
    start_local = int(local_of[start])
    if single_value[start_local] < 0:
        raise SymexpFailure(f"robot {robot_id}: cannot reach its goal set from its state on its own")
    kinds = np.bincount(m_kind, minlength=4)
    stats = {"universe_cells": int(len(cells)), "progress_cells": funnel, "moves": int(len(m_kind)),
             "progress_moves": int(kinds[0]), "wait_moves": int(kinds[1]), "goal_moves": int(kinds[2] + kinds[3]),
             "goal_kind": goal_kind, "hold_cells": int(hold.sum()), "target_cells": int(target.sum()),
             "start_value": int(flat_value[start]), "single_value": int(single_value[start_local]),
             "prepare_s": round(time.perf_counter() - t0, 4)}
    return RobotPlan(id=robot_id, ctrl=ctrl, state=state, goal_kind=goal_kind, park_input=park_input, cells=cells,
                     phi=lphi, goal=goal, centers=centers, cell_ij=cell_ij, mv_ptr=mv_ptr, m_kind=m_kind,
                     m_input=m_input, m_hull=m_hull, m_hull_ij=m_hull_ij, m_crange=m_crange, m_sp=m_sp,
                     m_succ=m_succ, single_value=single_value, single_move=single_move, start_local=start_local,
                     hold_cells=int(hold.sum()), stats=stats)


# ------------------------------------------------------------------------------------------ future masks
@dataclass(frozen=True)
class BlockGrid:
    """The raster of the future masks: blocks ``[lower + b * size, lower + (b + 1) * size)`` per axis.

    A mask is ``shape[0]`` rows (x blocks) of ``words`` uint64 words each; bit ``by`` of row ``bx`` is block
    ``(bx, by)``. Where every robot's position cells are blocks (same eta, aligned grids: the default) a mask
    is an exact union of cells and the coupling test below is the exact box-to-box distance; otherwise hulls
    are rasterized outward (conservative).
    """

    lower: np.ndarray
    size: np.ndarray
    shape: tuple[int, int]

    @property
    def words(self) -> int:
        return (self.shape[1] + 63) // 64

    @property
    def mask_words(self) -> int:
        return self.shape[0] * self.words

    def radius(self, d: float) -> tuple[int, int]:
        """Blocks ``(rx, ry)``: two closed blocks ``delta`` apart are closer than ``d`` iff
        ``|delta_x| <= rx and |delta_y| <= ry`` (their gap is ``(|delta| - 1) * size``); rounded up."""
        return tuple(int(math.ceil(d / float(s) + EPS)) for s in self.size)

    def to_npz(self) -> dict:
        return {"block_lower": np.asarray(self.lower, float), "block_size": np.asarray(self.size, float),
                "block_shape": np.asarray(self.shape, np.int64)}


def block_grid_for(plans) -> BlockGrid:
    """A block raster covering every hull of every robot's moves; blocks are the robots' cells when they share
    a position eta, doubled until a mask fits in ``_MAX_MASK_WORDS`` words."""
    etas = np.array([position_eta(p.grid.eta) for p in plans])
    size = etas.min(axis=0)
    lo = np.min([p.m_hull[:, [0, 2]].min(axis=0) for p in plans], axis=0)
    hi = np.max([p.m_hull[:, [1, 3]].max(axis=0) for p in plans], axis=0)
    while True:
        lower = np.floor(lo / size + EPS) * size
        shape = tuple(int(v) for v in np.ceil((hi - lower) / size - EPS))
        grid = BlockGrid(lower=lower, size=size.copy(), shape=(max(shape[0], 1), max(shape[1], 1)))
        if grid.mask_words <= _MAX_MASK_WORDS:
            return grid
        size = size * 2.0


def hull_blocks(plan: RobotPlan, blocks: BlockGrid) -> np.ndarray:
    """Block index ranges ``(bx0, bx1, by0, by1)`` (inclusive) covering each move's hull box."""
    eta = position_eta(plan.grid.eta)
    offset = (plan.grid.lower[:2] - blocks.lower) / blocks.size
    exact = (np.all(np.abs(eta - blocks.size) <= 1e-12 * blocks.size)
             and np.all(np.abs(offset - np.round(offset)) < 1e-6))
    if exact:
        off = np.round(offset).astype(np.int64)
        out = plan.m_hull_ij.copy()
        out[:, 0:2] += off[0]
        out[:, 2:4] += off[1]
        return out
    h = plan.m_hull
    bx0 = np.floor((h[:, 0] - blocks.lower[0]) / blocks.size[0]).astype(np.int64)
    bx1 = np.ceil((h[:, 1] - blocks.lower[0]) / blocks.size[0]).astype(np.int64) - 1
    by0 = np.floor((h[:, 2] - blocks.lower[1]) / blocks.size[1]).astype(np.int64)
    by1 = np.ceil((h[:, 3] - blocks.lower[1]) / blocks.size[1]).astype(np.int64) - 1
    out = np.stack([bx0, np.maximum(bx1, bx0), by0, np.maximum(by1, by0)], axis=1)
    out[:, 0:2] = np.clip(out[:, 0:2], 0, blocks.shape[0] - 1)
    out[:, 2:4] = np.clip(out[:, 2:4], 0, blocks.shape[1] - 1)
    return out


@nb.njit(cache=True)
def _fill_rect(mask, bx0, bx1, by0, by1, words):
    for bx in range(bx0, bx1 + 1):
        for by in range(by0, by1 + 1):
            mask[bx * words + (by >> 6)] |= np.uint64(1) << np.uint64(by & 63)


@nb.njit(cache=True)
def _future_masks(order, phi, mv_ptr, m_sp, m_succ, mblocks, nwords, words):
    """Fixed point ``mask[l] = hulls of l's moves | masks of their successors``, level by level of the
    potential: progress successors lie on lower, finished levels; wait and hold moves stay on the level,
    so each level is swept until it settles."""
    n = order.shape[0]
    masks = np.zeros((n, nwords), dtype=np.uint64)
    for l in range(n):
        for m in range(mv_ptr[l], mv_ptr[l + 1]):
            _fill_rect(masks[l], mblocks[m, 0], mblocks[m, 1], mblocks[m, 2], mblocks[m, 3], words)
    sweeps = 0
    start = 0
    while start < n:
        stop = start
        while stop < n and phi[order[stop]] == phi[order[start]]:
            stop += 1
        level = phi[order[start]]
        first = True
        changed = True
        while changed:
            changed = False
            sweeps += 1
            for q in range(start, stop):
                l = order[q]
                row = masks[l]
                for m in range(mv_ptr[l], mv_ptr[l + 1]):
                    for t in range(m_sp[m], m_sp[m + 1]):
                        s = m_succ[t]
                        # lower levels are final: they only need merging on the first sweep
                        if s == l or (not first and phi[s] != level):
                            continue
                        other = masks[s]
                        for w in range(nwords):
                            v = row[w] | other[w]
                            if v != row[w]:
                                row[w] = v
                                changed = True
            first = False
        start = stop
    return masks, sweeps


def future_masks(plan: RobotPlan, blocks: BlockGrid) -> np.ndarray:
    """For every universe cell, the blocks the robot can sweep from it on (``(n, mask_words)`` uint64)."""
    order = np.argsort(plan.phi, kind="stable")
    masks, sweeps = _future_masks(order, plan.phi, plan.mv_ptr, plan.m_sp, plan.m_succ, hull_blocks(plan, blocks),
                                  blocks.mask_words, blocks.words)
    plan.stats["mask_sweeps"] = int(sweeps)
    return masks


@nb.njit(cache=True)
def _dilate(masks, nbx, words, rx, ry):
    """Chebyshev dilation of every mask by ``rx`` rows and ``ry`` bits."""
    n = masks.shape[0]
    out = np.zeros_like(masks)
    tmp = np.zeros(nbx * words, dtype=np.uint64)
    for l in range(n):
        src = masks[l]
        tmp[:] = 0
        for bx in range(nbx):
            for s in range(-ry, ry + 1):
                ws = abs(s) >> 6
                bs = np.uint64(abs(s) & 63)
                for w in range(words):
                    if s >= 0:
                        a = w - ws
                        if a < 0:
                            continue
                        v = src[bx * words + a] << bs
                        if bs != 0 and a - 1 >= 0:
                            v |= src[bx * words + a - 1] >> (np.uint64(64) - bs)
                    else:
                        a = w + ws
                        if a >= words:
                            continue
                        v = src[bx * words + a] >> bs
                        if bs != 0 and a + 1 < words:
                            v |= src[bx * words + a + 1] << (np.uint64(64) - bs)
                    tmp[bx * words + w] |= v
        row = out[l]
        for bx in range(nbx):
            for t in range(max(0, bx - rx), min(nbx, bx + rx + 1)):
                for w in range(words):
                    row[bx * words + w] |= tmp[t * words + w]
    return out


def dilate_masks(masks: np.ndarray, blocks: BlockGrid, d: float) -> np.ndarray:
    """The blocks closer than ``d`` (infinity norm, closed blocks) to each mask; bits beyond the raster's
    last row of bits are cleared."""
    rx, ry = blocks.radius(d)
    out = _dilate(masks, blocks.shape[0], blocks.words, rx, ry)
    tail = blocks.shape[1] % 64
    if tail:
        keep = np.uint64((1 << tail) - 1)
        out.reshape(len(out), blocks.shape[0], blocks.words)[:, :, -1] &= keep
    return out


def masks_apart(dilated_i: np.ndarray, mask_j: np.ndarray) -> bool:
    """Two robots' futures are at least d apart iff robot j's mask misses i's mask dilated by d."""
    return not np.any(dilated_i & mask_j)


def coupling_components(plans, locals_, dilated, masks) -> list[list[int]]:
    """Connected components of the coupling graph of the robots ``range(len(plans))`` at local cells."""
    n = len(plans)
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i in range(n):
        for j in range(i + 1, n):
            if not masks_apart(dilated[i][j][locals_[i]], masks[j][locals_[j]]):
                parent[find(i)] = find(j)
    groups = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted(groups.values())


# ------------------------------------------------------------------------------------------- the joint game
# The memo of the joint search is an open-addressing table ``tab`` of int64 pairs (key, meta), so a lookup
# touches one cache line: meta = status | kind << 8 | (value + 1) << 16, status 1 open, 2 won, 3 lost;
# kind 0 searched, 1 split into components. An empty slot has key -1.
_OPEN = 1


@nb.njit(cache=True)
def _hslot(tab, key, hmask):
    """Slot of ``key`` in the table, or the empty slot where it would go."""
    x = np.uint64(key)
    x ^= x >> np.uint64(33)
    x *= np.uint64(0xFF51AFD7ED558CCD)
    x ^= x >> np.uint64(33)
    i = np.int64(x & np.uint64(hmask))
    while tab[i, 0] != -1 and tab[i, 0] != key:
        i = (i + 1) & hmask
    return i


@nb.njit(cache=True)
def _meta(status, kind, value):
    return status | (kind << 8) | ((value + 1) << 16)


@nb.njit(cache=True)
def _status(meta):
    return meta & 255


@nb.njit(cache=True)
def _kind(meta):
    return (meta >> 8) & 255


@nb.njit(cache=True)
def _value(meta):
    return (meta >> 16) - 1


@nb.njit(cache=True)
def _coupled(i, li, j, lj, off, dil, dil_off, masks):
    a = dil_off[i, j] + li
    b = off[j] + lj
    for w in range(masks.shape[1]):
        if dil[a, w] & masks[b, w]:
            return True
    return False


@nb.njit(cache=True)
def _components(loc, off, dil, dil_off, masks, comp):
    """Label the robots present in ``loc`` (local cell >= 0) by coupling component; returns the count."""
    n = loc.shape[0]
    parent = np.arange(n)
    for i in range(n):
        if loc[i] < 0:
            continue
        for j in range(i + 1, n):
            if loc[j] < 0:
                continue
            if _coupled(i, loc[i], j, loc[j], off, dil, dil_off, masks):
                a = i
                while parent[a] != a:
                    a = parent[a]
                b = j
                while parent[b] != b:
                    b = parent[b]
                if a != b:
                    parent[max(a, b)] = min(a, b)
    count = 0
    for i in range(n):
        comp[i] = -1
    for i in range(n):
        if loc[i] < 0:
            continue
        a = i
        while parent[a] != a:
            a = parent[a]
        if comp[a] < 0:
            comp[a] = count
            count += 1
        comp[i] = comp[a]
    return count


@nb.njit(cache=True)
def _pair_safe(ga, gb, ma, mb, dab, mab, gamma, hull_check, c_cen, m_hull, m_cr):
    """The corrected safety condition for one pair under one pair of moves (and the hull separation)."""
    h_now = max(abs(c_cen[ga, 0] - c_cen[gb, 0]), abs(c_cen[ga, 1] - c_cen[gb, 1])) - mab - dab
    gx = max(0.0, max(m_cr[mb, 0] - m_cr[ma, 1], m_cr[ma, 0] - m_cr[mb, 1]))
    gy = max(0.0, max(m_cr[mb, 2] - m_cr[ma, 3], m_cr[ma, 2] - m_cr[mb, 3]))
    h_next = max(gx, gy) - mab - dab
    if h_next < (1.0 - gamma) * h_now or h_next < 1e-9:
        return False
    if hull_check:
        hx = max(0.0, max(m_hull[mb, 0] - m_hull[ma, 1], m_hull[ma, 0] - m_hull[mb, 1]))
        hy = max(0.0, max(m_hull[mb, 2] - m_hull[ma, 3], m_hull[ma, 2] - m_hull[mb, 3]))
        if max(hx, hy) < dab + 1e-9:
            return False
    return True


@nb.njit(cache=True)
def _move(g, rank, wait_first, c_mvs, c_np, c_nw):
    """Move of rank ``rank`` at global cell g: progress moves first, or wait moves first (a robot that yields)."""
    if wait_first:
        if rank < c_nw[g]:
            return c_mvs[g] + c_np[g] + rank
        if rank < c_nw[g] + c_np[g]:
            return c_mvs[g] + rank - c_nw[g]
    return c_mvs[g] + rank


@nb.njit(cache=True)
def _init_frame(f, key, slot, n_loc, off, stride, c_phi, c_mvs, c_mve, masks, dil, dil_off, prio,
                f_slot, f_kind, f_loc, f_rank, f_nm, f_sidx, f_phase, f_max, f_comp, f_ncomp, f_ci, f_base, f_wf,
                f_scan):
    """Start the post-order visit of joint state ``key``: decode it, split it or set up its joint moves."""
    n = n_loc.shape[0]
    f_slot[f] = slot
    base = 0
    all_goal = True
    for r in range(n):
        dg = (key // stride[r]) % (n_loc[r] + 1)
        if dg == n_loc[r]:
            f_loc[f, r] = -1
            base += n_loc[r] * stride[r]
        else:
            f_loc[f, r] = dg
            if c_phi[off[r] + dg] != 0:
                all_goal = False
    f_base[f] = base
    f_max[f] = 0
    f_scan[f] = False
    ncomp = _components(f_loc[f], off, dil, dil_off, masks, f_comp[f])
    f_ncomp[f] = ncomp
    f_ci[f] = 0
    if ncomp > 1:
        f_kind[f] = 1
        return
    f_kind[f] = 0
    f_phase[f] = 3 if all_goal else 0
    # priority: the present robot of smallest prio progresses first, the others try waiting first
    # (all progress first when every prio is equal: the concurrent order)
    lead = -1
    for r in range(n):
        if f_loc[f, r] >= 0 and (lead < 0 or prio[r] < prio[lead]):
            lead = r
    for r in range(n):
        f_wf[f, r] = f_loc[f, r] >= 0 and prio[r] > prio[lead]
        f_rank[f, r] = 0
        f_sidx[f, r] = 0
        if f_loc[f, r] >= 0:
            g = off[r] + f_loc[f, r]
            f_nm[f, r] = c_mve[g] - c_mvs[g]
            if f_nm[f, r] == 0:
                f_phase[f] = 3


@nb.njit(cache=True)
def _check_tuple(f, off, f_loc, f_rank, f_wf, c_mvs, c_np, c_nw, m_kind, d, marg, gamma, hull_check, c_cen,
                 m_hull, m_cr):
    """-1 if the joint move of frame f is allowed, else the robot after which the odometer may skip."""
    n = f_loc.shape[1]
    progress = False
    last = -1
    for b in range(n):
        if f_loc[f, b] < 0:
            continue
        last = b
        gb = off[b] + f_loc[f, b]
        mb = _move(gb, f_rank[f, b], f_wf[f, b], c_mvs, c_np, c_nw)
        if m_kind[mb] == 0:
            progress = True
        for a in range(b):
            if f_loc[f, a] < 0:
                continue
            ga = off[a] + f_loc[f, a]
            ma = _move(ga, f_rank[f, a], f_wf[f, a], c_mvs, c_np, c_nw)
            if not _pair_safe(ga, gb, ma, mb, d[a, b], marg[a, b], gamma, hull_check, c_cen, m_hull, m_cr):
                return b
    if not progress:
        return last
    return -1


@nb.njit(cache=True)
def _rank_next(f, skip, f_loc, f_rank, f_nm):
    """Advance the joint-move odometer of frame f (last robot fastest); robots after ``skip`` are exhausted."""
    n = f_loc.shape[1]
    for r in range(skip + 1, n):
        if f_loc[f, r] >= 0:
            f_rank[f, r] = f_nm[f, r] - 1
    for r in range(n - 1, -1, -1):
        if f_loc[f, r] < 0:
            continue
        f_rank[f, r] += 1
        if f_rank[f, r] < f_nm[f, r]:
            return True
        f_rank[f, r] = 0
    return False


@nb.njit(cache=True)
def _succ_key(f, stride, off, f_loc, f_rank, f_wf, f_sidx, f_base, c_mvs, c_np, c_nw, m_sp0, m_succ):
    key = f_base[f]
    for r in range(f_loc.shape[1]):
        if f_loc[f, r] < 0:
            continue
        m = _move(off[r] + f_loc[f, r], f_rank[f, r], f_wf[f, r], c_mvs, c_np, c_nw)
        key += m_succ[m_sp0[m] + f_sidx[f, r]] * stride[r]
    return key


@nb.njit(cache=True)
def _succ_next(f, off, f_loc, f_rank, f_wf, f_sidx, c_mvs, c_np, c_nw, m_sp0, m_sp1):
    for r in range(f_loc.shape[1] - 1, -1, -1):
        if f_loc[f, r] < 0:
            continue
        m = _move(off[r] + f_loc[f, r], f_rank[f, r], f_wf[f, r], c_mvs, c_np, c_nw)
        f_sidx[f, r] += 1
        if f_sidx[f, r] < m_sp1[m] - m_sp0[m]:
            return True
        f_sidx[f, r] = 0
    return False


@nb.njit(cache=True)
def _joint_search(start_key, n_loc, off, stride, c_phi, c_single, c_mvs, c_mve, c_np, c_nw, c_cen, m_kind, m_hull,
                  m_cr, m_sp0, m_sp1, m_succ, masks, dil, dil_off, d, marg, gamma, hull_check, prio,
                  tab, mv, max_states, max_depth, counters):
    """Depth-first AND-OR search of the joint reach game from ``start_key`` (see the module docstring).

    A joint state is an int64 key: digit ``r`` (radix ``n_loc[r] + 1``) is robot r's local cell, or
    ``n_loc[r]`` when robot r is not in the state's group. Results go to ``tab`` (won/lost, the value: worst-
    case steps to the joint target, the kind: searched or split) and ``mv`` (the chosen move of every robot
    of the group). The joint graph is acyclic, so a state's value is final when its post-order visit ends.
    Before descending into a joint move, its successors are scanned for a known loser, once a move of the
    state has failed (a state whose first move wins is not scanned twice). Returns ``(0, states)``,
    ``(1, states)`` when ``max_states`` was hit, or ``(2, states)`` if the search went deeper than
    ``max_depth`` (it cannot: the potential bounds every path; a guard, not a result). ``counters``
    (int64, 4) accumulates joint moves tried, moves that passed the safety condition, successor lookups and
    states that lost.
    """
    n = n_loc.shape[0]
    hmask = tab.shape[0] - 1
    D = max_depth
    f_slot = np.zeros(D, np.int64)
    f_kind = np.zeros(D, np.int8)
    f_loc = np.full((D, n), -1, np.int64)
    f_rank = np.zeros((D, n), np.int64)
    f_nm = np.zeros((D, n), np.int64)
    f_sidx = np.zeros((D, n), np.int64)
    f_phase = np.zeros(D, np.int8)
    f_max = np.zeros(D, np.int64)
    f_comp = np.zeros((D, n), np.int64)
    f_ncomp = np.zeros(D, np.int64)
    f_ci = np.zeros(D, np.int64)
    f_base = np.zeros(D, np.int64)
    f_wf = np.zeros((D, n), np.bool_)
    f_scan = np.zeros(D, np.bool_)
    n_states = 0
    s0 = _hslot(tab, start_key, hmask)
    if tab[s0, 0] != -1:
        return 0, n_states
    tab[s0, 0] = start_key
    tab[s0, 1] = _meta(_OPEN, 0, -1)
    n_states += 1
    _init_frame(0, start_key, s0, n_loc, off, stride, c_phi, c_mvs, c_mve, masks, dil, dil_off, prio, f_slot,
                f_kind, f_loc, f_rank, f_nm, f_sidx, f_phase, f_max, f_comp, f_ncomp, f_ci, f_base, f_wf, f_scan)
    depth = 1
    while depth > 0:
        f = depth - 1
        pushed = False
        done = 0
        if f_kind[f] == 1:
            while f_ci[f] < f_ncomp[f]:
                ci = f_ci[f]
                cnt = 0
                last = -1
                subkey = 0
                for r in range(n):
                    if f_loc[f, r] >= 0 and f_comp[f, r] == ci:
                        cnt += 1
                        last = r
                        subkey += f_loc[f, r] * stride[r]
                    else:
                        subkey += n_loc[r] * stride[r]
                if cnt == 1:
                    v = c_single[off[last] + f_loc[f, last]]
                    if v < 0:
                        done = 3
                        break
                    f_max[f] = max(f_max[f], v)
                    f_ci[f] += 1
                    continue
                sl = _hslot(tab, subkey, hmask)
                if tab[sl, 0] == -1:
                    if n_states >= max_states:
                        return 1, n_states
                    if depth >= D:
                        return 2, n_states
                    tab[sl, 0] = subkey
                    tab[sl, 1] = _meta(_OPEN, 0, -1)
                    n_states += 1
                    _init_frame(depth, subkey, sl, n_loc, off, stride, c_phi, c_mvs, c_mve, masks, dil, dil_off,
                                prio, f_slot, f_kind, f_loc, f_rank, f_nm, f_sidx, f_phase, f_max, f_comp,
                                f_ncomp, f_ci, f_base, f_wf, f_scan)
                    depth += 1
                    pushed = True
                    break
                if _status(tab[sl, 1]) == 2:
                    f_max[f] = max(f_max[f], _value(tab[sl, 1]))
                    f_ci[f] += 1
                    continue
                done = 3
                break
            if pushed:
                continue
            if done == 0:
                done = 2
            tab[f_slot[f], 1] = _meta(done, 1, f_max[f] if done == 2 else -1)
            depth -= 1
            continue
        while True:
            ph = f_phase[f]
            if ph == 3:
                done = 3
                break
            if ph == 0:
                counters[0] += 1
                skip = _check_tuple(f, off, f_loc, f_rank, f_wf, c_mvs, c_np, c_nw, m_kind, d, marg, gamma,
                                    hull_check, c_cen, m_hull, m_cr)
                if skip >= 0:
                    if not _rank_next(f, skip, f_loc, f_rank, f_nm):
                        f_phase[f] = 3
                    continue
                counters[1] += 1
                for r in range(n):
                    f_sidx[f, r] = 0
                f_max[f] = 0
                if f_scan[f]:
                    lost = False
                    known = True
                    mx = 0
                    while True:
                        counters[2] += 1
                        k = _succ_key(f, stride, off, f_loc, f_rank, f_wf, f_sidx, f_base, c_mvs, c_np, c_nw,
                                      m_sp0, m_succ)
                        sl = _hslot(tab, k, hmask)
                        if tab[sl, 0] == -1:
                            known = False
                        elif _status(tab[sl, 1]) != 2:
                            lost = True
                            break
                        elif _value(tab[sl, 1]) > mx:
                            mx = _value(tab[sl, 1])
                        if not _succ_next(f, off, f_loc, f_rank, f_wf, f_sidx, c_mvs, c_np, c_nw, m_sp0, m_sp1):
                            break
                    if lost:
                        if not _rank_next(f, n - 1, f_loc, f_rank, f_nm):
                            f_phase[f] = 3
                        continue
                    if known:
                        f_max[f] = mx
                        done = 2
                        break
                    for r in range(n):
                        f_sidx[f, r] = 0
                f_phase[f] = 2
                continue
            # ph == 2: descend into the successors of the current joint move, in order
            lost = False
            while True:
                counters[2] += 1
                k = _succ_key(f, stride, off, f_loc, f_rank, f_wf, f_sidx, f_base, c_mvs, c_np, c_nw, m_sp0, m_succ)
                sl = _hslot(tab, k, hmask)
                if tab[sl, 0] == -1:
                    if n_states >= max_states:
                        return 1, n_states
                    if depth >= D:
                        return 2, n_states
                    tab[sl, 0] = k
                    tab[sl, 1] = _meta(_OPEN, 0, -1)
                    n_states += 1
                    _init_frame(depth, k, sl, n_loc, off, stride, c_phi, c_mvs, c_mve, masks, dil, dil_off, prio,
                                f_slot, f_kind, f_loc, f_rank, f_nm, f_sidx, f_phase, f_max, f_comp, f_ncomp,
                                f_ci, f_base, f_wf, f_scan)
                    depth += 1
                    pushed = True
                    break
                if _status(tab[sl, 1]) != 2:
                    lost = True
                    break
                if _value(tab[sl, 1]) > f_max[f]:
                    f_max[f] = _value(tab[sl, 1])
                if not _succ_next(f, off, f_loc, f_rank, f_wf, f_sidx, c_mvs, c_np, c_nw, m_sp0, m_sp1):
                    break
            if pushed:
                break
            if lost:
                f_scan[f] = True
                f_phase[f] = 0
                if not _rank_next(f, n - 1, f_loc, f_rank, f_nm):
                    f_phase[f] = 3
                continue
            done = 2
            break
        if pushed:
            continue
        slot = f_slot[f]
        if done == 2:
            tab[slot, 1] = _meta(2, 0, f_max[f] + 1)
            for r in range(n):
                mv[slot, r] = (_move(off[r] + f_loc[f, r], f_rank[f, r], f_wf[f, r], c_mvs, c_np, c_nw)
                               if f_loc[f, r] >= 0 else -1)
        else:
            tab[slot, 1] = _meta(3, 0, -1)
            counters[3] += 1
        depth -= 1
    return 0, n_states


@nb.njit(cache=True)
def _closed_loop(start_key, n_loc, off, stride, m_sp0, m_sp1, m_succ, masks, dil, dil_off, tab, mv, n_states):
    """Slots of the searched (kind 0) states visited from ``start_key`` under the chosen moves, through
    split states into their components. Returns ``(slots, ok)``; ok is False if a state is missing or lost."""
    n = n_loc.shape[0]
    hmask = tab.shape[0] - 1
    seen = np.zeros(tab.shape[0], dtype=np.bool_)
    queue = np.empty(n_states + 1, dtype=np.int64)
    out = np.empty(n_states + 1, dtype=np.int64)
    nout = 0
    loc = np.empty(n, np.int64)
    comp = np.empty(n, np.int64)
    cnt = np.zeros(n, np.int64)
    sidx = np.zeros(n, np.int64)
    s0 = _hslot(tab, start_key, hmask)
    if tab[s0, 0] == -1 or _status(tab[s0, 1]) != 2:
        return out[:0], False
    head = 0
    tail = 1
    queue[0] = s0
    seen[s0] = True
    while head < tail:
        sl = queue[head]
        head += 1
        key = tab[sl, 0]
        base = 0
        for r in range(n):
            dg = (key // stride[r]) % (n_loc[r] + 1)
            if dg == n_loc[r]:
                loc[r] = -1
                base += n_loc[r] * stride[r]
            else:
                loc[r] = dg
        if _kind(tab[sl, 1]) == 1:
            ncomp = _components(loc, off, dil, dil_off, masks, comp)
            for ci in range(ncomp):
                members = 0
                subkey = 0
                for r in range(n):
                    if loc[r] >= 0 and comp[r] == ci:
                        members += 1
                        subkey += loc[r] * stride[r]
                    else:
                        subkey += n_loc[r] * stride[r]
                if members < 2:
                    continue
                t = _hslot(tab, subkey, hmask)
                if tab[t, 0] == -1 or _status(tab[t, 1]) != 2:
                    return out[:nout], False
                if not seen[t]:
                    seen[t] = True
                    queue[tail] = t
                    tail += 1
            continue
        out[nout] = sl
        nout += 1
        for r in range(n):
            sidx[r] = 0
            if loc[r] >= 0:
                m = mv[sl, r]
                cnt[r] = m_sp1[m] - m_sp0[m]
        while True:
            k = base
            for r in range(n):
                if loc[r] >= 0:
                    m = mv[sl, r]
                    k += m_succ[m_sp0[m] + sidx[r]] * stride[r]
            t = _hslot(tab, k, hmask)
            if tab[t, 0] == -1 or _status(tab[t, 1]) != 2:
                return out[:nout], False
            if not seen[t]:
                seen[t] = True
                queue[tail] = t
                tail += 1
            r = n - 1
            while r >= 0:
                if loc[r] >= 0:
                    sidx[r] += 1
                    if sidx[r] < cnt[r]:
                        break
                    sidx[r] = 0
                r -= 1
            if r < 0:
                break
    return out[:nout], True


@dataclass
class TeamArrays:
    """The robots' plans concatenated for the joint kernels (robot r's cells are rows ``off[r]:``)."""

    n_loc: np.ndarray
    off: np.ndarray
    stride: np.ndarray
    c_phi: np.ndarray
    c_single: np.ndarray
    c_mvs: np.ndarray
    c_mve: np.ndarray
    c_np: np.ndarray
    c_nw: np.ndarray
    c_cen: np.ndarray
    m_kind: np.ndarray
    m_hull: np.ndarray
    m_cr: np.ndarray
    m_sp0: np.ndarray
    m_sp1: np.ndarray
    m_succ: np.ndarray
    moff: np.ndarray
    masks: np.ndarray
    dil: np.ndarray
    dil_off: np.ndarray
    d: np.ndarray
    marg: np.ndarray

    def key(self, locals_: dict) -> int:
        """Key of the joint state ``{robot column: local cell}`` (absent robots get the absent digit)."""
        return int(sum(int(self.stride[r]) * (locals_[r] if r in locals_ else int(self.n_loc[r]))
                       for r in range(len(self.n_loc))))


def team_arrays(plans, d: np.ndarray, blocks: BlockGrid) -> TeamArrays:
    n = len(plans)
    n_loc = np.array([p.size for p in plans], dtype=np.int64)
    stride = np.ones(n, dtype=np.int64)
    total = 1
    for r in range(n):
        stride[r] = total
        total *= int(n_loc[r]) + 1
        if total >= 2 ** 62:
            raise SymexpFailure(f"joint cells of {n} robots with universes of {n_loc.tolist()} cells do not fit "
                                f"an int64 key; compose fewer robots at once")
    off = np.concatenate([[0], np.cumsum(n_loc)[:-1]]).astype(np.int64)
    nmov = np.array([len(p.m_kind) for p in plans], dtype=np.int64)
    moff = np.concatenate([[0], np.cumsum(nmov)[:-1]]).astype(np.int64)
    nsuc = np.array([len(p.m_succ) for p in plans], dtype=np.int64)
    soff = np.concatenate([[0], np.cumsum(nsuc)[:-1]]).astype(np.int64)
    c_mvs = np.concatenate([moff[r] + p.mv_ptr[:-1] for r, p in enumerate(plans)]).astype(np.int64)
    c_mve = np.concatenate([moff[r] + p.mv_ptr[1:] for r, p in enumerate(plans)]).astype(np.int64)
    m_sp0 = np.concatenate([soff[r] + p.m_sp[:-1] for r, p in enumerate(plans)]).astype(np.int64)
    m_sp1 = np.concatenate([soff[r] + p.m_sp[1:] for r, p in enumerate(plans)]).astype(np.int64)
    masks = np.concatenate([p.masks for p in plans]).astype(np.uint64)
    counts = []
    for p in plans:
        cell = np.repeat(np.arange(p.size), np.diff(p.mv_ptr))
        counts.append(np.stack([np.bincount(cell[p.m_kind == k], minlength=p.size)
                                for k in (KIND_PROGRESS, KIND_WAIT)]))
    counts = np.concatenate(counts, axis=1).astype(np.int64)
    dil_rows, dil_off, cache, row = [], np.zeros((n, n), dtype=np.int64), {}, 0
    for i, p in enumerate(plans):
        for j in range(n):
            if i == j:
                continue
            radius = blocks.radius(float(d[i, j]))
            if (i, radius) not in cache:
                dil_rows.append(dilate_masks(p.masks, blocks, float(d[i, j])))
                cache[(i, radius)] = row
                row += p.size
            dil_off[i, j] = cache[(i, radius)]
    dil = np.concatenate(dil_rows) if dil_rows else np.zeros((0, blocks.mask_words), np.uint64)
    marg = np.array([[sound_margin(a.grid.eta, b.grid.eta) for b in plans] for a in plans])
    return TeamArrays(n_loc=n_loc, off=off, stride=stride,
                      c_phi=np.concatenate([p.phi for p in plans]).astype(np.int32),
                      c_single=np.concatenate([p.single_value for p in plans]).astype(np.int32),
                      c_mvs=c_mvs, c_mve=c_mve, c_np=counts[0], c_nw=counts[1],
                      c_cen=np.concatenate([p.centers for p in plans]),
                      m_kind=np.concatenate([p.m_kind for p in plans]).astype(np.int8),
                      m_hull=np.concatenate([p.m_hull for p in plans]),
                      m_cr=np.concatenate([p.m_crange for p in plans]),
                      m_sp0=m_sp0, m_sp1=m_sp1, m_succ=np.concatenate([p.m_succ for p in plans]).astype(np.int32),
                      moff=moff, masks=masks, dil=dil, dil_off=dil_off, d=np.asarray(d, float), marg=marg)


def decoupled_groups(plans, arrays: TeamArrays) -> list[list[int]]:
    """Groups of robots (columns) whose futures from their current cells come within d_ij (requirement:
    robots in different groups never do, whatever allowed moves they make)."""
    loc = np.array([p.start_local for p in plans], dtype=np.int64)
    comp = np.empty(len(plans), dtype=np.int64)
    count = _components(loc, arrays.off, arrays.dil, arrays.dil_off, arrays.masks, comp)
    return [[r for r in range(len(plans)) if comp[r] == c] for c in range(count)]


@dataclass
class JointTableData:
    """One group's joint table: ``local``/``moves`` are ``(m, n_robots)`` (-1 for robots not in the group)."""

    robots: tuple
    keys: np.ndarray
    local: np.ndarray
    value: np.ndarray
    moves: np.ndarray


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _search(arrays: TeamArrays, key: int, depth: int, prio, gamma: float, intersample: bool, budget: int):
    """One run of ``_joint_search`` from ``key`` with a fresh table sized for ``budget`` (load <= 0.6, so a
    small search stays in cache). Returns ``(won, over_budget, tab, mv, states, counters)``."""
    n = len(arrays.n_loc)
    cap = 1 << max(12, int(math.ceil(math.log2(budget / 0.6 + 16))))
    tab = np.full((cap, 2), -1, dtype=np.int64)
    mv = np.full((cap, n), -1, dtype=np.int32)
    counters = np.zeros(4, dtype=np.int64)
    code, states = _joint_search(key, arrays.n_loc, arrays.off, arrays.stride, arrays.c_phi, arrays.c_single,
                                 arrays.c_mvs, arrays.c_mve, arrays.c_np, arrays.c_nw, arrays.c_cen, arrays.m_kind,
                                 arrays.m_hull, arrays.m_cr, arrays.m_sp0, arrays.m_sp1, arrays.m_succ, arrays.masks,
                                 arrays.dil, arrays.dil_off, arrays.d, arrays.marg, float(gamma), bool(intersample),
                                 np.asarray(prio, dtype=np.int64), tab, mv, int(budget), int(depth), counters)
    if code == 2:
        raise RuntimeError("internal error: the joint search went deeper than the potential allows")
    slot = _hslot(tab, key, cap - 1)
    won = code == 0 and _status(tab[slot, 1]) == 2
    return won, code == 1, tab, mv, int(states), counters


def priority_orders(plans, group, arrays: TeamArrays, gamma: float, intersample: bool,
                    pair_budget: int = 160_000) -> tuple[list[np.ndarray], dict]:
    """The move orders the joint search tries, as ``prio`` arrays (smaller first; all equal: concurrent).

    In a priority order the robot of highest priority among those of a joint state progresses first and the
    others try waiting first, which finds strategies with small closed loops (one robot passes while the
    others hover, then they are decoupled). Which robot should pass first is asked of every coupled pair: a
    small priority game each way (budget ``pair_budget / 8``, then ``pair_budget`` if neither way was won),
    and the way that is won with fewer explored states wins the pair. The
    orders are then: robots ranked by pairs won (ties: head to head, robots that cannot wait in place first,
    team order); the concurrent order, where every robot tries progress first; every other permutation
    (groups of up to four robots), or every other lead.
    """
    import itertools

    def order_of(seq):
        prio = np.zeros(len(plans), dtype=np.int64)
        for rank, r in enumerate(seq):
            prio[r] = rank
        return prio

    beats: dict = {}
    report = {}
    spent = 0
    if len(group) > 2:
        for a, b in itertools.combinations(group, 2):
            loc = {a: plans[a].start_local, b: plans[b].start_local}
            if not _coupled(a, loc[a], b, loc[b], arrays.off, arrays.dil, arrays.dil_off, arrays.masks):
                continue
            depth = int(plans[a].phi[loc[a]] + plans[b].phi[loc[b]]) + len(plans) + 8
            cost = {a: math.inf, b: math.inf}
            budget = max(1000, pair_budget // 8)
            while budget <= pair_budget and cost[a] == cost[b] == math.inf:
                for first, second in ((a, b), (b, a)):
                    prio = np.full(len(plans), len(plans), dtype=np.int64)
                    prio[first], prio[second] = 0, 1
                    # the second way only has to beat the first one's count
                    allowed = budget if cost[second] == math.inf else int(cost[second])
                    won, _, _, _, states, _ = _search(arrays, arrays.key(loc), depth, prio, gamma, intersample,
                                                      allowed)
                    spent += states
                    cost[first] = states if won else math.inf
                budget *= 8
            if cost[a] != cost[b]:
                beats[(a, b) if cost[a] < cost[b] else (b, a)] = True
            report[f"{plans[a].id}-{plans[b].id}"] = {plans[a].id: cost[a], plans[b].id: cost[b]}
    wins = {r: sum(1 for (x, _) in beats if x == r) for r in group}

    def rank_key(r):
        return (-wins[r], plans[r].goal_kind != "park", r)

    ranked = sorted(group, key=rank_key)
    for _ in range(len(ranked)):  # head to head among equal wins
        for x in range(len(ranked) - 1):
            a, b = ranked[x], ranked[x + 1]
            if wins[a] == wins[b] and (b, a) in beats:
                ranked[x], ranked[x + 1] = b, a
    candidates = [ranked, None]
    if len(group) <= 4:
        candidates += [list(p) for p in itertools.permutations(ranked)]
    else:
        candidates += [[r] + [x for x in ranked if x != r] for r in ranked]
    orders, seen = [], set()
    for seq in candidates:
        prio = np.zeros(len(plans), dtype=np.int64) if seq is None else order_of(seq)
        key = tuple(prio.tolist())
        if key not in seen:
            seen.add(key)
            orders.append(prio)
    return orders, {"pair_costs": report, "ranked": [plans[r].id for r in ranked], "explored_states": spent}


def solve_groups(plans, groups, arrays: TeamArrays, gamma: float, intersample: bool = True,
                 max_states: int = 1_000_000, strategy: str = "auto") -> tuple[list[JointTableData], dict]:
    """The joint reach game of every group of two or more robots, from the robots' current cells.

    ``strategy``: ``auto`` tries the move orders of ``priority_orders`` in turn, each with half of what is
    left of ``max_states`` explored joint states; ``priority`` and ``concurrent`` use only that order.
    Raises ``SymexpFailure`` when a group has no joint strategy under any of them within the budget."""
    n = len(plans)
    group_stats, out, total = [], [], 0
    for g in groups:
        if len(g) < 2:
            continue
        loc = {r: plans[r].start_local for r in g}
        for x, a in enumerate(g):
            for b in g[x + 1:]:
                gap = float(np.max(np.abs(plans[a].centers[loc[a]] - plans[b].centers[loc[b]])))
                if gap - arrays.marg[a, b] - arrays.d[a, b] < 0:
                    raise SymexpFailure(
                        f"robots {plans[a].id} and {plans[b].id} start too close for the sound margin: their cell "
                        f"centres are {gap:.3f} m apart, the joint game needs d_ij + (eta_i + eta_j)/2 = "
                        f"{arrays.d[a, b] + arrays.marg[a, b]:.3f} m")
        key = arrays.key(loc)
        depth = int(sum(int(plans[r].phi[loc[r]]) for r in g)) + n + 8
        ids = [plans[r].id for r in g]
        t0 = time.perf_counter()
        orders, tournament = priority_orders(plans, g, arrays, gamma, intersample)
        if strategy == "priority":
            orders = orders[:1]
        elif strategy == "concurrent":
            orders = orders[1:2]
        tried = []
        # the orders in turn, each with half of what is left of the budget (a lost order leaves its rest)
        spent = 0
        won = False
        for q, prio in enumerate(orders):
            allowed = (max_states - spent) if q == len(orders) - 1 else (max_states - spent) // 2
            if allowed < 1000:
                break
            won, over, tab, mv, n_states, counters = _search(arrays, key, depth, prio, gamma, intersample, allowed)
            spent += n_states
            label = ("concurrent" if not prio.any() else
                     "priority " + ">".join(plans[r].id for r in sorted(g, key=lambda r: prio[r])))
            tried.append({"order": label, "explored_states": n_states,
                          "result": "won" if won else ("budget" if over else "lost"),
                          "moves_tried": int(counters[0]), "moves_safe": int(counters[1]),
                          "lookups": int(counters[2]), "lost_states": int(counters[3])})
            if won:
                break
        total += spent + tournament["explored_states"]
        if not won:
            raise SymexpFailure(
                f"no joint strategy for {ids} from their current cells: every joint strategy restricted to the "
                f"per-robot controllers can violate a distance d_ij, or the search ran out of its budget of "
                f"{max_states} joint states ({'; '.join(t['order'] + ': ' + t['result'] for t in tried)})")
        slots, ok = _closed_loop(key, arrays.n_loc, arrays.off, arrays.stride, arrays.m_sp0, arrays.m_sp1,
                                 arrays.m_succ, arrays.masks, arrays.dil, arrays.dil_off, tab, mv, n_states)
        slot = _hslot(tab, key, len(tab) - 1)
        if not ok:
            raise RuntimeError("internal error: the chosen joint strategy reaches an unsolved joint state")
        k = tab[slots, 0]
        val = (tab[slots, 1] >> 16) - 1
        digits = (k[:, None] // arrays.stride[None, :]) % (arrays.n_loc[None, :] + 1)
        present = digits != arrays.n_loc[None, :]
        local = np.where(present, digits, -1)
        moves = np.where(present, mv[slots] - arrays.moff[None, :], -1).astype(np.int64)
        pattern = present @ (1 << np.arange(n))
        for pat in np.unique(pattern):
            rows = np.nonzero(pattern == pat)[0]
            order = rows[np.argsort(k[rows])]
            robots = tuple(int(r) for r in range(n) if (int(pat) >> r) & 1)
            out.append(JointTableData(robots=robots, keys=k[order], local=local[order],
                                      value=val[order].astype(np.int32), moves=moves[order]))
        group_stats.append({"robots": ids, "explored_states": int(spent + tournament["explored_states"]),
                            "value": int((tab[slot, 1] >> 16) - 1),
                            "stored_states": int(len(slots)), "order": tried[-1]["order"], "attempts": tried,
                            "tournament": tournament,
                            "search_s": round(time.perf_counter() - t0, 4)})
    stats = {"groups": group_stats, "explored_states": int(total),
             "stored_states": int(sum(len(t.keys) for t in out))}
    return out, stats


# ----------------------------------------------------------------------------------------------- compose
@dataclass
class Composition:
    """A composed joint controller (``to_arrays`` gives the ``joint`` file)."""

    plans: list
    groups: list
    tables: list
    d: np.ndarray
    gamma: float
    intersample: bool
    wait: bool
    blocks: BlockGrid
    arrays: TeamArrays
    map_digest: str
    stats: dict = field(default_factory=dict)

    @property
    def ids(self) -> list[str]:
        return [p.id for p in self.plans]

    def to_arrays(self) -> dict:
        """The arrays of a ``symexp-joint/1`` file (see ``joint``)."""
        from . import __version__
        from .joint import FORMAT

        n = len(self.plans)
        group_of = np.zeros(n, dtype=np.int64)
        for g, members in enumerate(self.groups):
            group_of[members] = g
        out = {"format": np.array(FORMAT), "version": np.array(__version__), "ids": np.array(self.ids),
               "d": np.asarray(self.d, float), "gamma": np.array(float(self.gamma)),
               "intersample": np.array(bool(self.intersample)), "map_digest": np.array(self.map_digest),
               "groups": group_of, "decoupled": np.array([len(self.groups[g]) == 1 for g in group_of]),
               "key_strides": self.arrays.stride.copy(), "n_tables": np.array(len(self.tables)),
               "stats": np.array(json.dumps(self.stats)), **self.blocks.to_npz()}
        for q, p in enumerate(self.plans):
            c = p.ctrl
            pre = f"r{q}_"
            single_input = np.where(p.single_move >= 0, p.m_input[np.maximum(p.single_move, 0)], -1)
            out.update({pre + "model": np.array(c.robot.to_json()), pre + "lower": c.grid.lower,
                        pre + "eta": c.grid.eta, pre + "shape": np.asarray(c.grid.shape, np.int64),
                        pre + "periodic": np.asarray(c.grid.periodic, bool),
                        pre + "target": np.asarray(c.target, float), pre + "inputs": np.asarray(c.inputs, float),
                        pre + "intersample": np.array(bool(c.intersample)), pre + "reach": np.array(c.method),
                        pre + "source": np.array(c.source), pre + "start": np.asarray(p.state, float),
                        pre + "goal_kind": np.array(p.goal_kind), pre + "park_input": np.array(int(p.park_input)),
                        pre + "cells": p.cells, pre + "value": p.single_value.astype(np.int32),
                        pre + "input": single_input.astype(np.int32), pre + "goal": p.goal,
                        pre + "mask": p.masks})
        for t, tab in enumerate(self.tables):
            states = np.full(tab.local.shape, -1, dtype=np.int64)
            inputs = np.full(tab.local.shape, -1, dtype=np.int32)
            for q in tab.robots:
                p = self.plans[q]
                states[:, q] = p.cells[tab.local[:, q]]
                inputs[:, q] = p.m_input[tab.moves[:, q]]
            out.update({f"t{t}_robots": np.asarray(tab.robots, np.int64), f"t{t}_keys": tab.keys,
                        f"t{t}_states": states, f"t{t}_value": tab.value.astype(np.int32), f"t{t}_input": inputs})
        return out


def compose_plans(plans, d, gamma: float, intersample: bool = True, max_states: int = 1_000_000,
                  map_digest: str = "", wait: bool = True, strategy: str = "auto") -> Composition:
    """Decouple, then solve the joint game of every group that interacts (the core of ``compose``)."""
    t0 = time.perf_counter()
    blocks = block_grid_for(plans)
    for p in plans:
        p.masks = future_masks(p, blocks)
    arrays = team_arrays(plans, np.asarray(d, float), blocks)
    groups = decoupled_groups(plans, arrays)
    t1 = time.perf_counter()
    tables, stats = solve_groups(plans, groups, arrays, gamma, intersample, max_states, strategy)
    t2 = time.perf_counter()
    values = []
    for g in groups:
        if len(g) == 1:
            values.append(int(plans[g[0]].single_value[plans[g[0]].start_local]))
        else:
            values.append(next(s["value"] for s in stats["groups"] if s["robots"] == [plans[r].id for r in g]))
    stats.update({"robots": {p.id: p.stats for p in plans}, "decoupling": [[plans[r].id for r in g] for g in groups],
                  "start_value": int(max(values)), "block_shape": list(blocks.shape),
                  "block_size": [float(s) for s in blocks.size], "masks_s": round(t1 - t0, 4),
                  "joint_s": round(t2 - t1, 4), "peak_rss_mb": round(_peak_rss_mb(), 1)})
    return Composition(plans=plans, groups=groups, tables=tables, d=np.asarray(d, float), gamma=float(gamma),
                       intersample=bool(intersample), wait=bool(wait), blocks=blocks, arrays=arrays,
                       map_digest=map_digest, stats=stats)


def _config_key(config: dict) -> str:
    """A robot configuration without its quantization and reach method (what ``synth --eta`` may change)."""
    return json.dumps({k: v for k, v in config.items() if k not in ("eta", "reach")}, sort_keys=True)


def match_controllers(specs, team, poses) -> dict:
    """Assign controller files to the team's robots: ``{id: RobotController}``.

    ``specs`` are ``ID=path`` (explicit) or ``path``. A bare path goes to the robot whose id is the file's
    stem (``ctrl/R2.npz``), else to the robot whose configuration (the model JSON stored in the file, ignoring
    eta and reach) it was made for; when several robots share a configuration, the assignment with the
    smallest sum of start values wins (each robot gets the controller of the target nearest to it). Every
    robot needs exactly one controller.
    """
    from pathlib import Path

    explicit, bare = {}, []
    for spec in specs:
        spec = str(spec)
        head, sep, tail = spec.partition("=")
        if sep and head in team.ids:
            if head in explicit:
                raise InputError(f"two controllers given for robot {head}", tail)
            explicit[head] = RobotController.from_file(tail)
        else:
            bare.append(spec)
    out = dict(explicit)
    pending = []
    for path in bare:
        stem = Path(path).stem
        if stem in team.ids and stem not in out:
            out[stem] = RobotController.from_file(path)
        else:
            pending.append((path, RobotController.from_file(path)))
    # the rest: by configuration; several robots sharing one get the assignment that minimizes the sum of
    # their start values (each robot the controller of the nearest target), unreachable counting as huge
    by_key: dict = {}
    for path, ctrl in pending:
        by_key.setdefault(_config_key(ctrl.robot.source), []).append((path, ctrl))
    for key, items in by_key.items():
        free = [e for e in team.robots if e.id not in out and _config_key(e.robot.source) == key]
        if len(free) < len(items):
            raise InputError("no robot of the team is left with this controller's robot configuration "
                             "(give ID=path to assign it explicitly)", items[len(free)][0])

        def cost(entry, ctrl):
            state = np.asarray(poses[entry.id], float)[: ctrl.grid.ndim]
            idx = ctrl.grid.cell_of(state)
            if not ctrl.grid.contains(idx)[0] or ctrl.value[tuple(idx[0])] < 0:
                return 10 ** 9
            return int(ctrl.value[tuple(idx[0])])

        if len(free) <= 7:
            best = min(itertools.permutations(free, len(items)),
                       key=lambda robots: sum(cost(e, c) for e, (_, c) in zip(robots, items)))
        else:
            best, left = [], list(free)
            for _, c in items:
                pick = min(left, key=lambda e: cost(e, c))
                best.append(pick)
                left.remove(pick)
        for entry, (_, ctrl) in zip(best, items):
            out[entry.id] = ctrl
    missing = [rid for rid in team.ids if rid not in out]
    if missing:
        raise InputError(f"no controller for robot(s) {missing}; give one per robot (ID=path or ctrl/<id>.npz)")
    for rid, ctrl in out.items():
        if _config_key(ctrl.robot.source) != _config_key(team.entry(rid).robot.source):
            raise InputError(f"controller for {rid} was made for a different robot configuration "
                             f"({ctrl.robot.model.name}, radius {ctrl.robot.radius})", ctrl.source or None)
    return {rid: out[rid] for rid in team.ids}


def _candidates(rid, ctrl: RobotController, targets: dict | None) -> list:
    """The robot's target options, best first: its given controller, then the other ranked targets."""
    options = [{"rank": None, "T": tuple(ctrl.target), "ctrl": ctrl}]
    if not targets:
        return options
    for entry in sorted((targets.get("robots") or {}).get(rid, []), key=lambda e: int(e.get("rank", 0))):
        try:
            (x0, y0), (x1, y1) = entry["T"]
        except (KeyError, TypeError, ValueError):
            raise InputError(f"target rank {entry.get('rank')} of {rid} has no valid T box", None, "T") from None
        box = (float(x0), float(x1), float(y0), float(y1))
        if np.allclose(box, ctrl.target, atol=1e-9):
            options[0]["rank"] = int(entry.get("rank", 0))
            continue
        options.append({"rank": int(entry.get("rank", 0)), "T": box, "ctrl": None})
    return options


def _combinations(counts, limit: int):
    """Index tuples over ``counts`` options, smallest rank sum first (then smallest largest change), at most
    ``limit`` of them; generated lazily, so many robots with many targets cost nothing."""
    import heapq

    start = tuple(0 for _ in counts)
    heap, seen, out = [(0, 0, start)], {start}, []
    while heap and len(out) < limit:
        _, _, combo = heapq.heappop(heap)
        out.append(combo)
        for q in range(len(counts)):
            if combo[q] + 1 < counts[q]:
                nxt = combo[:q] + (combo[q] + 1,) + combo[q + 1:]
                if nxt not in seen:
                    seen.add(nxt)
                    heapq.heappush(heap, (sum(nxt), max(nxt), nxt))
    return out


# The move sets the composition tries, in order, for every target combination: progress only (fast robots,
# small futures, often enough); then waiting too, so robots can yield at crossings; then more moves of each
# kind per cell. Measured on the benchmark's crossings (bench/bench_compose.py): progress alone solves the
# crossings on arena_blocks with fewer joint states and shorter runs, an X crossing in an open room needs
# waiting, one in a 1.2 m high room needs the wider move set.
MOVE_LEVELS = ({"wait": False, "max_progress": 3, "max_wait": 0},
               {"wait": True, "max_progress": 3, "max_wait": 2},
               {"wait": True, "max_progress": 8, "max_wait": 6})


def compose(controllers: dict, team, poses: dict, occ_map=None, targets: dict | None = None,
            max_combinations: int = 8, intersample: bool = True, wait: bool = True, strategy: str = "auto",
            max_states: int = 1_000_000, levels=None, log=None) -> Composition:
    """The joint controller of a team from per-robot controllers and current poses (paper III-C, III-D).

    ``controllers``: ``{id: RobotController}`` for the team's current targets (``match_controllers``);
    ``poses``: ``{id: (3,) pose}``; ``team`` gives ``d_ij`` and ``gamma``. ``occ_map`` is used for the
    transition checks and to synthesize controllers for other targets; ``targets`` (the ``targets.json``
    document) lists them. For every target combination, best ranks first (fewest changed robots first, at
    most ``max_combinations`` in all), the move sets of ``levels`` (default ``MOVE_LEVELS``; without
    ``wait`` only those without waiting) are tried in turn, each with ``max_states`` explored joint states per
    group. Raises ``SymexpFailure`` if nothing works.

    Soundness, in the paper's terms: the joint controller is the reach controller C_B of the composed
    controlled system restricted by the corrected safety controller C_S. Each robot's moves are inputs of its
    abstraction (Definition 3.3), so ``Sigma_i <=_{Q_i} Sigma_hat_i`` makes every concrete successor lie in a
    successor cell and every position between samples in the hull; the joint moves satisfy the corrected
    Definition 3.10 for every pair of a group, so by Lemma 3.8 with the margin (eta_i + eta_j)/2 every pair
    is separated at every sample, and by the hull test between samples; robots of different groups, and the
    components a group splits into, are separated by their future masks, which cover everything they can do;
    joint values strictly decrease along every transition (a ranking function), so the joint target is
    reached in at most the value's number of steps (Theorem 3.13).
    """
    say = log or (lambda message: None)
    ids = list(team.ids)
    if levels is None:
        levels = [lv for lv in MOVE_LEVELS if wait or not lv["wait"]]
        if not wait:
            levels = levels + [{"wait": False, "max_progress": 8, "max_wait": 0}]
    digests = {c.map_digest for c in controllers.values()}
    if len(digests) > 1:
        raise InputError("the controllers were made for different maps (map digests differ)")
    digest = digests.pop()
    if occ_map is not None and occ_map.digest != digest:
        raise InputError(f"the controllers were made for map {digest[:12]}, the map given is {occ_map.digest[:12]}")
    if targets and targets.get("map_digest") not in (None, digest):
        raise InputError("targets.json was made for another map (map_digest differs)", None, "map_digest")
    d = np.array([[0.0 if a == b else float(team.d_ij(a, b)) for b in ids] for a in ids])
    options = {rid: _candidates(rid, controllers[rid], targets) for rid in ids}
    if any(len(o) > 1 for o in options.values()) and occ_map is None:
        raise InputError("trying other targets needs the map (--map) to synthesize their controllers")
    plans_cache: dict = {}
    attempts = []
    t0 = time.perf_counter()

    def plan_for(rid, i, level):
        key = (rid, i, tuple(sorted(level.items())))
        if key not in plans_cache:
            opt = options[rid][i]
            if opt["ctrl"] is None:
                from .synthesis import synthesize

                base = controllers[rid]
                say(f"compose: synthesizing {rid}'s controller for target rank {opt['rank']} {opt['T']}")
                ctrl = synthesize(occ_map, base.robot, opt["T"], intersample=base.intersample, method=base.method)
                opt["ctrl"] = RobotController.from_synthesis(ctrl, source=f"rank {opt['rank']}")
            try:
                plans_cache[key] = prepare_robot(rid, opt["ctrl"], np.asarray(poses[rid], dtype=float), occ_map,
                                                 **level)
            except SymexpFailure as exc:
                plans_cache[key] = exc
        return plans_cache[key]

    for combo in _combinations([len(options[rid]) for rid in ids], max(1, int(max_combinations))):
        ranks = {rid: options[rid][i]["rank"] for rid, i in zip(ids, combo)}
        for level in levels:
            plans = [plan_for(rid, i, level) for rid, i in zip(ids, combo)]
            bad = [p for p in plans if isinstance(p, SymexpFailure)]
            if bad:
                attempts.append({"ranks": ranks, "moves": level, "result": str(bad[0])})
                say(f"compose: targets {ranks}: {bad[0]}")
                break  # the robot cannot start from its pose: no move set helps
            try:
                comp = compose_plans(plans, d, team.gamma, intersample, max_states, digest, level["wait"], strategy)
            except SymexpFailure as exc:
                attempts.append({"ranks": ranks, "moves": level, "result": str(exc)})
                say(f"compose: targets {ranks}, moves {level}: {exc}")
                continue
            attempts.append({"ranks": ranks, "moves": level, "result": "ok"})
            comp.stats.update({"ranks": ranks, "moves": level, "attempts": attempts, "gamma": float(team.gamma),
                               "compose_s": round(time.perf_counter() - t0, 4),
                               "peak_rss_mb": round(_peak_rss_mb(), 1)})
            return comp
    tried = len({json.dumps(a["ranks"], sort_keys=True) for a in attempts})
    reasons = "; ".join(f"{a['ranks']} {'with' if a['moves']['wait'] else 'without'} waiting: {a['result']}"
                        for a in attempts)
    raise SymexpFailure(f"no joint controller for any of {tried} target combination(s) tried: {reasons}")
