"""Robot models and their reach over-approximations (paper sections II-B, IV-A; DESIGN section 3).

A model is one small class registered by name: the nominal post map ``f(x, u)`` and, for a box of states and
one input, a box that contains every successor (``Reach``-bar of the paper) for each over-approximation method.
Every model here has the *translation structure* the synthesis relies on: each state component is updated as
``x_q + g_q(other components, u) + w_q``, so the successor box of a cell is the cell shifted by an offset box
that depends only on the non-position components and the input (DESIGN section 3, "Making synthesis fast").
Because of that structure the upper bound of a reach box computed from a half-open cell is a supremum that is
never attained, which is what lets grids map boxes to cells with the half-open rule (see ``grid.Grid``).

States are ``(x, y)`` or ``(x, y, theta)``; headings in radians; lengths in metres; ``tau`` is the sampling
time in seconds and inputs are velocities (m/s, rad/s), so the paper's step-wise models are ``tau = 1``.

Models: ``unicycle`` (R1, the differential drive sampled exactly: the arc driven under a held input),
``unicycle_euler`` (the paper's Euler map of the same robot, for comparison; not sound for the real robot)
and ``omni`` (R2, R3). Besides the reach box at the next sample each model gives ``motion`` (the physical
robot between samples, what the simulator integrates) and ``sweep_box`` (a box holding every intermediate
state, for inter-sample safety). The verifiers do not use this module's boxes (``verify_reach``).

Robot configurations (``configs/robots/*.yaml``) are parsed by ``load_robot`` into a validated ``RobotConfig``;
errors name the file and the key.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError

TWO_PI = 2.0 * math.pi
REACH_METHODS = ("interval", "growth_bound")
# Reach boxes are rounded outward by this much (m or rad): floating-point evaluation of f(x, u) + w can land a
# few ulps outside the mathematically exact box, and sampling the real dynamics does find such escapes.
OUTWARD_ROUNDING = 1e-9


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


# ------------------------------------------------------------------------------------------------------- models
class Model:
    """Base class: a sampled-data robot model ``x+ = f(x, u) + w`` with translation structure.

    Subclasses set ``name``, ``state_names``, ``input_names``, ``periodic`` (per state dimension) and implement
    ``post``, ``reach_interval``, ``growth_bound`` and ``motion``. Arrays are batched: states ``(N, n)``,
    inputs ``(N, m)``.

    **Between samples** (what ``motion`` and ``sweep_box`` are about): the input is held for the sampling
    period and the state at time ``s`` in ``[0, tau]`` is ``phi(x, u, s) + (s / tau) w``, where ``phi`` is the
    robot's continuous-time flow and ``w`` the disturbance of that step (``|w| <= disturbance`` componentwise):
    the error of driving grows linearly over the step and is ``w`` at the next sample, consistent with
    ``x+ = f(x, u) + w`` whenever ``f(x, u) = phi(x, u, tau)``. A robot given the zero input stays exactly
    where it is (the disturbance models the error of driving; the simulator applies the same rule).
    """

    name: str = ""
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    periodic: tuple[bool, ...] = ()

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    def post(self, x: np.ndarray, u: np.ndarray, tau: float) -> np.ndarray:
        """Nominal successor ``f(x, u)`` (no disturbance, headings not wrapped)."""
        raise NotImplementedError

    def motion(self, x: np.ndarray, u: np.ndarray, tau: float, w: np.ndarray, fractions) -> np.ndarray:
        """The physical robot's state at times ``s = g * tau`` of one sampling period, ``g`` in ``fractions``
        (``(K,)`` in ``[0, 1]``), from the single state ``x`` ``(n,)`` under the held input ``u`` ``(m,)``
        and the step's disturbance ``w`` ``(n,)``: ``(K, n)``, headings not wrapped (see the class)."""
        raise NotImplementedError

    def reach_interval(self, lo, hi, u, tau):
        """Exact interval image of the box ``[lo, hi]`` under ``f(., u)``: ``(lo', hi')``."""
        raise NotImplementedError

    def growth_bound(self, radius, u, tau):
        """Componentwise bound ``L(u) @ radius`` with ``|f(x,u) - f(c,u)| <= L(u) |x - c|`` on the whole space."""
        raise NotImplementedError

    def reach_box(self, lo, hi, u, tau, disturbance, method="interval"):
        """Box containing ``f(x, u) + w`` for every ``x`` in ``[lo, hi]`` and ``|w| <= disturbance``.

        ``method`` is ``interval`` (exact interval arithmetic, the default) or ``growth_bound`` (the classic
        centre-plus-radius bound of feedback refinement relations, Reissig et al. 2017).
        """
        lo, hi, u = _batch(lo, hi, u)
        w = np.asarray(disturbance, dtype=float)
        if method == "interval":
            rlo, rhi = self.reach_interval(lo, hi, u, tau)
        elif method == "growth_bound":
            centre = 0.5 * (lo + hi)
            radius = 0.5 * (hi - lo)
            fc = self.post(centre, u, tau)
            r = self.growth_bound(radius, u, tau)
            rlo, rhi = fc - r, fc + r
        else:
            raise ValueError(f"unknown reach method {method!r}; expected one of {REACH_METHODS}")
        return rlo - w - OUTWARD_ROUNDING, rhi + w + OUTWARD_ROUNDING

    def sweep_box(self, lo, hi, u, tau, disturbance):
        """Box containing every intermediate state ``phi(x, u, s) + (s / tau) w``, ``s`` in ``[0, tau]``, for
        every ``x`` in ``[lo, hi]`` and ``|w| <= disturbance`` (the motion between two samples).

        Models whose flow is a straight segment (``phi(x, u, s) = x + (s / tau) (f(x, u) - x)``) use this
        default: the state at ``s`` is ``x + (s / tau) (f(x, u) + w - x)``, a convex combination of ``x``
        (in the cell) and ``f(x, u) + w`` (in the reach box), so it lies in the box hull of the two.
        """
        lo, hi, u = _batch(lo, hi, u)
        rlo, rhi = self.reach_box(lo, hi, u, tau, disturbance, "interval")
        return np.minimum(lo, rlo), np.maximum(hi, rhi)


