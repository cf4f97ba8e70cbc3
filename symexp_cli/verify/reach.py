"""The verifiers' own reach and sweep boxes (DESIGN section 4), written independently of ``robots.models``.

Synthesis over-approximates the successors of a cell with ``robots.models.Model.reach_box``; if that code were wrong
(a sorting bug for negative speeds, a forgotten disturbance) a verifier that called it would accept the wrong
controller it produced. ``verify`` and ``verify.joint`` therefore recompute every box here, from the models'
closed-form dynamics written out again and an interval arithmetic of this module's own (extrema of ``cos`` and
``sin`` found by enumerating the critical points ``k pi`` and ``pi / 2 + k pi`` inside the interval, products by
taking the smaller and larger of the end-point products). Boxes are tight (exact ranges), so a sound
controller synthesized with either reach method passes.

Dynamics (inputs held for ``tau``; ``W`` the disturbance bound, entering as ``(s / tau) w`` at time ``s``):

* ``omni``: ``p(s) = p + s (vx, vy) + (s / tau) w``.
* ``unicycle`` (exact arc): ``p(s) = p + (2 v / omega) sin(omega s / 2) (cos, sin)(th + omega s / 2)``
  (``v s`` at ``omega = 0``), ``th(s) = th + omega s``.
* ``unicycle_euler`` (the paper's map): ``p+ = p + tau v (cos, sin)(th)``, straight in between.

API (batched): ``lo``, ``hi`` ``(N, n)`` boxes of states, ``u`` ``(N, m)`` inputs, ``tau`` seconds,
``disturbance`` ``(n,)``; both functions return ``(N, n)`` arrays ``(lower, upper)``.

* ``reach_box``: contains ``x(tau) + w`` for every state of the box and ``|w| <= W``.
* ``sweep_box``: contains ``x(s) + (s / tau) w`` for every ``s`` in ``[0, tau]`` as well.
"""

from __future__ import annotations

import math

import numpy as np

MODEL_NAMES = ("unicycle", "unicycle_euler", "omni")
ROUND_OUT = 1e-9   # floating-point evaluation of the dynamics can land a few ulps outside an exact box
PIECES = 8         # the unicycle's sweep: pieces of the period, each bounded by the mean value theorem


