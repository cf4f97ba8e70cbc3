"""Closed-loop exploration episodes on a true map (paper section III intro and IV; README,
"Exploration episodes, sweeps and reports").

One process, one episode: the robots of a team move on the ground-truth map with their true dynamics
(``world``), sense it with a 2D lidar (``sensing``), keep their own maps M_i, and a planner
(``interface.Planner``), which sees only the merged map (free wins: ``maps.merge.merge_certified``) and the
robots' pose estimates (``localization``; the true poses when the bounds are 0), chooses every robot's input at
every sampling instant. The simulator calls ``act`` once per sampling instant, so a
planner that needs many steps per decision plans when it decides and replays its controller on later calls.
``run_episode`` takes the planner object; the names an episode can give are ``experiments.planners``'s.

Metrics: ``exploration_time_s`` = steps x tau; ``explored_fraction`` = true free cells known free in the
merged map / true free cells (``explored_fraction_reachable``: the same over the true free cells a footprint
can reach from the starts, ``maps.geodesic.reachable_free``); ``explored_area_m2`` = those known free cells x
resolution^2; ``coverage_over_time`` = ``[t, explored_fraction]`` every 5 s and at the end;
``robot_obstacle_collisions`` (sum over robots, also ``..._per_robot``) and ``robot_robot_collisions`` (sum
over pairs, also ``..._per_pair``) count contact events; ``min_clearance_m`` = the smallest distance from a
footprint's edge to a true obstacle along the executed motion (0 at contact); ``min_separation_m`` /
``min_separation_inf_m`` = the smallest centre distance of two robots, Euclidean / infinity norm;
``path_length_m`` per robot; ``time_breakdown_s`` (per robot) and ``time_breakdown_mean_s`` (their mean) =
simulated seconds driving, turning in place, waiting on another robot's reservation, parked with no plan, in
decision latency and idle (``time_breakdown``); ``rounds`` = distinct ``info["round"]`` values; ``synthesis_s`` / ``planning_s``
= per round, the sums of ``info["synthesis_s"]`` / ``info["planning_s"]`` (``synthesis_s`` falls back to
``planning_s`` for a planner that does not report it); ``termination`` = complete | max_time | stalled, or the
planner's own reason (``info["termination"]`` with ``done``, e.g. the symbolic planner's no_joint_strategy);
``localization_error_max`` = per robot, the largest realized ``|estimate - true|`` ``[x, y, theta]``.
The folder it writes is ``episode_files``'s.

Everything random comes from ``numpy.random.SeedSequence(seed)`` and its children (dynamics, sensing, planner,
localization: the 4th child leaves the first three streams as they were before it existed), so one seed gives
the same trajectory, events and map; only wall-clock timing fields differ."""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from ..fileio import write_json
from ..maps.geodesic import reachable_free
from ..maps.map_history import FILE_NAME as MAP_HISTORY
from ..maps.map_history import MapHistory
from ..maps.occupancy import FREE, UNKNOWN, OccupancyMap
from ..provenance import versions
from .episode_files import EPISODE_FORMAT, Recorder, arena_name, json_float, jsonable, write_episode
from .interface import WorldInfo
from .metrics import DecisionLog, ExploreBenchTracker, PersonContacts
from .people import Crowd, check_people, person_source
from .starts import validate_starts
from .time_breakdown import TimeBreakdown
from .world import Simulator, StepOutcome

DEFAULT_MAX_TIME_S = 1800.0
DEFAULT_STALL_LIMIT_S = 300.0
STALL_MOVE_M = 0.25         # a robot "moved" when it got this far from where it was at the last progress
COVERAGE_EVERY_S = 5.0
# Terminations that cut an episode short from outside (its folder is valid, with "partial": true).
PARTIAL_TERMINATIONS = ("wall_budget", "interrupted")


def step_count(seconds: float, tau: float) -> int:
    """Sampling instants in ``seconds``: rounded up to a whole number of periods ``tau`` (``--max-time 0.5``
    with ``tau`` 1 s runs one step)."""
    return int(math.ceil(seconds / tau - 1e-9))