def _batch(lo, hi, u):
    return (np.atleast_2d(np.asarray(lo, dtype=float)), np.atleast_2d(np.asarray(hi, dtype=float)),
            np.atleast_2d(np.asarray(u, dtype=float)))


def chord_length(v, omega, s):
    """Signed chord of the arc driven in time ``s`` at speed ``v``, turn rate ``omega``:
    ``v s sinc(omega s / 2)`` (``sinc(a) = sin(a) / a``, 1 at 0)."""
    return v * s * np.sinc(omega * s / (2.0 * math.pi))


# The sweep box of the arc model splits the sampling period into this many equal pieces; the slack of the
# bound shrinks with the piece length (see ``Unicycle.sweep_box``).
SWEEP_PIECES = 8


def _away(extent, sign):
    """A piece's motion bound ``max(0, extent)`` (``sign`` 1) or ``min(0, extent)`` (``sign`` -1), rounded
    outward, and exactly 0 when ``extent`` points clearly the other way (beyond 1e-12: floating-point error
    cannot flip it), so a face the robot moves away from stays where it is."""
    extent = np.asarray(extent, dtype=float)
    away = sign * extent < -1e-12
    return np.where(away, 0.0, sign * np.maximum(sign * extent, 0.0) + sign * OUTWARD_ROUNDING)


