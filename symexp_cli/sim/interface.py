"""The planner interface of the simulator: what a planner may know, and what it must do.

``run_episode`` (``episode``) drives any object that implements ``Planner``: the symbolic planners
(``exploration``) and the baselines (``baselines``) do. The planners an episode can name are the table in
``experiments.planners``, above the simulator."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


# ----------------------------------------------------------------------------------------- the planner
@dataclass(frozen=True)
class WorldInfo:
    """What a planner may know about the world before exploring it: the map frame, not its contents."""

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float]
    sampling_time: float
    max_time_s: float
    ids: tuple[str, ...]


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
    return, None for no limit).
    """

    def reset(self, team, world: WorldInfo, rng, episode_dir) -> None: ...

    def act(self, step: int, merged_map, poses) -> tuple[list, bool, dict]: ...
