"""Robot models: the plants of the paper's section II-B, as the physical robots move (paper section IV-A).

A model is one small class registered by name: the nominal post map ``f(x, u)`` (the state at the next
sample) and ``motion`` (the physical robot between two samples, what the simulator integrates). What a
model's *cells* can reach, the over-approximations the symbolic models are built from, is the symbolic
core's business (``symbolic.reach``); the verifier has its own (``verify.reach``).

Every model here has the *translation structure* the synthesis relies on: each state component is updated as
``x_q + g_q(other components, u) + w_q``, so the successor box of a cell is the cell shifted by an offset box
that depends only on the non-position components and the input (DESIGN section 3, "Making synthesis fast").

States are ``(x, y)`` or ``(x, y, theta)``; headings in radians; lengths in metres; ``tau`` is the sampling
time in seconds and inputs are velocities (m/s, rad/s), so the paper's step-wise models are ``tau = 1``.

Models: ``unicycle`` (R1, the differential drive sampled exactly: the arc driven under a held input),
``unicycle_euler`` (the paper's Euler map of the same robot, for comparison; not sound for the real robot)
and ``omni`` (R2, R3). Robot configurations (a model with its radius, grid, inputs and sensor) are
``robots.robot``.
"""

from __future__ import annotations

import math

import numpy as np


class Model:
    """Base class: a sampled-data robot model ``x+ = f(x, u) + w`` with translation structure.

    Subclasses set ``name``, ``state_names``, ``input_names``, ``periodic`` (per state dimension) and implement
    ``post`` and ``motion``. Arrays are batched: states ``(N, n)``, inputs ``(N, m)``.

    **Between samples** (what ``motion`` is about): the input is held for the sampling period and the state at
    time ``s`` in ``[0, tau]`` is ``phi(x, u, s) + (s / tau) w``, where ``phi`` is the robot's continuous-time
    flow and ``w`` the disturbance of that step (``|w| <= disturbance`` componentwise): the error of driving
    grows linearly over the step and is ``w`` at the next sample, consistent with ``x+ = f(x, u) + w``
    whenever ``f(x, u) = phi(x, u, tau)``. A robot given the zero input stays exactly where it is (the
    disturbance models the error of driving; the simulator applies the same rule).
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


def chord_length(v, omega, s):
    """Signed chord of the arc driven in time ``s`` at speed ``v``, turn rate ``omega``:
    ``v s sinc(omega s / 2)`` (``sinc(a) = sin(a) / a``, 1 at 0)."""
    return v * s * np.sinc(omega * s / (2.0 * math.pi))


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


class UnicycleEuler(Unicycle):
    """The paper's R1 model as printed, the Euler map ``x+ = x + tau v cos(th)``, ``y+ = y + tau v sin(th)``,
    ``th+ = th + tau w``. Kept for comparison only: the physical robot (``motion``, what the simulator
    integrates) follows arcs, which leave this map's reach boxes by up to about ``v tau^2 |omega| / 2`` per
    axis (1.2 cm for R1), more than its disturbance bound."""

    name = "unicycle_euler"

    def post(self, x, u, tau):
        x = np.atleast_2d(x)
        u = np.atleast_2d(u)
        v, om = u[:, 0], u[:, 1]
        th = x[:, 2]
        return np.stack([x[:, 0] + tau * v * np.cos(th), x[:, 1] + tau * v * np.sin(th), th + tau * om], axis=1)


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


MODELS: dict[str, type[Model]] = {cls.name: cls for cls in (Unicycle, UnicycleEuler, Omni)}