def _cos_bounds(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of ``cos`` over ``[a, b]``: the end points and every critical point ``k pi`` inside."""
    lo = np.minimum(np.cos(a), np.cos(b))
    hi = np.maximum(np.cos(a), np.cos(b))
    k0 = np.ceil(a / math.pi)
    k1 = np.floor(b / math.pi)
    some = k1 >= k0
    two = k1 - k0 >= 1                      # two consecutive critical points: both a max and a min
    k0_even = np.mod(k0, 2.0) == 0.0
    hi = np.where(some & (two | k0_even), 1.0, hi)
    lo = np.where(some & (two | ~k0_even), -1.0, lo)
    return lo, hi


def _sin_bounds(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of ``sin`` over ``[a, b]``: critical points ``pi / 2 + k pi`` (even k max, odd k min)."""
    lo = np.minimum(np.sin(a), np.sin(b))
    hi = np.maximum(np.sin(a), np.sin(b))
    k0 = np.ceil((a - 0.5 * math.pi) / math.pi)
    k1 = np.floor((b - 0.5 * math.pi) / math.pi)
    some = k1 >= k0
    two = k1 - k0 >= 1
    k0_even = np.mod(k0, 2.0) == 0.0
    hi = np.where(some & (two | k0_even), 1.0, hi)
    lo = np.where(some & (two | ~k0_even), -1.0, lo)
    return lo, hi


def _times(c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``{c t : t in [lo, hi]}`` for ``c`` of any sign."""
    p, q = c * lo, c * hi
    return np.where(p < q, p, q), np.where(p < q, q, p)


def _chord(v: np.ndarray, omega: np.ndarray, s: float) -> np.ndarray:
    """Signed chord of the arc after time ``s``: ``2 v sin(omega s / 2) / omega``, ``v s`` at ``omega = 0``."""
    straight = omega == 0.0
    safe = np.where(straight, 1.0, omega)
    return np.where(straight, v * s, 2.0 * v * np.sin(0.5 * safe * s) / safe)


def _arrays(model_name, lo, hi, u, disturbance):
    if model_name not in MODEL_NAMES:
        raise ValueError(f"verify_reach: unknown model {model_name!r}; expected one of {MODEL_NAMES}")
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    u = np.atleast_2d(np.asarray(u, dtype=float))
    n = 2 if model_name == "omni" else 3
    if lo.shape[1] != n or hi.shape != lo.shape or u.shape[1] != 2 or len(u) != len(lo):
        raise ValueError(f"verify_reach: {model_name} needs lo, hi (N, {n}) and u (N, 2); got {lo.shape}, "
                         f"{hi.shape}, {u.shape}")
    w = np.broadcast_to(np.asarray(disturbance, dtype=float), (n,)).copy()
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"verify_reach: the disturbance bound must be finite and >= 0, got {w}")
    return lo, hi, u, w


def _nominal(model_name, lo, hi, u, s):
    """Exact range of the nominal displacement after time ``s`` (no disturbance): ``(dlo, dhi)`` (N, n)."""
    if model_name == "omni":
        d = s * u
        return d, d.copy()
    v, om = u[:, 0], u[:, 1]
    if model_name == "unicycle":
        c, turn = _chord(v, om, s), 0.5 * om * s
    else:  # unicycle_euler: the heading of the sample, the full step along it
        c, turn = v * s, np.zeros_like(om)
    cx = _times(c, *_cos_bounds(lo[:, 2] + turn, hi[:, 2] + turn))
    cy = _times(c, *_sin_bounds(lo[:, 2] + turn, hi[:, 2] + turn))
    dth = om * s
    return np.stack([cx[0], cy[0], dth], axis=1), np.stack([cx[1], cy[1], dth], axis=1)


def reach_box(model_name: str, lo, hi, u, tau: float, disturbance) -> tuple[np.ndarray, np.ndarray]:
    """Box ``(rlo, rhi)`` containing every successor ``x(tau) + w`` of the states in ``[lo, hi]``."""
    lo, hi, u, w = _arrays(model_name, lo, hi, u, disturbance)
    dlo, dhi = _nominal(model_name, lo, hi, u, float(tau))
    return lo + dlo - w - ROUND_OUT, hi + dhi + w + ROUND_OUT


def sweep_box(model_name: str, lo, hi, u, tau: float, disturbance) -> tuple[np.ndarray, np.ndarray]:
    """Box ``(slo, shi)`` containing every state between the samples, ``x(s) + (s / tau) w``, ``s`` in
    ``[0, tau]``.

    Straight motions (``omni``, ``unicycle_euler``): ``x(s) + (s / tau) w`` is the convex combination
    ``(1 - s / tau) x + (s / tau) (x(tau) + w)``, inside the hull of the box and the reach box.
    The arc: on a piece ``[s0, s1]`` of length ``h``, ``x(s) + (s / tau) w = x + [D(s0) + (s0 / tau) w] +
    integral_{s0}^{s} (v (cos, sin)(th + omega t) + w / tau) dt``. ``D(s0)`` ranges exactly as in
    ``reach_box``; the integrand lies between the smallest and largest ``v cos`` (``v sin``) over the headings
    of the piece, minus and plus ``W / tau``, and the integral runs over a length in ``[0, h]``. The hull of
    the pieces' boxes is returned; computed displacements are rounded outward, the box's own faces are kept
    exact where the motion clearly points away from them (so a face is not pushed into the neighbour cell).

    The box contains ``[lo, hi]`` itself and its faces may be exactly those of ``[lo, hi]``: when converting
    it to cells, a face on a cell boundary must not count the neighbour, so pass the cell moved to the origin
    (positions enter additively) or take the cell's own index, as ``verify.controller.sweep_cells`` does. It need not
    contain ``reach_box``'s box: take their union for everything a step touches.
    """
    lo, hi, u, w = _arrays(model_name, lo, hi, u, disturbance)
    tau = float(tau)
    if model_name != "unicycle":
        rlo, rhi = reach_box(model_name, lo, hi, u, tau, w)
        return np.minimum(lo, rlo), np.maximum(hi, rhi)
    v, om = u[:, 0], u[:, 1]
    h = tau / PIECES
    n = len(lo)
    grow_lo = np.zeros((n, 2))
    grow_hi = np.zeros((n, 2))
    head_min = lo[:, 2].copy()
    head_max = hi[:, 2].copy()
    for j in range(PIECES):
        s0, s1 = j * h, (j + 1) * h
        dlo, dhi = _nominal(model_name, lo, hi, u, s0)
        head_lo = lo[:, 2] + np.where(om < 0, om * s1, om * s0)
        head_hi = hi[:, 2] + np.where(om < 0, om * s0, om * s1)
        for q, bounds in enumerate((_cos_bounds, _sin_bounds)):
            slow, fast = _times(v, *bounds(head_lo, head_hi))
            back = h * (slow - w[q] / tau)
            ahead = h * (fast + w[q] / tau)
            # the motion within the piece: 0 when it clearly points away from the face, else rounded out
            back = np.where(back > 1e-12, 0.0, np.minimum(back, 0.0) - ROUND_OUT)
            ahead = np.where(ahead < -1e-12, 0.0, np.maximum(ahead, 0.0) + ROUND_OUT)
            if j > 0:
                back = back + dlo[:, q] - (s0 / tau) * w[q] - ROUND_OUT
                ahead = ahead + dhi[:, q] + (s0 / tau) * w[q] + ROUND_OUT
            grow_lo[:, q] = np.minimum(grow_lo[:, q], back)
            grow_hi[:, q] = np.maximum(grow_hi[:, q], ahead)
        head_min = np.minimum(head_min, head_lo - (s1 / tau) * w[2] - ROUND_OUT)
        head_max = np.maximum(head_max, head_hi + (s1 / tau) * w[2] + ROUND_OUT)
    out_lo = np.stack([lo[:, 0] + grow_lo[:, 0], lo[:, 1] + grow_lo[:, 1], head_min], axis=1)
    out_hi = np.stack([hi[:, 0] + grow_hi[:, 0], hi[:, 1] + grow_hi[:, 1], head_max], axis=1)
    return out_lo, out_hi
