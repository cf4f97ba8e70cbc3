"""A robot's pose estimate: what a localizer (AMCL, a SLAM front end) tells the planner and the mapper (issue 22;
the robot file's ``localization: [ex, ey, etheta]``, ``robots.robot.RobotConfig.localization``).

The simulator knows every robot's true pose; the planner and the map update see only ``estimate = true +
error``, with ``|error| <= bound`` per component at every sampling instant (the heading difference wrapped to
[-pi, pi)). The error is a bounded random walk, correlated in time like a real localizer's, in one of three
modes (``simulate --localization``):

* ``uniform``: a Gaussian random walk on the error box, reflected at its faces (so its stationary law is
  uniform over the whole box), crossing the box in about ``WANDER_S`` seconds;
* ``extreme``: every component at its bound, with a sign that holds for ``FLIP_S`` seconds on average and then
  flips (a telegraph process): the worst case for the map update and the controllers;
* ``drift``: the error drifts towards a corner of the box (reaching it from 0 in ``DRIFT_S`` seconds) and stays
  there, until a re-localization (on average every ``RELOCALIZE_S`` seconds) resets it near 0 and picks a new
  corner.

Where the robot file bounds how fast the error changes (``localization_rate``), every mode moves the error by
at most ``rate * tau`` per sampling period and component: the extreme mode's flips become slides at that rate,
the drift's re-localizations too; and the estimate of such a robot does not change while the robot rests (AMCL
updates only after the robot moved by ``update_min_d`` / ``update_min_a``; a scan matcher at rest returns the
same pose): the controllers rely on it (``symbolic.abstraction``: the rate bounds the error's change between
two estimates the controller uses, and a resting robot keeps using the one it stopped with). A robot whose bound is 0 gets its true pose exactly (the same floats):
today's episodes are unchanged.

>>> import numpy as np
>>> loc = Localizer(np.array([[0.05, 0.05, 0.05], [0.0, 0.0, 0.0]]), "extreme", np.random.default_rng(0), 0.5)
>>> true = np.array([[1.0, 2.0, 3.1], [4.0, 5.0, 0.0]])
>>> est = loc.estimate(true)
>>> bool(np.allclose(np.abs(est[0, :2] - true[0, :2]), 0.05)), bool((est[1] == true[1]).all())
(True, True)
"""

from __future__ import annotations

import math

import numpy as np

from ..angles import wrap_angle

LOCALIZATION_MODES = ("uniform", "extreme", "drift")
WANDER_S = 20.0        # uniform: the random walk's standard deviation over this time is the box's width
FLIP_S = 10.0          # extreme: mean time a component keeps its sign
DRIFT_S = 30.0         # drift: time from 0 to the corner
RELOCALIZE_S = 60.0    # drift: mean time between re-localizations
RELOCALIZED = 0.2      # drift: a re-localization leaves an error within this share of the bound