class Unicycle(Model):
    """Differential drive (the paper's R1), sampled exactly: the input ``(v, omega)`` is held for ``tau`` and
    the robot drives the arc ``x(s) = x + c(s) cos(th + omega s / 2)``, ``y(s) = y + c(s) sin(th + omega s / 2)``,
    ``th(s) = th + omega s`` with the chord ``c(s) = v s sinc(omega s / 2)``; ``f(x, u)`` is the arc's end
    point (``s = tau``). At ``omega = 0`` this is the straight segment of the Euler map ``UnicycleEuler``.

    Translation structure holds: the position update ``c(tau) (cos, sin)(th + omega tau / 2)`` depends on the
    heading and the input only, so the reach box of a cell is the cell shifted by an offset box.
    """

    name = "unicycle"
    state_names = ("x", "y", "theta")
    input_names = ("v", "omega")
    periodic = (False, False, True)

    def post(self, x, u, tau):
        x = np.atleast_2d(x)
        u = np.atleast_2d(u)
        v, om = u[:, 0], u[:, 1]
        th = x[:, 2]
        c = chord_length(v, om, tau)
        mid = th + 0.5 * tau * om
        return np.stack([x[:, 0] + c * np.cos(mid), x[:, 1] + c * np.sin(mid), th + tau * om], axis=1)

    def motion(self, x, u, tau, w, fractions):
        s = tau * np.asarray(fractions, dtype=float)
        v, om = float(u[0]), float(u[1])
        c = chord_length(v, om, s)
        mid = x[2] + 0.5 * om * s
        g = (s / tau)[:, None]
        return np.stack([x[0] + c * np.cos(mid), x[1] + c * np.sin(mid), x[2] + om * s], axis=1) + g * w[None, :]

    def reach_interval(self, lo, hi, u, tau):
        # The chord is one number per input; the heading interval is shifted by omega tau / 2.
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

    def growth_bound(self, radius, u, tau):
        # d(x+)/d(th) = -c sin(th + omega tau / 2), |.| <= |c|; positions enter with slope 1.
        chord = np.abs(chord_length(u[:, 0], u[:, 1], tau))
        return np.stack([radius[:, 0] + chord * radius[:, 2], radius[:, 1] + chord * radius[:, 2], radius[:, 2]],
                        axis=1)

    def sweep_box(self, lo, hi, u, tau, disturbance):
        """Box containing the arc between two samples, disturbance included (see ``Model``).

        The box hull of the cell and the reach box is *not* enough: when the heading crosses an axis
        direction during the step, the arc bulges beyond both end points (by up to ``R (1 - cos a)``, ``R =
        |v / omega|``, ``a`` half the turn).

        Proof of the bound used. Split ``[0, tau]`` into pieces ``[s_j, s_j+1]`` of length ``h``. For ``s`` in a
        piece and a state ``x`` of the cell with heading ``th`` in ``[th_lo, th_hi]``, the position is

            p(s) = p + [D(s_j) + (s_j / tau) w_p] + integral_{s_j}^{s} (v (cos, sin)(th + omega t) + w_p / tau) dt

        with ``D(s) = c(s) (cos, sin)(th + omega s / 2)`` the nominal displacement. (1) ``p`` lies in the cell.
        (2) The range of ``D(s_j)`` over the heading interval is computed exactly as in ``reach_interval``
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
        W = np.broadcast_to(np.asarray(disturbance, dtype=float), (self.n,))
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


class UnicycleEuler(Unicycle):
    """The paper's R1 model as printed, the Euler map ``x+ = x + tau v cos(th)``, ``y+ = y + tau v sin(th)``,
    ``th+ = th + tau w``. Kept for comparison only: the physical robot (``motion``, what the simulator
    integrates) follows arcs, which leave these reach boxes by up to about ``v tau^2 |omega| / 2`` per axis
    (1.2 cm for R1), more than its disturbance bound. Its sweep box is the straight-segment hull of the
    paper's sampling-instant model, not a bound on the arc."""

    name = "unicycle_euler"

    def post(self, x, u, tau):
        x = np.atleast_2d(x)
        u = np.atleast_2d(u)
        v, om = u[:, 0], u[:, 1]
        th = x[:, 2]
        return np.stack([x[:, 0] + tau * v * np.cos(th), x[:, 1] + tau * v * np.sin(th), th + tau * om], axis=1)

    def reach_interval(self, lo, hi, u, tau):
        v, om = u[:, 0], u[:, 1]
        cmin, cmax = cos_range(lo[:, 2], hi[:, 2])
        smin, smax = sin_range(lo[:, 2], hi[:, 2])
        dx_lo, dx_hi = scaled_range(tau * v, cmin, cmax)
        dy_lo, dy_hi = scaled_range(tau * v, smin, smax)
        rlo = np.stack([lo[:, 0] + dx_lo, lo[:, 1] + dy_lo, lo[:, 2] + tau * om], axis=1)
        rhi = np.stack([hi[:, 0] + dx_hi, hi[:, 1] + dy_hi, hi[:, 2] + tau * om], axis=1)
        return rlo, rhi

    def growth_bound(self, radius, u, tau):
        # Jacobian bound over the whole space: d(x+)/d(th) = -tau v sin(th), |.| <= tau |v|.
        speed = tau * np.abs(u[:, 0])
        return np.stack([radius[:, 0] + speed * radius[:, 2], radius[:, 1] + speed * radius[:, 2], radius[:, 2]],
                        axis=1)

    sweep_box = Model.sweep_box


