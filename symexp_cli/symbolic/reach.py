"""Reach over-approximations: for a box of states and one input, a box holding every successor (the paper's
``Reach``-bar, section II-B and Definition 3.3) and a box holding every state in between (inter-sample safety,
beyond the paper; DESIGN section 3).

The symbolic model is built from these boxes (``symbolic.abstraction``); SFTD's safety window too
(``targets.windows``). They are sound for every point of the box and every disturbance within its bound:
sampling the true dynamics (``tests/test_models.py``, ``tests/test_arc_model.py``) finds no escape. The
verifier does not use this module (``verify.reach`` is its own code).

Because every model has translation structure (``robots.models``), the upper bound of a reach box computed
from a half-open cell is a supremum that is never attained, which is what lets grids map boxes to cells with
the half-open rule (``symbolic.grid.Grid``).

Two methods for the box at the next sample: ``interval`` (exact interval arithmetic of the model over the box,
the default) and ``growth_bound`` (the classic centre-plus-radius bound of feedback refinement relations,
Reissig et al. 2017). Per model they are the functions in ``INTERVAL`` and ``GROWTH_BOUND``, keyed by the
model's name. Arrays are batched: boxes ``(N, n)``, inputs ``(N, m)``; headings in radians, not wrapped.
"""

from __future__ import annotations

import math

import numpy as np

from ..robots.models import Model, chord_length
from ..robots.robot import REACH_METHODS

TWO_PI = 2.0 * math.pi
# Reach boxes are rounded outward by this much (m or rad): floating-point evaluation of f(x, u) + w can land a
# few ulps outside the mathematically exact box, and sampling the real dynamics does find such escapes.
OUTWARD_ROUNDING = 1e-9
# The sweep box of the arc model splits the sampling period into this many equal pieces; the slack of the
# bound shrinks with the piece length (see ``_arc_sweep_box``).
SWEEP_PIECES = 8


