"""The planner interface of the simulator: what a planner may know, and what it must do.

``run_episode`` (``episode``) drives any object that implements ``Planner``: the symbolic planners
(``exploration``) and the baselines (``baselines``) do. The planners an episode can name are the table in
``experiments.planners``, above the simulator."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable


# ------------------------------------------------------------------------------------------- the world
@dataclass(frozen=True)
class WorldInfo:
    """What a planner may know about the world before exploring it: the map frame, not its contents."""

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float]
    sampling_time: float
    max_time_s: float
    ids: tuple[str, ...]


# ---------------------------------------------------------------------------------------- detections
@dataclass(frozen=True)
class Detection:
    """A person one robot's scan saw at one sampling instant, as a people tracker reports it.

    ``person``: the person's id (the tracker's data association is perfect: a track keeps the id);
    ``x``, ``y``: the reported position (m, map frame, made from the robot's pose *estimate*); ``t``: the
    time of the scan (s); ``error``: a bound (m, per component: infinity norm) on ``|reported - true|``
    (``detection_error_bound``); ``robot``: the id of the detecting robot; ``radius``: the person's disc
    radius (m) as the tracker reports its size."""

    person: str
    x: float
    y: float
    t: float
    error: float
    robot: str
    radius: float


def detection_error_bound(people_noise: float, localization, measured_distance: float) -> float:
    """The bound (m, infinity norm) on ``|reported - true|`` of a detection made at ``measured_distance``
    (m: from the robot's pose estimate to the reported position) by a robot whose estimate is within
    ``localization`` ``[ex, ey, etheta]`` of its true pose and whose tracker errs by at most
    ``people_noise`` per component.

    The robot sees the person at ``v`` from its true position ``p`` and reports ``p^ + R(d) v + n``, so
    ``|reported - true| <= |p^ - p| + |R(d) v - v| + |n| <= (ex, ey) + |d| |v| + people_noise`` per
    component (``|(R(d) - I) v| = 2 |sin(d / 2)| |v|``), and ``|v| <= measured_distance + sqrt(2)
    people_noise`` (``|R(d) v + n| >= |v| - |n|``).

    >>> detection_error_bound(0.05, [0.0, 0.0, 0.0], 3.0)
    0.05
    >>> round(detection_error_bound(0.0, [0.02, 0.01, 0.01], 2.0), 6)
    0.04
    """
    ex, ey, et = (float(v) for v in localization)
    rho = float(measured_distance) + math.sqrt(2.0) * float(people_noise)
    return float(people_noise) + max(ex, ey) + et * rho


# ----------------------------------------------------------------------------------------- the planner
@runtime_checkable
class Planner(Protocol):
    """What ``run_episode`` drives: the symbolic planners and the baselines implement it.

    ``reset(team, world, rng, episode_dir)`` once before the first step:

    * ``team``: ``robots.team.Team`` (robots, d_ij, gamma, windows);
    * ``world``: ``WorldInfo``: the map frame only (shape, resolution, origin), the common sampling time,
      max_time_s and the robot ids; never the true map's contents;
    * ``rng``: ``numpy.random.Generator``, the planner's own child of the episode seed (use only this);
    * ``episode_dir``: ``pathlib.Path`` of the episode folder; a planner may write ``decisions/NNNN/`` (or
      the paper coordination's ``rounds/NNN/``) there.

    ``act(step, merged_map, poses) -> (inputs, done, info)`` at every sampling instant:

    * ``step``: int, the sampling instant k (time k * tau);
    * ``merged_map``: ``maps.occupancy.OccupancyMap``, the merge of the robots' maps after the scans at time k;
    * ``poses``: list of ``(3,)`` float arrays (x, y, theta), in team order: the robots' pose *estimates*
      (``sim.localization``: within each robot's ``localization`` bound of the true pose, which the planner
      never sees; the true poses when the bounds are 0); a model's state is ``pose[:model.n]`` (omni robots:
      theta is carried along and means nothing to the controller, but the scans are registered with it);
    * ``inputs``: list of per-robot input vectors, shape ``(robot.model.m,)``, e.g. (v, omega) or (vx, vy);
      the simulator saturates each component to the robot's input bounds (an actuator limit) and logs a
      "saturated" event when it had to;
    * ``done``: True when exploration is complete (the inputs of that call are not applied);
    * ``info``: dict, all keys optional: ``"round"`` (int, the planner's current round; a new value starts a
      round), ``"planning_s"`` (float, wall time this call spent planning, summed per round),
      ``"synthesis_s"`` (the synthesis part of it), ``"targets"`` (``{id: [xmin, xmax, ymin, ymax]}``, drawn
      in episode.png), ``"termination"`` (with ``done``: why the planner stopped, default "complete"),
      ``"events"`` (list of dicts, each written to events.jsonl with t and step added; ``"type"`` defaults
      to "planner"), ``"status"`` (a line for the progress output), ``"activity"`` (``{id: "waiting" |
      "no_plan" | "decision"}`` for robots that stand still this period and why: held by another robot's
      reservation, nothing to do, waiting for their next decision; ``sim.time_breakdown``).

    Optional attributes: ``name`` (what episode.json calls the planner), ``params`` (recorded in
    episode.json), ``deadline`` (set by the simulator to the ``time.monotonic()`` by which ``act`` should
    return, None for no limit), ``detections`` (a planner that has this attribute gets, before every
    ``act``, the tuple of ``Detection`` made by the robots' scans at time k: every person some beam of some
    robot's scan hit, once per detecting robot; empty when nobody is seen or the episode has no people;
    planners without it see nothing of the people).
    """

    def reset(self, team, world: WorldInfo, rng, episode_dir) -> None: ...

    def act(self, step: int, merged_map, poses) -> tuple[list, bool, dict]: ...
