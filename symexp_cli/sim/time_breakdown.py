"""Where an episode's time goes, per robot (beyond the paper; README, "Exploration metrics").

Every sampling period of every robot falls in exactly one class, in simulated seconds, so a robot's classes
sum to the episode's ``exploration_time_s``:

* ``driving``: its input moves it (the model's post map changes its position);
* ``turning``: its input only turns it in place (a unicycle at ``v = 0``);
* ``waiting``: it stands still because another robot's reservation holds it (the planner says so);
* ``no_plan``: it stands still with nothing to do (no target, no certified plan, or its decision failed);
* ``decision``: it stands in its target waiting for its next decision (decision latency);
* ``idle``: it stands still for no reason its planner gave.

The planner explains a robot that stands still through ``info["activity"]`` (``sim.interface.Planner``):
``{id: "waiting" | "no_plan" | "decision"}``; that label wins over the input (a baseline holding its place
commands small corrections, which are not driving). Any other label, or none, is classified from the input
the robot is given. Nothing here changes how an episode runs.

>>> from symexp_cli.robots.models import Unicycle
>>> tb = TimeBreakdown(["R1"], [Unicycle()], 1.0)
>>> tb.add(np.zeros((1, 3)), [np.array([0.2, 0.0])], {})
>>> tb.add(np.zeros((1, 3)), [np.array([0.0, 0.1])], {})
>>> tb.add(np.zeros((1, 3)), [np.zeros(2)], {"R1": "waiting"})
>>> tb.per_robot()["R1"]["driving"], tb.per_robot()["R1"]["turning"], tb.per_robot()["R1"]["waiting"]
(1.0, 1.0, 1.0)
"""

from __future__ import annotations

import numpy as np

CLASSES = ("driving", "turning", "waiting", "no_plan", "decision", "idle")
STILL = ("waiting", "no_plan", "decision")  # the labels a planner may give a robot that stands still
_EPS = 1e-12


class TimeBreakdown:
    """Simulated seconds per class (module docstring) of each robot, fed once per sampling period."""

    def __init__(self, ids, models, tau: float):
        self.ids = list(ids)
        self.models = list(models)
        self.tau = float(tau)
        self.steps = np.zeros((len(self.ids), len(CLASSES)), dtype=np.int64)

    def classify(self, model, pose, u) -> str:
        """``driving``, ``turning`` or ``idle`` for the input ``u`` in ``pose`` (one period of the model)."""
        x = np.asarray(pose, dtype=float)[: model.n]
        nxt = model.post(x[None, :], np.asarray(u, dtype=float)[None, :], self.tau)[0]
        if np.any(np.abs(nxt[:2] - x[:2]) > _EPS):
            return "driving"
        if model.n > 2 and np.any(np.abs(nxt[2:] - x[2:]) > _EPS):
            return "turning"
        return "idle"

    def add(self, poses, inputs, activity) -> None:
        """One sampling period: ``poses`` ``(N, 3)`` at its start, the ``inputs`` applied, and the planner's
        ``activity`` labels (``{id: label}``, possibly empty)."""
        activity = activity or {}
        for i, (rid, model) in enumerate(zip(self.ids, self.models)):
            label = activity.get(rid)
            cls = label if label in STILL else self.classify(model, poses[i], inputs[i])
            self.steps[i, CLASSES.index(cls)] += 1

    def per_robot(self) -> dict:
        """``{id: {class: seconds}}``."""
        return {rid: {c: round(float(self.steps[i, q]) * self.tau, 9) for q, c in enumerate(CLASSES)}
                for i, rid in enumerate(self.ids)}

    def mean(self) -> dict:
        """``{class: seconds}`` averaged over the robots (the classes sum to the episode's time)."""
        if not self.ids:
            return {c: 0.0 for c in CLASSES}
        avg = self.steps.mean(axis=0) * self.tau
        return {c: round(float(avg[q]), 6) for q, c in enumerate(CLASSES)}