# --------------------------------------------------------------------------------------------- interval helpers
def cos_range(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact range of ``cos`` over the intervals ``[lo, hi]`` (arrays, radians): ``(min, max)``."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    c_lo, c_hi = np.cos(lo), np.cos(hi)
    cmin = np.minimum(c_lo, c_hi)
    cmax = np.maximum(c_lo, c_hi)
    # cos peaks at 2*pi*k and bottoms at pi + 2*pi*k: is such a point inside [lo, hi]?
    has_max = np.ceil(lo / TWO_PI) * TWO_PI <= hi
    has_min = np.ceil((lo - math.pi) / TWO_PI) * TWO_PI + math.pi <= hi
    cmax = np.where(has_max, 1.0, cmax)
    cmin = np.where(has_min, -1.0, cmin)
    return cmin, cmax


def sin_range(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact range of ``sin`` over ``[lo, hi]``: ``sin(t) = cos(t - pi/2)``."""
    return cos_range(np.asarray(lo) - math.pi / 2, np.asarray(hi) - math.pi / 2)


def scaled_range(scale: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of ``scale * t`` for ``t`` in ``[lo, hi]`` (scale of either sign)."""
    a, b = scale * lo, scale * hi
    return np.minimum(a, b), np.maximum(a, b)


def _batch(lo, hi, u):
    return (np.atleast_2d(np.asarray(lo, dtype=float)), np.atleast_2d(np.asarray(hi, dtype=float)),
            np.atleast_2d(np.asarray(u, dtype=float)))


# ------------------------------------------------------------------------------------ per model: interval
def _unicycle_interval(lo, hi, u, tau):
    """The exact arc: the chord is one number per input; the heading interval is shifted by omega tau / 2."""
    v, om = u[:, 0], u[:, 1]
    c = chord_length(v, om, tau)
    shift = 0.5 * tau * om
    cmin, cmax = cos_range(lo[:, 2] + shift, hi[:, 2] + shift)
    smin, smax = sin_range(lo[:, 2] + shift, hi[:, 2] + shift)
    dx_lo, dx_hi = scaled_range(c, cmin, cmax)
    dy_lo, dy_hi = scaled_range(c, smin, smax)
    rlo = np.stack([lo[:, 0] + dx_lo, lo[:, 1] + dy_lo, lo[:, 2] + tau * om], axis=1)
    rhi = np.stack([hi[:, 0] + dx_hi, hi[:, 1] + dy_hi, hi[:, 2] + tau * om], axis=1)
    return rlo, rhi


def _euler_interval(lo, hi, u, tau):
    """The paper's Euler map: the displacement ``tau v (cos, sin)(th)`` over the heading interval."""
    v, om = u[:, 0], u[:, 1]
    cmin, cmax = cos_range(lo[:, 2], hi[:, 2])
    smin, smax = sin_range(lo[:, 2], hi[:, 2])
    dx_lo, dx_hi = scaled_range(tau * v, cmin, cmax)
    dy_lo, dy_hi = scaled_range(tau * v, smin, smax)
    rlo = np.stack([lo[:, 0] + dx_lo, lo[:, 1] + dy_lo, lo[:, 2] + tau * om], axis=1)
    rhi = np.stack([hi[:, 0] + dx_hi, hi[:, 1] + dy_hi, hi[:, 2] + tau * om], axis=1)
    return rlo, rhi


def _omni_interval(lo, hi, u, tau):
    return lo + tau * u, hi + tau * u


# Exact interval image of the box ``[lo, hi]`` under ``f(., u)``: ``(lo', hi')``, per model name.
INTERVAL = {"unicycle": _unicycle_interval, "unicycle_euler": _euler_interval, "omni": _omni_interval}


# -------------------------------------------------------------------------------- per model: growth bound
def _unicycle_growth(radius, u, tau):
    # d(x+)/d(th) = -c sin(th + omega tau / 2), |.| <= |c|; positions enter with slope 1.
    chord = np.abs(chord_length(u[:, 0], u[:, 1], tau))
    return np.stack([radius[:, 0] + chord * radius[:, 2], radius[:, 1] + chord * radius[:, 2], radius[:, 2]],
                    axis=1)


def _euler_growth(radius, u, tau):
    # Jacobian bound over the whole space: d(x+)/d(th) = -tau v sin(th), |.| <= tau |v|.
    speed = tau * np.abs(u[:, 0])
    return np.stack([radius[:, 0] + speed * radius[:, 2], radius[:, 1] + speed * radius[:, 2], radius[:, 2]],
                    axis=1)


def _omni_growth(radius, u, tau):
    return np.broadcast_to(radius, (max(len(radius), len(u)), 2)).copy()


# Componentwise bound ``L(u) @ radius`` with ``|f(x,u) - f(c,u)| <= L(u) |x - c|`` on the whole space.
GROWTH_BOUND = {"unicycle": _unicycle_growth, "unicycle_euler": _euler_growth, "omni": _omni_growth}


# ----------------------------------------------------------------------------------------------- the boxes
def reach_box(model: Model, lo, hi, u, tau, disturbance, method="interval"):
    """Box containing ``f(x, u) + w`` for every ``x`` in ``[lo, hi]`` and ``|w| <= disturbance``, for the
    robot ``model`` (``robots.models``): ``(rlo, rhi)``, each ``(N, n)``.

    ``method`` is ``interval`` (exact interval arithmetic, the default) or ``growth_bound`` (the classic
    centre-plus-radius bound of feedback refinement relations, Reissig et al. 2017).
    """
    lo, hi, u = _batch(lo, hi, u)
    w = np.asarray(disturbance, dtype=float)
    if method == "interval":
        rlo, rhi = INTERVAL[model.name](lo, hi, u, tau)
    elif method == "growth_bound":
        centre = 0.5 * (lo + hi)
        radius = 0.5 * (hi - lo)
        fc = model.post(centre, u, tau)
        r = GROWTH_BOUND[model.name](radius, u, tau)
        rlo, rhi = fc - r, fc + r
    else:
        raise ValueError(f"unknown reach method {method!r}; expected one of {REACH_METHODS}")
    return rlo - w - OUTWARD_ROUNDING, rhi + w + OUTWARD_ROUNDING


def sweep_box(model: Model, lo, hi, u, tau, disturbance):
    """Box containing every intermediate state ``phi(x, u, s) + (s / tau) w``, ``s`` in ``[0, tau]``, for every
    ``x`` in ``[lo, hi]`` and ``|w| <= disturbance`` (the motion between two samples, ``robots.models.Model``).

    Models whose flow is a straight segment (``phi(x, u, s) = x + (s / tau) (f(x, u) - x)``: ``omni``, and the
    Euler map's sampling-instant model) use the box hull of the cell and the reach box: the state at ``s`` is
    ``x + (s / tau) (f(x, u) + w - x)``, a convex combination of ``x`` (in the cell) and ``f(x, u) + w`` (in
    the reach box). The exact arc bulges beyond that hull; it has its own bound (``_arc_sweep_box``). The
    Euler map's hull is not a bound on the arc the physical robot drives.
    """
    if model.name == "unicycle":
        return _arc_sweep_box(lo, hi, u, tau, disturbance)
    lo, hi, u = _batch(lo, hi, u)
    rlo, rhi = reach_box(model, lo, hi, u, tau, disturbance, "interval")
    return np.minimum(lo, rlo), np.maximum(hi, rhi)


def _away(extent, sign):
    """A piece's motion bound ``max(0, extent)`` (``sign`` 1) or ``min(0, extent)`` (``sign`` -1), rounded
    outward, and exactly 0 when ``extent`` points clearly the other way (beyond 1e-12: floating-point error
    cannot flip it), so a face the robot moves away from stays where it is."""
    extent = np.asarray(extent, dtype=float)
    away = sign * extent < -1e-12
    return np.where(away, 0.0, sign * np.maximum(sign * extent, 0.0) + sign * OUTWARD_ROUNDING)


def _arc_sweep_box(lo, hi, u, tau, disturbance):
    """``sweep_box`` of the exact arc (model ``unicycle``), disturbance included.

    The box hull of the cell and the reach box is *not* enough: when the heading crosses an axis
    direction during the step, the arc bulges beyond both end points (by up to ``R (1 - cos a)``, ``R =
    |v / omega|``, ``a`` half the turn).

    Proof of the bound used. Split ``[0, tau]`` into pieces ``[s_j, s_j+1]`` of length ``h``. For ``s`` in a
    piece and a state ``x`` of the cell with heading ``th`` in ``[th_lo, th_hi]``, the position is

        p(s) = p + [D(s_j) + (s_j / tau) w_p] + integral_{s_j}^{s} (v (cos, sin)(th + omega t) + w_p / tau) dt

    with ``D(s) = c(s) (cos, sin)(th + omega s / 2)`` the nominal displacement. (1) ``p`` lies in the cell.
    (2) The range of ``D(s_j)`` over the heading interval is computed exactly as in ``_unicycle_interval``
    (chord constant, heading interval shifted), and ``(s_j / tau) w_p`` lies in ``(s_j / tau) [-W, W]``.
    (3) The integrand lies in ``[a - W / tau, b + W / tau]`` where ``[a, b]`` is the exact range of
    ``v cos`` (``v sin``) over the headings ``Phi_j = th_lo + omega [s_j, s_j+1] .. th_hi + omega [s_j,
    s_j+1]`` of the piece, so the integral (over a length ``s - s_j`` in ``[0, h]``) lies in
    ``[min(0, h (a - W / tau)), max(0, h (b + W / tau))]``. The sum contains ``p(s)``; the union over
    pieces is their hull. Keeping the disturbance inside the integral matters: the robot moves away from a
    face when it drives away faster than the disturbance can push, and then the box does not reach over
    that face into the neighbouring cell. The heading ``th + omega s + (s / tau) w_th`` is bounded the
    same way. Upper bounds are suprema that are not attained (the cell is half-open), so the half-open
    cell rule applies; every computed displacement is rounded outward, the cell's own faces are not (a
    displacement that is clearly negative, below ``-1e-12``, counts as 0, so the face stays exact).
    Piece 0 contains the cell; the reach box is not necessarily inside, so take the union with it.
    """
    lo, hi, u = _batch(lo, hi, u)
    W = np.broadcast_to(np.asarray(disturbance, dtype=float), (3,))
    v, om = u[:, 0], u[:, 1]
    h = tau / SWEEP_PIECES
    d_lo = np.zeros((len(lo), 2))     # displacement bounds of the positions, relative to the cell
    d_hi = np.zeros((len(lo), 2))
    th_lo = np.full(len(lo), np.inf)
    th_hi = np.full(len(lo), -np.inf)
    for j in range(SWEEP_PIECES):
        s0, s1 = j * h, (j + 1) * h
        c = chord_length(v, om, s0)
        shift = 0.5 * s0 * om
        base = [scaled_range(c, *cos_range(lo[:, 2] + shift, hi[:, 2] + shift)),
                scaled_range(c, *sin_range(lo[:, 2] + shift, hi[:, 2] + shift))]
        turn_lo = np.minimum(om * s0, om * s1)
        turn_hi = np.maximum(om * s0, om * s1)
        rate = [scaled_range(v, *cos_range(lo[:, 2] + turn_lo, hi[:, 2] + turn_hi)),
                scaled_range(v, *sin_range(lo[:, 2] + turn_lo, hi[:, 2] + turn_hi))]
        for q in range(2):
            grow = (s0 / tau) * W[q]
            down = _away(h * (rate[q][0] - W[q] / tau), -1.0)
            up = _away(h * (rate[q][1] + W[q] / tau), 1.0)
            if j == 0:
                piece_lo, piece_hi = down, up
            else:
                piece_lo = base[q][0] - grow + down - OUTWARD_ROUNDING
                piece_hi = base[q][1] + grow + up + OUTWARD_ROUNDING
            d_lo[:, q] = np.minimum(d_lo[:, q], piece_lo)
            d_hi[:, q] = np.maximum(d_hi[:, q], piece_hi)
        th_lo = np.minimum(th_lo, lo[:, 2] + turn_lo - (s1 / tau) * W[2])
        th_hi = np.maximum(th_hi, hi[:, 2] + turn_hi + (s1 / tau) * W[2])
    slo = np.stack([lo[:, 0] + d_lo[:, 0], lo[:, 1] + d_lo[:, 1], th_lo - OUTWARD_ROUNDING], axis=1)
    shi = np.stack([hi[:, 0] + d_hi[:, 0], hi[:, 1] + d_hi[:, 1], th_hi + OUTWARD_ROUNDING], axis=1)
    return slo, shi