class StopRequest:
    """A cooperative stop flag for ``run_episode``: set by ``stop_on_signals`` (or by hand), read between
    steps. ``signum`` is the signal that set it (None when set by hand); ``on_set`` callbacks run once."""

    def __init__(self):
        self.signum = None
        self.is_set = False
        self.on_set: list = []

    def set(self, signum=None) -> None:
        first = not self.is_set
        self.is_set, self.signum = True, signum
        if first:
            for callback in self.on_set:
                callback()

    def __bool__(self) -> bool:
        return self.is_set


@contextlib.contextmanager
def stop_on_signals(stop: StopRequest | None = None, signals=(signal.SIGINT, signal.SIGTERM)):
    """Make SIGINT and SIGTERM set ``stop`` (yielded) instead of killing the process; a second signal raises
    ``KeyboardInterrupt``. The previous handlers are restored on exit. Outside the main thread (where Python
    cannot install handlers) nothing is installed and the flag is only set by hand."""
    stop = stop if stop is not None else StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum, frame):
        if stop.is_set:
            raise KeyboardInterrupt
        stop.set(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def run_episode(world: OccupancyMap, team, planner, episode_dir, *, seed: int = 0,
                max_time: float = DEFAULT_MAX_TIME_S, starts: dict | None = None, world_path=None,
                starts_path=None, stall_limit: float = DEFAULT_STALL_LIMIT_S, planner_name: str | None = None,
                progress: Callable[[dict], None] | None = None, disturbance: str = "uniform",
                max_wall: float | None = None, stop: StopRequest | None = None,
                name: str | None = None, localization: str = "uniform", people=None,
                people_path=None) -> dict:
    """Run one closed-loop exploration episode and write its folder; returns the ``episode.json`` content.

    ``world``: the true map (unknown cells count as obstacles); ``team``: a ``robots.team.Team``; ``planner``: a
    planner object (see the module docstring) or a name in ``experiments.planners.PLANNERS``; ``episode_dir``: the folder
    to write (``prepare_episode_dir`` checks that it is new or empty). ``starts``: ``{id: (3,) pose}``
    (default: the team's); they are validated (``InputError`` naming ``starts_path`` or the team file).
    Ends when the planner says done
    ("complete"), at ``max_time`` simulated seconds ("max_time") or when for ``stall_limit`` seconds no robot
    got ``STALL_MOVE_M`` away from where it was and the merged map did not grow ("stalled").
    ``disturbance``: ``uniform`` (within the bound) or ``extreme`` (every component at its bound, random sign).
    ``localization``: how the pose estimates err within the robots' bounds (``sim.localization``: ``uniform``,
    ``extreme`` or ``drift``); the planner sees only the estimates, ``estimates.csv`` records them.
    ``progress(status)`` is called after every step with ``{"t", "step", "round", "explored_fraction",
    "status", "events"}``: ``status`` the planner's info string of that step (None when it gives none),
    ``events`` the planner's events of that step (e.g. ``{"type": "no_plan", "robot", "reason"}``). ``name``: the arena's
    name in episode.json (default: ``sim.episode_files.arena_name`` of ``world_path``).
    ``max_wall``: wall-clock seconds at most ("wall_budget"); ``stop``: a ``StopRequest`` (``stop_on_signals``)
    that ends the episode at the next step ("interrupted"). Either way the folder is written as usual, with
    ``"partial": true`` and the metrics up to that moment. A planner with a ``deadline`` attribute gets the
    ``time.monotonic()`` by which it should return (None: no limit), set before each call and moved to now
    when ``stop`` is set.
    ``people``: a list of ``sim.people.Person`` (``sim.people.load_people``; checked against the true map,
    ``InputError`` naming ``people_path``) who walk the true map (``sim.people.Crowd``); their trajectories
    go to ``people.csv``, the robots' detections of them to ``detections.csv``, and a planner with a
    ``detections`` attribute gets each instant's (``interface.Planner``).
    """
    wall0, started = time.perf_counter(), time.time()
    wall_deadline = None if max_wall is None else time.monotonic() + max_wall
    episode_dir = Path(episode_dir)
    planner_name = planner_name or getattr(planner, "name", type(planner).__name__)
    if not (max_time > 0 and math.isfinite(max_time)):
        raise InputError(f"max_time must be a positive number of seconds, got {max_time!r}")
    if max_wall is not None and not (max_wall > 0 and math.isfinite(max_wall)):
        raise InputError(f"max_wall must be a positive number of seconds, got {max_wall!r}")
    poses0 = {i: np.asarray(p, dtype=float).copy() for i, p in (starts or team.start_poses()).items()}
    validate_starts(world, team, poses0, starts_path if starts_path is not None else team.path)
    people = list(people or ())
    check_people(world, people, people_path)
    episode_dir.mkdir(parents=True, exist_ok=True)

    # the 5th child (the people's) leaves the first four streams as they were before it existed
    seeds = np.random.SeedSequence(int(seed)).spawn(5)
    dynamics_rng, sensing_rng, planner_rng, localization_rng = (np.random.default_rng(s) for s in seeds[:4])
    motion_seed, detection_seed = seeds[4].spawn(2)
    avoid = [[*poses0[e.id][:2], e.radius] for e in team.robots]
    crowd = Crowd(people, world, np.random.default_rng(motion_seed), avoid) if people else None
    sim = Simulator(world, team, poses0, dynamics_rng, sensing_rng, disturbance=disturbance,
                    localization_rng=localization_rng, localization=localization, people=crowd,
                    detection_rng=np.random.default_rng(detection_seed))
    loop = _ClosedLoop(sim, planner, max_time, stall_limit, wall_deadline, stop, progress)
    sim.sense()
    world_info = WorldInfo(shape=tuple(world.shape), resolution=world.resolution, origin=tuple(world.origin),
                           sampling_time=sim.tau, max_time_s=float(max_time), ids=tuple(sim.ids))
    planner.reset(team, world_info, planner_rng, episode_dir)
    if stop is not None and hasattr(planner, "deadline"):
        stop.on_set.append(lambda: setattr(planner, "deadline", time.monotonic()))
    loop.run()

    episode = {
        "format": EPISODE_FORMAT,
        "partial": loop.termination in PARTIAL_TERMINATIONS,
        "inputs": {
            "name": name or arena_name(world_path),
            "world": {"path": None if world_path is None else str(world_path), "digest": world.digest,
                      "shape": list(world.shape), "resolution": world.resolution, "origin": list(world.origin),
                      "true_free_cells": loop.n_true_free, "reachable_free_cells": loop.n_reachable},
            "team": {"path": team.path, "contents": team.source,
                     "robots": {e.id: e.robot.source for e in team.robots},
                     "d_ij": {f"{a}-{b}": team.d_ij(a, b) for ai, a in enumerate(sim.ids) for b in sim.ids[ai + 1:]}},
            "starts": {i: [float(v) for v in poses0[i]] for i in sim.ids},
            "starts_path": None if starts_path is None else str(starts_path),
            "planner": planner_name,
            "planner_params": jsonable(getattr(planner, "params", {})),
            "stopping_rule": team.stopping_rule.to_json(),
            "seed": int(seed),
            "max_time_s": float(max_time),
            "stall_limit_s": float(stall_limit),
            "max_wall_s": None if max_wall is None else float(max_wall),
            "disturbance": disturbance,
            "localization": localization,
            "sampling_time_s": sim.tau,
            "people": None if not people else {"path": None if people_path is None else str(people_path),
                                               "contents": [person_source(p) for p in people]},
        },
        "versions": versions(),
        "metrics": loop.metrics(),
        "timing": {"started_unix_s": round(started, 3), "wall_s": None,
                   "planning_wall_s": round(loop.planning_wall, 6)},
        "files": {"trajectory": "trajectory.csv", "events": "events.jsonl", "final_map": "final_map.yaml",
                  "picture": "episode.png", "map_history": MAP_HISTORY,
                  "estimates": "estimates.csv" if sim.localizer.any_error else None,
                  "people": "people.csv" if crowd is not None else None,
                  "detections": "detections.csv" if crowd is not None else None,
                  "decisions": "decisions/" if (episode_dir / "decisions").is_dir() else None,
                  "rounds": "rounds/" if (episode_dir / "rounds").is_dir() else None},
    }
    write_episode(episode_dir, episode, loop.rec, world, loop.merged, sim)
    episode["timing"]["wall_s"] = round(time.perf_counter() - wall0, 6)

    write_json(episode_dir / "episode.json", episode)  # last: the folder is complete once this exists
    return episode


class _ClosedLoop:
    """The sampling loop of one episode (module docstring, "The step" and the metrics): at each instant check
    the limits, ask the planner, saturate and apply its inputs, sense; tally the safety monitor, collisions,
    path lengths and coverage on the way. ``run`` ends with ``termination`` set."""

    def __init__(self, sim: Simulator, planner, max_time: float, stall_limit: float, wall_deadline, stop,
                 progress):
        world, tau, n = sim.world, sim.tau, len(sim.ids)
        self.sim, self.planner, self.wall_deadline, self.stop, self.progress = (
            sim, planner, wall_deadline, stop, progress)
        self.max_steps = step_count(max_time, tau)
        self.stall_steps = step_count(stall_limit, tau)
        self.coverage_every = max(1, int(round(COVERAGE_EVERY_S / tau)))
        self.true_free = np.asarray(world.occ) == FREE
        self.n_true_free = int(self.true_free.sum())
        self.reachable = reachable_free(world, sim.poses, float(sim.radii.min()))
        self.n_reachable = int(self.reachable.sum())
        self.bench = ExploreBenchTracker(self.reachable)
        self.person_contacts = PersonContacts(sim.ids)
        self.decision_log = DecisionLog(sim.ids)
        self.stopped: tuple = ()  # robots a person stopped in the last period (interface.Planner.stopped)
        self.rec = Recorder(sim.ids, tau)
        self.breakdown = TimeBreakdown(sim.ids, [r.model for r in sim.robots], tau)
        self.rec.map_history = MapHistory.for_map(world, tau)
        clear0, self.min_sep, self.min_sep_inf = sim.snapshot_monitor()
        self.min_clear = clear0.copy()
        self.path_length = np.zeros(n)
        self.obstacle_collisions = np.zeros(n, dtype=int)
        self.pair_collisions: dict = {}
        self.step = 0
        self.termination = None
        self.termination_detail: dict = {}
        self.planning_wall = 0.0
        self.merged = None
        self.explored = 0
        self.fraction = 0.0

    def run(self) -> None:
        """Step until a limit is reached or the planner is done, then record the final row and event."""
        sim = self.sim
        last_progress, anchor, known_before = 0, sim.poses[:, :2].copy(), -1
        self.merged = sim.merged_map()
        while True:
            t = self.step * sim.tau
            if sim.localizer.any_error:
                self.rec.estimate(t, sim.estimates)
            if sim.people is not None:
                self.rec.people_at(t, sim.people.ids, sim.people.positions, sim.detections)
            known = int(np.count_nonzero(np.asarray(self.merged.occ) != UNKNOWN))
            self.explored = int(np.count_nonzero(self.true_free & (np.asarray(self.merged.occ) == FREE)))
            self.fraction = self.explored / self.n_true_free if self.n_true_free else 1.0
            if known > known_before or np.any(np.hypot(*(sim.poses[:, :2] - anchor).T) > STALL_MOVE_M):
                last_progress = self.step
                anchor = sim.poses[:, :2].copy()
            known_before = max(known, known_before)
            self.bench.update(t, self.merged.occ)
            self.rec.map_history.record(self.step, self.merged.occ)
            if self.step % self.coverage_every == 0:
                self.rec.coverage.append([round(t, 9), round(self.fraction, 6)])
            self.termination = self._limit_reached(last_progress)
            if self.termination:
                break
            inputs, info = self._plan(t)
            if self.termination:
                break
            self._advance(t, inputs, info)
        t_end = self.step * sim.tau
        self.rec.trajectory(t_end, sim.poses, [np.zeros(r.model.m) for r in sim.robots], sim.robots)
        self.rec.event(self.step, t_end, {"type": "termination", "termination": self.termination})
        if self.rec.coverage[-1][0] != round(t_end, 9):
            self.rec.coverage.append([round(t_end, 9), round(self.fraction, 6)])

    def _out_of_time(self):
        if self.stop:
            return "interrupted"
        if self.wall_deadline is not None and time.monotonic() >= self.wall_deadline:
            return "wall_budget"
        return None

    def _limit_reached(self, last_progress: int):
        """``max_time``, ``stalled``, ``interrupted`` or ``wall_budget`` when that ends the episode now."""
        if self.step >= self.max_steps:
            return "max_time"
        if self.step - last_progress >= self.stall_steps:
            return "stalled"
        return self._out_of_time()

    def _plan(self, t: float):
        """The planner's ``(inputs, info)`` for this instant; sets ``termination`` when it is done or when
        its deadline cut it short (then its inputs are not applied)."""
        planner = self.planner
        if hasattr(planner, "deadline"):
            planner.deadline = time.monotonic() if self.stop else self.wall_deadline
        if hasattr(planner, "detections"):
            planner.detections = tuple(self.sim.detections)
        if hasattr(planner, "stopped"):
            planner.stopped = self.stopped
        t_plan = time.perf_counter()
        inputs, done, info = planner.act(self.step, self.merged, [p.copy() for p in self.sim.estimates])
        dt_plan = time.perf_counter() - t_plan
        self.planning_wall += dt_plan
        info = info or {}
        self.rec.planner_info(self.step, t, info, dt_plan)
        self.decision_log.update(info.get("events"))
        if done:
            self.termination = info.get("termination", "complete")
            self.termination_detail = info.get("termination_detail", {})
        else:
            self.termination = self._out_of_time()
        return inputs, info

    def _advance(self, t: float, inputs, info: dict) -> None:
        """Apply ``inputs`` for one period, tally what happened, sense, and report progress."""
        sim, rec = self.sim, self.rec
        inputs, clipped = sim.saturate(inputs)
        if clipped:
            rec.event(self.step, t, {"type": "saturated", "robots": [sim.ids[i] for i in clipped]})
        rec.trajectory(t, sim.poses, inputs, sim.robots)
        self.breakdown.add(sim.poses, inputs, info.get("activity"))
        self._tally(sim.step(inputs), t)
        sim.sense()
        self.merged = sim.merged_map()
        self.step += 1
        if self.progress is not None:
            explored = np.count_nonzero(self.true_free & (np.asarray(self.merged.occ) == FREE))
            self.progress({"t": self.step * sim.tau, "step": self.step, "round": rec.current_round,
                           "explored_fraction": explored / max(1, self.n_true_free), "status": info.get("status"),
                           "events": list(info.get("events") or ())})

    def _tally(self, outcome: StepOutcome, t: float) -> None:
        """Path lengths, the monitor's minima and the step's collision events (``events.jsonl``, picture)."""
        sim, rec, tau, step = self.sim, self.rec, self.sim.tau, self.step
        self.path_length += outcome.displacement
        self.min_clear = np.minimum(self.min_clear, outcome.min_clearance)
        self.min_sep = min(self.min_sep, outcome.min_separation)
        self.min_sep_inf = min(self.min_sep_inf, outcome.min_separation_inf)
        for i in outcome.obstacle_events:
            self.obstacle_collisions[i] += 1
            rec.event(step + 1, t + tau, {"type": "collision", "kind": "robot_obstacle", "robot": sim.ids[i],
                                          "x": round(float(sim.poses[i, 0]), 6), "y": round(float(sim.poses[i, 1]), 6)})
        for a, b in outcome.pair_events:
            key = f"{sim.ids[a]}-{sim.ids[b]}"
            self.pair_collisions[key] = self.pair_collisions.get(key, 0) + 1
            mid = 0.5 * (sim.poses[a, :2] + sim.poses[b, :2])
            rec.event(step + 1, t + tau, {"type": "collision", "kind": "robot_robot",
                                          "robots": [sim.ids[a], sim.ids[b]],
                                          "x": round(float(mid[0]), 6), "y": round(float(mid[1]), 6)})
        self.person_contacts.update(outcome)
        self.stopped = tuple(sim.ids[i] for i in outcome.blocked_person)
        for i, j, caused in outcome.person_events:
            rec.event(step + 1, t + tau, {"type": "collision", "kind": "robot_person", "robot": sim.ids[i],
                                          "person": sim.people.ids[j], "robot_moving": bool(caused),
                                          "x": round(float(sim.poses[i, 0]), 6), "y": round(float(sim.poses[i, 1]), 6)})
            rec.collisions.append((sim.poses[i, :2].copy(), "person"))
        rec.collisions.extend((sim.poses[i, :2].copy(), "obstacle") for i in outcome.obstacle_events)
        rec.collisions.extend((0.5 * (sim.poses[a, :2] + sim.poses[b, :2]), "robot") for a, b in outcome.pair_events)

    def metrics(self) -> dict:
        """``episode.json``'s metrics (module docstring) after ``run``."""
        sim, rec = self.sim, self.rec
        t_end = self.step * sim.tau
        explored_reachable = int(np.count_nonzero(self.reachable & (np.asarray(self.merged.occ) == FREE)))
        metrics = {
            "exploration_time_s": round(t_end, 9),
            "steps": self.step,
            "explored_fraction": round(self.fraction, 6),
            "explored_fraction_reachable": (round(explored_reachable / self.n_reachable, 6) if self.n_reachable
                                            else 1.0),
            "explored_area_m2": round(self.explored * sim.world.resolution ** 2, 6),
            "coverage_over_time": rec.coverage,
            "robot_obstacle_collisions": int(self.obstacle_collisions.sum()),
            "robot_robot_collisions": int(sum(self.pair_collisions.values())),
            "robot_obstacle_collisions_per_robot": {i: int(c) for i, c in zip(sim.ids, self.obstacle_collisions)},
            "robot_robot_collisions_per_pair": self.pair_collisions,
            "min_clearance_m": json_float(float(self.min_clear.min())),
            "min_clearance_per_robot_m": {i: json_float(float(c)) for i, c in zip(sim.ids, self.min_clear)},
            "min_separation_m": json_float(self.min_sep),
            "min_separation_inf_m": json_float(self.min_sep_inf),
            "path_length_m": {i: round(float(d), 6) for i, d in zip(sim.ids, self.path_length)},
            "time_breakdown_s": self.breakdown.per_robot(),
            "time_breakdown_mean_s": self.breakdown.mean(),
            "rounds": len(rec.rounds),
            "synthesis_s": [round(r["synthesis_s"], 6) for r in rec.rounds.values()],
            "planning_s": [round(r["planning_s"], 6) for r in rec.rounds.values()],
            "termination": self.termination,
            **self.termination_detail,
            "localization_error_max": {i: [round(float(e), 9) for e in err]
                                       for i, err in zip(sim.ids, sim.localizer.max_error)},
        }
        metrics.update(self.bench.result(sim.own_maps, sim.ids, metrics["path_length_m"]))
        metrics.update(self.person_contacts.result())
        metrics.update(self.decision_log.result())
        return metrics