class Omni(Model):
    """Omnidirectional robot (the paper's R2, R3): ``x+ = x + tau vx``, ``y+ = y + tau vy`` (exact: the
    velocity is held, so the robot moves along the straight segment)."""

    name = "omni"
    state_names = ("x", "y")
    input_names = ("vx", "vy")
    periodic = (False, False)

    def post(self, x, u, tau):
        return np.atleast_2d(x) + tau * np.atleast_2d(u)

    def motion(self, x, u, tau, w, fractions):
        g = np.asarray(fractions, dtype=float)[:, None]
        return x[None, :] + g * (tau * np.asarray(u, dtype=float)[None, :] + w[None, :])

    def reach_interval(self, lo, hi, u, tau):
        return lo + tau * u, hi + tau * u

    def growth_bound(self, radius, u, tau):
        return np.broadcast_to(radius, (max(len(radius), len(u)), 2)).copy()


MODELS: dict[str, type[Model]] = {cls.name: cls for cls in (Unicycle, UnicycleEuler, Omni)}


# ------------------------------------------------------------------------------------------------------ configs
NOISE_MODELS = ("uniform", "gaussian")


@dataclass(frozen=True)
class SensorConfig:
    """A 2D lidar (``sensing``): ``range`` (m), ``beams`` per scan, and its range noise.

    ``noise`` is the *bound* (m) on the range error: every measured hit range lies within ``noise`` of the
    true one, which is what lets the map update stay sound (``sensing.update_map``). ``noise_model`` says how
    the error is drawn in simulation: ``uniform`` in ``[-noise, noise]``, or ``gaussian`` with standard
    deviation ``noise_std`` truncated (redrawn) at the bound. In the robot file ``sensor.noise`` is either a
    number (the bound, uniform) or ``{model: uniform, bound: B}`` / ``{model: gaussian, std: S, bound: B}``.
    """

    range: float = 8.0
    beams: int = 360
    noise: float = 0.0
    noise_model: str = "uniform"
    noise_std: float = 0.0


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot configuration (DESIGN section 2, robot model).

    ``eta``, ``disturbance``, ``lower``, ``upper`` have one entry per state dimension; position bounds are
    ``nan`` (the map decides them). ``inputs`` is the full input grid, one row per input.
    """

    model: Model
    radius: float
    eta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    periodic: tuple[bool, ...]
    input_axes: tuple[np.ndarray, ...]
    disturbance: np.ndarray
    sampling_time: float
    reach: str
    sensor: SensorConfig
    source: dict = field(default_factory=dict, compare=False)
    path: str | None = None

    @property
    def inputs(self) -> np.ndarray:
        """All inputs, ``(n_inputs, m)``: the Cartesian product of the input axes, last axis fastest."""
        mesh = np.meshgrid(*self.input_axes, indexing="ij")
        return np.stack([g.ravel() for g in mesh], axis=1)

    def to_json(self) -> str:
        """The configuration as JSON (what controller files store as ``model``)."""
        return json.dumps(self.source, sort_keys=True)

    def with_overrides(self, **changes) -> "RobotConfig":
        """A copy with some fields replaced (used by the CLI's ``--eta``/``--reach`` options and by tests)."""
        import dataclasses

        source = dict(self.source)
        if "eta" in changes:
            source["eta"] = [float(e) for e in changes["eta"]]
            changes["eta"] = np.asarray(changes["eta"], dtype=float)
        if "reach" in changes:
            source["reach"] = changes["reach"]
        if "disturbance" in changes:
            changes["disturbance"] = np.asarray(changes["disturbance"], dtype=float)
            source["disturbance"] = [float(w) for w in changes["disturbance"]]
        return dataclasses.replace(self, source=source, **changes)


# Sanity bounds of a robot file (config.check_number): beyond them a value is a typo, not a robot.
ROBOT_KEYS = ("model", "radius", "eta", "states", "inputs", "disturbance", "sampling_time", "reach", "sensor")
MAX_LENGTH_M = 1000.0       # radius, eta, disturbance, sensor range
MAX_SAMPLING_TIME_S = 3600.0
MAX_INPUT_MAGNITUDE = 100.0  # m/s or rad/s
MAX_INPUTS = 100_000         # inputs in all (the product of the axes)
MAX_BEAMS = 100_000


def robot_config_from_dict(data: dict, path=None) -> RobotConfig:
    """Validate a robot configuration mapping (the contents of a ``configs/robots/*.yaml``); unknown keys
    are refused (a model class may accept more through its ``config_keys``)."""
    from .config import check_bool, check_keys, check_mapping, number_at, vector_at

    check_mapping(data, None, path, "a mapping of robot settings")
    name = data.get("model")
    if not isinstance(name, str) or name not in MODELS:
        raise InputError(f"unknown model {name!r}; expected one of {sorted(MODELS)}", path, "model")
    model = MODELS[name]()
    check_keys(data, ROBOT_KEYS + tuple(getattr(model, "config_keys", ())), path)
    n = model.n
    radius = number_at(data, "radius", path, positive=True, maximum=MAX_LENGTH_M)
    tau = number_at(data, "sampling_time", path, positive=True, maximum=MAX_SAMPLING_TIME_S)
    eta = np.asarray(vector_at(data, "eta", n, path, positive=True, maximum=MAX_LENGTH_M), dtype=float)
    disturbance = np.asarray(vector_at(data, "disturbance", n, path, nonnegative=True, default=[0.0] * n,
                                       maximum=MAX_LENGTH_M), dtype=float)

    lower = np.full(n, np.nan)
    upper = np.full(n, np.nan)
    periodic = list(model.periodic)
    states = data.get("states") or {}
    if not isinstance(states, dict):
        raise InputError("expected a mapping of state name to bounds", path, "states")
    for q, sname in enumerate(model.state_names[2:], start=2):
        spec = states.get(sname)
        if spec is None:
            if model.periodic[q]:
                spec = {"min": -math.pi, "max": math.pi, "periodic": True}
            else:
                raise InputError("missing bounds for a non-position state", path, f"states.{sname}")
        if not isinstance(spec, dict):
            raise InputError("expected {min, max, periodic}", path, f"states.{sname}")
        check_keys(spec, ("min", "max", "periodic"), path, f"states.{sname}")
        lo = number_at(spec, "min", path, prefix=f"states.{sname}.")
        hi = number_at(spec, "max", path, prefix=f"states.{sname}.")
        if hi <= lo:
            raise InputError("max must be greater than min", path, f"states.{sname}")
        periodic[q] = check_bool(spec.get("periodic", model.periodic[q]), f"states.{sname}.periodic", path)
        lower[q], upper[q] = lo, hi
        if periodic[q]:
            cells = (hi - lo) / eta[q]
            if abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
                raise InputError(
                    f"eta for the periodic state {sname} must divide its period {hi - lo:g} into whole cells "
                    f"(got {cells:.6f} cells)", path, "eta")
            eta[q] = (hi - lo) / round(cells)
    unknown_states = set(states) - set(model.state_names[2:])
    if unknown_states:
        raise InputError(f"unknown state(s) {sorted(unknown_states)} for model {name}", path, "states")

    spec_inputs = data.get("inputs")
    if not isinstance(spec_inputs, dict):
        raise InputError("expected a mapping of input name to {min, max, step}", path, "inputs")
    axes = []
    for iname in model.input_names:
        spec = spec_inputs.get(iname)
        key = f"inputs.{iname}"
        if not isinstance(spec, dict):
            raise InputError("missing or not a mapping {min, max, step}", path, key)
        check_keys(spec, ("min", "max", "step"), path, key)
        lo = number_at(spec, "min", path, prefix=key + ".", maximum=MAX_INPUT_MAGNITUDE)
        hi = number_at(spec, "max", path, prefix=key + ".", maximum=MAX_INPUT_MAGNITUDE)
        if lo < -MAX_INPUT_MAGNITUDE:
            raise InputError(f"must be >= {-MAX_INPUT_MAGNITUDE:g}, got {lo!r}", path, key + ".min")
        step = number_at(spec, "step", path, positive=True, prefix=key + ".")
        if hi < lo:
            raise InputError("max must be >= min", path, key)
        count = (hi - lo) / step
        total = math.prod(len(a) for a in axes) * (count + 1)
        if total > MAX_INPUTS:
            raise InputError(f"step {step} gives {count + 1:.3g} values, {total:.3g} inputs in all (at most "
                             f"{MAX_INPUTS}); use a coarser step", path, key + ".step")
        if abs(count - round(count)) > 1e-6:
            raise InputError(f"step {step} does not divide [{lo}, {hi}] evenly", path, key)
        axis = lo + step * np.arange(round(count) + 1)
        axis[np.abs(axis) < 1e-12] = 0.0
        axes.append(axis)
    unknown_inputs = set(spec_inputs) - set(model.input_names)
    if unknown_inputs:
        raise InputError(f"unknown input(s) {sorted(unknown_inputs)} for model {name}", path, "inputs")

    reach = data.get("reach", "interval")
    if not isinstance(reach, str) or reach not in REACH_METHODS:
        raise InputError(f"unknown reach method {reach!r}; expected one of {list(REACH_METHODS)}", path, "reach")
    sensor_spec = data.get("sensor") or {}
    if not isinstance(sensor_spec, dict):
        raise InputError("expected a mapping {range, beams, noise}", path, "sensor")
    check_keys(sensor_spec, ("range", "beams", "noise"), path, "sensor")
    sensor_spec = {"range": 8.0, "beams": 360, "noise": 0.0, **sensor_spec}
    noise = sensor_spec["noise"]
    if isinstance(noise, dict):
        noise_model = noise.get("model", "uniform")
        if noise_model not in NOISE_MODELS:
            raise InputError(f"unknown noise model {noise_model!r}; expected one of {list(NOISE_MODELS)}", path,
                             "sensor.noise.model")
        unknown = set(noise) - {"model", "bound", "std"}
        if unknown:
            raise InputError(f"unknown key(s) {sorted(unknown)}", path, "sensor.noise")
        bound = number_at(noise, "bound", path, nonnegative=True, prefix="sensor.noise.", maximum=MAX_LENGTH_M)
        std = 0.0
        if noise_model == "gaussian":
            std = number_at(noise, "std", path, positive=True, prefix="sensor.noise.", maximum=MAX_LENGTH_M)
            if bound <= 0:
                raise InputError("a gaussian noise needs a bound > 0 (it is truncated there)", path,
                                 "sensor.noise.bound")
        elif "std" in noise:
            raise InputError("std only applies to the gaussian noise model", path, "sensor.noise.std")
    else:
        noise_model, std = "uniform", 0.0
        bound = number_at(sensor_spec, "noise", path, nonnegative=True, prefix="sensor.", maximum=MAX_LENGTH_M)
    beams = number_at(sensor_spec, "beams", path, positive=True, prefix="sensor.", maximum=MAX_BEAMS)
    if beams != int(beams):
        raise InputError(f"expected a whole number, got {sensor_spec['beams']!r}", path, "sensor.beams")
    sensor = SensorConfig(
        range=number_at(sensor_spec, "range", path, positive=True, prefix="sensor.", maximum=MAX_LENGTH_M),
        beams=int(beams),
        noise=bound, noise_model=noise_model, noise_std=std,
    )
    if sensor.noise >= sensor.range:
        raise InputError("the noise bound must be smaller than the range", path, "sensor.noise")
    source = json.loads(json.dumps(data, default=str))
    return RobotConfig(model=model, radius=radius, eta=eta, lower=lower, upper=upper, periodic=tuple(periodic),
                       input_axes=tuple(axes), disturbance=disturbance, sampling_time=tau, reach=reach,
                       sensor=sensor, source=source, path=None if path is None else str(path))


def load_robot(path) -> RobotConfig:
    """Read and validate ``configs/robots/*.yaml``; errors name the file and the key."""
    from .fileio import read_yaml

    return robot_config_from_dict(read_yaml(path), Path(path))
