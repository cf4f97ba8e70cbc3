"""The distance function of the composition and its corrected conditions (paper section III-C: eq. (6),
Lemma 3.8 and Definition 3.10; DESIGN section 3, "Composition and distance, corrected").

``dist(x_ij) = ||p_i - p_j||_inf - d_ij`` depends on the difference of two positions. For ``p_i`` in a cell of
centre ``c_i`` (half-width ``eta_i / 2``) and ``p_j`` in a cell of centre ``c_j``,
``|| (p_i - p_j) - (c_i - c_j) || <= (eta_i + eta_j) / 2``: dist is 2-Lipschitz in the stacked state, not
1-Lipschitz, so the sound symbolic distance is ``dist_hat = dist(c_ij) - (eta_i + eta_j) / 2``
(``sound_margin``), not the paper's ``dist(c_ij) - max(eta_i, eta_j) / 2`` (``paper_margin``). Counterexample
to Lemma 3.8 as printed: eta 0.1 for both robots, d = 0.3, centres 0.35 apart: ``0.35 - 0.3 - 0.05 = 0`` meets
the paper's condition, but the points ``c_i + 0.05`` and ``c_j - 0.05`` of the two cells are 0.25 < d apart.

Definition 3.10 keeps an input if the *max* over successors of the change of dist is at least
``-gamma * dist_hat``; the proof of Lemma 3.11 uses the inequality for the successor actually reached, which
the disturbance chooses. So it must hold for *every* successor: ``min_{x' in F(x, u)} dist_hat(x') >=
(1 - gamma) * dist_hat(x)`` (``safety_condition``), which with ``gamma in (0, 1]`` and ``dist_hat(x) >= 0``
gives ``dist_hat(x') >= 0`` for every successor, hence ``dist >= 0`` for every concrete state in it.

Positions are metres, boxes ``(x0, x1, y0, y1)`` closed. The ``njit`` functions here are what the joint search
kernels call, so the documented condition is the one that runs.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# Float comparisons of distances are made this much on the safe side (metres).
EPS = 1e-9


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


@nb.njit(cache=True)
def safety_condition(h_now, h_next_min, gamma):
    """Definition 3.10, corrected: keep a joint input iff ``min over successors of dist_hat`` is at least
    ``(1 - gamma) * dist_hat(now)`` (and, to be safe against rounding, positive)."""
    return h_next_min >= (1.0 - gamma) * h_now and h_next_min >= EPS


@nb.njit(cache=True)
def centre_distance_hat(a, b, d_ij, margin):
    """``dist_hat`` of cells with centres ``a``, ``b`` (rows ``(x, y)``) for the kernels (margin given)."""
    return max(abs(a[0] - b[0]), abs(a[1] - b[1])) - margin - d_ij


@nb.njit(cache=True)
def box_gap(a, b):
    """``box_distance`` for the kernels: boxes as rows ``(x0, x1, y0, y1)``."""
    gx = max(0.0, max(b[0] - a[1], a[0] - b[1]))
    gy = max(0.0, max(b[2] - a[3], a[2] - b[3]))
    return max(gx, gy)


@nb.njit(cache=True)
def pair_step_safe(c_a, c_b, centres_a, centres_b, hull_a, hull_b, d_ij, margin, gamma, hull_check):
    """The corrected safety condition for one pair of robots under one pair of moves.

    ``c_a``, ``c_b``: the cells' centres now; ``centres_a``, ``centres_b``: the boxes ``(x0, x1, y0, y1)`` of
    the centres of each move's successor cells, whose ``box_gap`` is the smallest centre distance over every
    pair of successors; ``hull_a``, ``hull_b``: the boxes each robot sweeps during the step, which must stay
    ``d_ij`` apart when ``hull_check`` (inter-sample separation).
    """
    h_now = centre_distance_hat(c_a, c_b, d_ij, margin)
    h_next = box_gap(centres_a, centres_b) - margin - d_ij
    if not safety_condition(h_now, h_next, gamma):
        return False
    return not hull_check or box_gap(hull_a, hull_b) >= d_ij + EPS