def reflect(values: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """``values`` folded into ``[-bound, bound]`` by reflection at the faces (any overshoot; 0 where the bound
    is 0). Reflection keeps a symmetric random walk's stationary law uniform on the interval.

    >>> reflect(np.array([0.12, -0.07, 0.3]), np.array([0.1, 0.05, 0.1])).round(6).tolist()
    [0.08, -0.03, -0.1]
    """
    bound = np.asarray(bound, dtype=float)
    period = 4.0 * bound
    safe = np.where(period > 0, period, 1.0)
    y = np.mod(np.asarray(values, dtype=float) + bound, safe)
    folded = np.where(y > 2.0 * bound, period - y, y) - bound
    return np.where(bound > 0, np.clip(folded, -bound, bound), 0.0)


class Localizer:
    """The pose estimates of a team, one sampling instant at a time.

    ``bounds``: ``(N, 3)`` float, each robot's ``[ex, ey, etheta]`` (m, m, rad); ``mode``: one of
    ``LOCALIZATION_MODES``; ``rng``: the localizer's own ``numpy.random.Generator`` (the episode seed's 4th
    child); ``tau``: the sampling time (s); ``rates``: ``(N, 3)`` bounds on how fast each error changes (per
    second; ``inf``: unbounded; None: all unbounded). ``estimate(true_poses)`` advances the error by one
    instant and returns the estimates; ``max_error`` is the largest ``|estimate - true|`` realized so far, per
    robot and component (heading wrapped). Robots with a zero bound draw nothing and get their true pose.
    """

    def __init__(self, bounds, mode: str, rng: np.random.Generator, tau: float, rates=None):
        if mode not in LOCALIZATION_MODES:
            raise ValueError(f"localization mode must be one of {LOCALIZATION_MODES}, got {mode!r}")
        self.bounds = np.asarray(bounds, dtype=float).reshape(-1, 3)
        rates = np.full(self.bounds.shape, np.inf) if rates is None else np.asarray(rates, dtype=float)
        self.max_change = rates.reshape(self.bounds.shape) * float(tau)
        self.mode, self.rng, self.tau = mode, rng, float(tau)
        self.active = np.any(self.bounds > 0, axis=1)
        self.error = np.zeros_like(self.bounds)
        self.corner = np.ones_like(self.bounds)
        self.max_error = np.zeros_like(self.bounds)
        self.started = False

    @property
    def any_error(self) -> bool:
        """Whether some robot has a non-zero bound (then the episode records its estimates)."""
        return bool(self.active.any())

    def estimate(self, true_poses, resting=None) -> np.ndarray:
        """The estimates ``(N, 3)`` at this sampling instant, for the true poses ``(N, 3)`` (x, y, theta);
        ``resting``: ``(N,)`` bool, the robots that rested (zero input) during the last period, whose error
        stays where it was when their rate is bounded (module docstring)."""
        true_poses = np.asarray(true_poses, dtype=float)
        if not self.any_error:
            return true_poses.copy()
        before = self.error.copy()
        started = self.started
        self._advance()
        if started and resting is not None:
            frozen = np.asarray(resting, dtype=bool) & np.all(np.isfinite(self.max_change), axis=1)
            self.error[frozen] = before[frozen]
        est = true_poses.copy()
        a = self.active
        est[a, :2] = true_poses[a, :2] + self.error[a, :2]
        est[a, 2] = wrap_angle(true_poses[a, 2] + self.error[a, 2])
        realized = np.abs(est - true_poses)
        realized[:, 2] = np.abs(wrap_angle(est[:, 2] - true_poses[:, 2]))
        self.max_error = np.maximum(self.max_error, realized)
        return est

    def _advance(self) -> None:
        """One sampling period of the error process (the module docstring's modes), the change limited to
        ``max_change``; the first instant draws the error from the mode's start, unlimited."""
        b, rng, shape = self.bounds, self.rng, self.bounds.shape
        if not self.started:
            self.started = True
            self.corner = np.where(rng.random(shape) < 0.5, -1.0, 1.0)
            start = {"uniform": rng.uniform(-1.0, 1.0, shape), "extreme": self.corner,
                     "drift": RELOCALIZED * rng.uniform(-1.0, 1.0, shape)}[self.mode]
            self.error = b * start
            return
        if self.mode == "uniform":
            step = rng.normal(0.0, 1.0, shape) * 2.0 * b * math.sqrt(self.tau / WANDER_S)
            target = reflect(self.error + np.clip(step, -self.max_change, self.max_change), b)
        elif self.mode == "extreme":
            flip = rng.random(shape) < self.tau / FLIP_S
            self.corner = np.where(flip, -self.corner, self.corner)
            target = b * self.corner
        else:
            relocalize = rng.random(len(b)) < self.tau / RELOCALIZE_S
            corner = np.where(rng.random(shape) < 0.5, -1.0, 1.0)
            reset = RELOCALIZED * b * rng.uniform(-1.0, 1.0, shape)
            toward = b * self.corner - self.error
            drifted = self.error + np.clip(toward, -b * self.tau / DRIFT_S, b * self.tau / DRIFT_S)
            self.corner = np.where(relocalize[:, None], corner, self.corner)
            target = np.where(relocalize[:, None], reset, drifted)
        limited = np.clip(target, self.error - self.max_change, self.error + self.max_change)
        self.error = np.clip(limited, -b, b)
