"""Closed-loop exploration episodes on a true map (paper section III intro and IV; README,
"Exploration episodes, sweeps and reports").

One process, one episode: the robots of a team move on the ground-truth map with their true dynamics (the
closed-form arcs for a differential drive, plus a disturbance drawn within its bound), sense it with a 2D lidar
(``sensing``), keep their own maps M_i, and a planner, which sees only the merged map (``maps.merge_maps``,
the paper's max rule) and the robots' poses, chooses every robot's input at every sampling instant.

Planner interface
-----------------
A planner is any object with two methods (the symbolic planner and the baselines of ``baselines`` implement
it)::

    reset(team, world, rng, episode_dir) -> None
        team:        team.Team (robots, d_ij, gamma, windows)
        world:       WorldInfo: the map frame only (shape, resolution, origin), the common sampling time,
                     max_time_s and the robot ids; never the true map's contents
        rng:         numpy.random.Generator, the planner's own child of the episode seed (use only this)
        episode_dir: pathlib.Path of the episode folder; a planner may write decisions/NNNN/ (or the paper
                     coordination's rounds/NNN/) there

    act(step, merged_map, poses) -> (inputs, done, info)
        step:        int, the sampling instant k (time k * tau)
        merged_map:  maps.OccupancyMap, the merge of the robots' maps after the scans at time k
        poses:       list of (3,) float arrays (x, y, theta), in team order; a model's state is
                     pose[:model.n] (omni robots: theta is carried along unchanged and means nothing)
        inputs:      list of per-robot input vectors, shape (robot.model.m,), e.g. (v, omega) or (vx, vy);
                     the simulator saturates each component to the robot's input bounds (an actuator
                     limit) and logs a "saturated" event when it had to
        done:        True when exploration is complete (the inputs of that call are not applied)
        info:        dict, all keys optional:
                       "round": int, the planner's current round (a new value starts a round)
                       "planning_s": float, wall time this call spent planning (summed per round)
                       "synthesis_s": float, the synthesis part of it (summed per round)
                       "targets": {id: [xmin, xmax, ymin, ymax]}, current targets (drawn in episode.png)
                       "termination": with done, why the planner stopped (default "complete")
                       "events": list of dicts, each written to events.jsonl (with t and step added;
                                 "type" defaults to "planner"), e.g. {"type": "synthesis_failure", ...}

The simulator calls ``act`` once per sampling instant, so a planner that needs many steps per round (the
symbolic one) plans when a round starts and replays its controller on later calls. The planners an episode
can name are the table in ``planners`` (``planners.get_planner``).

The step
--------
All robots share one sampling time ``tau``. Robots move with their true continuous-time dynamics
(``models.Model.motion``): the input is held for the period, a unicycle drives the exact arc (whatever model
its controller was synthesized with: ``unicycle_euler`` is only the paper's approximation of the same robot),
an omni robot the straight segment, and the disturbance ``w_k`` (uniform in ``[-disturbance, disturbance]``,
or at its bound with ``extreme``) grows linearly over the period, ``(s / tau) w_k`` at time ``s``, so the pose
at the next sample is the flow's end point plus ``w_k`` (headings wrapped to [-pi, pi)). The disturbance
models the error of driving, so a robot given the zero input (at rest) stays exactly where it is (the
composition's "park" goal relies on this). Contacts are checked along the true path (the arc, not its
chord), at ``substeps`` points (more when a step is longer than half a map cell). A robot whose footprint (disc of its radius) would overlap
a true obstacle (occupied or unknown cell of the true map, or outside it) or another robot's footprint
(centre distance < r_i + r_j) stops where the contact begins (bisection, to 1e-4 of the step); its heading
still turns (a disc's footprint does not depend on it). Contacts are counted once per contact event: a new
event starts only after the robot (the pair) was free again, i.e. its footprint edge got more than
``contact_release`` metres away. Robot-obstacle and robot-robot events are counted separately (Fig. 2).

An independent safety monitor (exact point-to-square distances through a k-d tree of obstacle boundary cells,
a different code path from the collision check) records along the executed motion, at every substep, the
clearance of each footprint to the true obstacles and the distance between every two robot centres, both
Euclidean and in the infinity norm that the symbolic separation guarantee ``||p_i - p_j|| >= d_ij`` is about.

Episode folder
--------------
``episode.json`` (written last: the folder is complete once it exists): ``inputs`` (world path, digest,
shape, resolution, origin; the team file's contents and every robot's model; starts; planner and its
``params``; seed, max_time_s, stall_limit_s, sampling_time_s), ``versions`` (symexp, numpy, scipy, numba,
python), ``metrics``, ``timing`` (wall clock: ``wall_s``, ``planning_wall_s``). ``trajectory.csv``:
``t,robot,x,y,theta,v,omega`` at every sampling instant, with the (saturated) input applied from that instant
on; for an omni robot ``v`` is the speed ``hypot(vx, vy)``, ``omega`` is 0 and ``theta`` its fixed start
heading; the last row of each robot has zero input. ``events.jsonl``: one JSON object per line with ``t``,
``step``, ``type`` (``collision`` with ``kind`` robot_obstacle / robot_robot, ``round``, ``targets``,
``saturated``, ``termination``, and whatever the planner reports). ``decisions/NNNN/`` (or ``rounds/NNN/``):
the planner's.
``final_map.yaml/.pgm``: the merged map at the end (ROS map_saver format). ``episode.png``: the picture.

Metrics: ``exploration_time_s`` = steps x tau; ``explored_fraction`` = true free cells known free in the
merged map / true free cells (``explored_fraction_reachable``: the same over the true free cells 8-connected
to a start cell); ``explored_area_m2`` = those known free cells x resolution^2; ``coverage_over_time`` =
``[t, explored_fraction]`` every 5 s and at the end; ``robot_obstacle_collisions`` (sum over robots, also
``..._per_robot``) and ``robot_robot_collisions`` (sum over pairs, also ``..._per_pair``) count contact
events; ``min_clearance_m`` = the smallest distance from a footprint's edge to a true obstacle along the
executed motion (0 at contact); ``min_separation_m`` / ``min_separation_inf_m`` = the smallest centre
distance of two robots, Euclidean / infinity norm; ``path_length_m`` per robot; ``rounds`` = distinct
``info["round"]`` values; ``synthesis_s`` / ``planning_s`` = per round, the sums of ``info["synthesis_s"]``
/ ``info["planning_s"]`` (``synthesis_s`` falls back to ``planning_s`` for a planner that does not report
it); ``termination`` = complete | max_time | stalled, or the planner's own reason (``info["termination"]``
with ``done``, e.g. the symbolic planner's no_joint_strategy).

Everything random comes from ``numpy.random.SeedSequence(seed)`` and its children (dynamics, sensing, planner),
so one seed gives the same trajectory, events and map; only wall-clock timing fields differ.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import shutil
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numba as nb
import numpy as np

from .errors import InputError
from .maps import FREE, OCCUPIED, UNKNOWN, OccupancyMap, merge_maps
from .names import arena_name
from .planners import get_planner
from .results import EPISODE_FORMAT, versions
from .sensing import obstacle_mask, scan

DISTURBANCE_MODES = ("uniform", "extreme")

DEFAULT_MAX_TIME_S = 1800.0
DEFAULT_STALL_LIMIT_S = 300.0
STALL_MOVE_M = 0.25         # a robot "moved" when it got this far from where it was at the last progress
CONTACT_RELEASE_M = 0.05    # a contact ends when the footprints are this far apart again (beyond the
                            # random walk a resting robot makes under its disturbance)
COVERAGE_EVERY_S = 5.0
# Terminations that cut an episode short from outside (its folder is valid, with "partial": true).
PARTIAL_TERMINATIONS = ("wall_budget", "interrupted")
_BISECT_STEPS = 14          # 2**-14 of a step: a stopped robot is within ~15 micrometres of the contact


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


# ------------------------------------------------------------------------------------ footprint geometry
@nb.njit(cache=True)
def _distance_to_obstacles(obstacle, res, ox, oy, points, window):
    """Euclidean distance from each point ``(K, 2)`` to the nearest obstacle square or to the outside of the
    grid, exact when it is below ``window`` metres (else ``window``). ``obstacle``: bool ``(rows, cols)``."""
    rows, cols = obstacle.shape
    xmax = ox + cols * res
    ymax = oy + rows * res
    out = np.empty(points.shape[0])
    for q in range(points.shape[0]):
        px = points[q, 0]
        py = points[q, 1]
        if not (px > ox and px < xmax and py > oy and py < ymax):
            out[q] = 0.0
            continue
        best = min(window, px - ox, xmax - px, py - oy, ymax - py)
        c0 = max(0, int(math.floor((px - best - ox) / res)))
        c1 = min(cols - 1, int(math.floor((px + best - ox) / res)))
        r0 = max(0, int(math.floor((py - best - oy) / res)))
        r1 = min(rows - 1, int(math.floor((py + best - oy) / res)))
        for r in range(r0, r1 + 1):
            y0 = oy + r * res
            dy = max(y0 - py, 0.0, py - (y0 + res))
            if dy >= best:
                continue
            for c in range(c0, c1 + 1):
                if obstacle[r, c]:
                    x0 = ox + c * res
                    dx = max(x0 - px, 0.0, px - (x0 + res))
                    d = math.sqrt(dx * dx + dy * dy)
                    if d < best:
                        best = d
        out[q] = best
    return out


def distance_to_obstacles(obstacle: np.ndarray, resolution: float, origin, points, window: float = 1.0):
    """Distance (m) from world points ``(K, 2)`` to the nearest true obstacle: an obstacle cell's closed
    square (``obstacle`` bool ``(rows, cols)``, row 0 = lowest y) or the outside of the grid; 0 outside or on
    the grid's edge. Exact below ``window`` m, else ``window``. A footprint of radius r overlaps an obstacle
    iff the distance from its centre is < r."""
    pts = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=float))[:, :2])
    return _distance_to_obstacles(obstacle, float(resolution), float(origin[0]), float(origin[1]), pts,
                                  float(window))


class SafetyMonitor:
    """Exact distance from points to the true obstacles, independent of the collision check.

    A point in an obstacle cell is at distance 0. Otherwise candidates are the obstacle cells with a free
    4-neighbour (the nearest point of the obstacle set lies on one of their squares), found with a k-d tree
    of their centres: if the nearest centre is at distance c, every square within c has its centre within
    ``c + res / sqrt(2)``; the exact point-to-square distance is taken over those, and over the grid's outer
    edge (outside counts as obstacle).
    """

    def __init__(self, world: OccupancyMap):
        from scipy import ndimage
        from scipy.spatial import cKDTree

        obstacle = np.asarray(world.occ) != FREE
        free = ~obstacle
        near_free = ndimage.binary_dilation(free, structure=ndimage.generate_binary_structure(2, 1))
        rows, cols = np.nonzero(obstacle & near_free)
        self.res = world.resolution
        self.extent = world.extent
        ox, oy = world.origin
        self.world = world
        self.obstacle = obstacle
        self.lower = np.stack([ox + cols * self.res, oy + rows * self.res], axis=1)
        self.tree = cKDTree(self.lower + 0.5 * self.res) if len(rows) else None

    def distance(self, points) -> np.ndarray:
        """Euclidean distance (m) from each point ``(K, 2)`` to the nearest obstacle square or the outside."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
        xmin, xmax, ymin, ymax = self.extent
        edge = np.minimum.reduce([pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin, ymax - pts[:, 1]])
        out = np.maximum(edge, 0.0)
        rows, cols = self.world.cell_of(pts[:, 0], pts[:, 1])
        inside = self.world.in_bounds(rows, cols)
        out[inside & self.obstacle[np.where(inside, rows, 0), np.where(inside, cols, 0)]] = 0.0
        if self.tree is None:
            return out
        nearest, _ = self.tree.query(pts)
        groups = self.tree.query_ball_point(pts, nearest + self.res * math.sqrt(0.5) + 1e-9)
        for q, idx in enumerate(groups):
            if out[q] <= 0.0 or not idx:
                continue
            lo = self.lower[idx]
            d = np.maximum(np.maximum(lo - pts[q], 0.0), pts[q] - (lo + self.res))
            out[q] = min(out[q], float(np.sqrt((d * d).sum(axis=1)).min()))
        return out


# ---------------------------------------------------------------------------------------------- starts
def validate_starts(world: OccupancyMap, team, poses: dict, source) -> None:
    """``InputError`` (naming ``source``, the team or poses file, and the robot) when a start footprint
    touches an occupied or unknown cell of the true map or leaves it, or two starts are closer than d_ij in
    the infinity norm (section III-C; Remark 3.14: runs must start where the distances hold). Also checks
    that the robots share one sampling time (``InputError`` naming the team file)."""
    taus = {e.id: e.robot.sampling_time for e in team.robots}
    if len(set(taus.values())) != 1:
        raise InputError(f"all robots must share one sampling time, got {taus}", team.path, "robots")
    missing = [e.id for e in team.robots if e.id not in poses]
    if missing:
        raise InputError(f"no start pose for robot(s) {missing}", source)
    obstacle = obstacle_mask(world.occ)
    for entry in team.robots:
        p = poses[entry.id]
        d = float(distance_to_obstacles(obstacle, world.resolution, world.origin, p[None, :2],
                                        window=entry.radius + 1.0)[0])
        if d <= entry.radius:
            raise InputError(
                f"start ({p[0]:g}, {p[1]:g}) is inside an obstacle: its footprint (radius "
                f"{entry.radius:g} m) touches an occupied or unknown cell of the world map or leaves it "
                f"(clearance {d - entry.radius:.3f} m)", source, entry.id)
    ids = team.ids
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            pa, pb = poses[ids[a]], poses[ids[b]]
            dist = float(np.max(np.abs(pa[:2] - pb[:2])))
            need = team.d_ij(ids[a], ids[b])
            if dist < need:
                raise InputError(
                    f"starts of {ids[a]} and {ids[b]} are {dist:.3f} m apart (infinity norm), closer than "
                    f"d_ij = {need:g} m", source, f"{ids[a]}-{ids[b]}")


# ------------------------------------------------------------------------------------------- simulator
@dataclass
class StepOutcome:
    """What one sampling period did. Indices are team positions."""

    poses: np.ndarray                                   # (N, 3) after the step
    displacement: np.ndarray                            # (N,) metres travelled
    blocked_obstacle: np.ndarray                        # (N,) bool: stopped by a true obstacle
    blocked_pairs: list = field(default_factory=list)   # [(i, j)] stopped by each other
    obstacle_events: list = field(default_factory=list)  # [i]: new robot-obstacle contact events
    pair_events: list = field(default_factory=list)      # [(i, j)]: new robot-robot contact events
    min_clearance: np.ndarray | None = None             # (N,) footprint clearance along the motion, m
    min_separation: float = math.inf                    # Euclidean centre distance, m
    min_separation_inf: float = math.inf                # infinity-norm centre distance, m


class Simulator:
    """The team on the true map: poses, true dynamics with disturbance, contacts, lidar and own maps.

    ``poses`` is ``(N, 3)`` (x, y, theta) in team order; ``own_maps[i]`` is robot i's map M_i (int8, the
    true map's grid, starting all unknown). Call ``sense()`` at every sampling instant (the first before
    any step), ``step(inputs)`` to advance one sampling period.
    """

    def __init__(self, world: OccupancyMap, team, starts: dict | None, dynamics_rng, sensing_rng,
                 substeps: int = 10, contact_release: float = CONTACT_RELEASE_M, disturbance: str = "uniform"):
        taus = {e.id: e.robot.sampling_time for e in team.robots}
        if len(set(taus.values())) != 1:
            raise InputError(f"all robots must share one sampling time, got {taus}", team.path, "robots")
        self.world = world
        self.team = team
        self.ids = list(team.ids)
        self.robots = [e.robot for e in team.robots]
        self.radii = np.array([e.radius for e in team.robots])
        self.tau = float(next(iter(taus.values())))
        starts = starts if starts is not None else team.start_poses()
        self.poses = np.array([np.asarray(starts[i], dtype=float)[:3] for i in self.ids])
        self.obstacle = obstacle_mask(world.occ)
        self.monitor = SafetyMonitor(world)
        self.own_maps = [np.full(world.shape, UNKNOWN, dtype=np.int8) for _ in self.ids]
        self.dynamics_rng = dynamics_rng
        if disturbance not in DISTURBANCE_MODES:
            raise InputError(f"disturbance must be one of {DISTURBANCE_MODES}, got {disturbance!r}")
        self.extreme = disturbance == "extreme"
        self.sensing_rng = sensing_rng
        self.substeps = int(substeps)
        self.contact_release = float(contact_release)
        n = len(self.ids)
        self.in_contact_obstacle = np.zeros(n, dtype=bool)
        self.in_contact_pair = np.zeros((n, n), dtype=bool)
        self.lower = [np.array([ax.min() for ax in r.input_axes]) for r in self.robots]
        self.upper = [np.array([ax.max() for ax in r.input_axes]) for r in self.robots]

    # --------------------------------------------------------------------------- sensing and maps
    def sense(self) -> int:
        """Every robot scans at its pose and updates its own map; returns the number of changed cells."""
        changed = 0
        for i, robot in enumerate(self.robots):
            changed += scan(self.world.occ, self.obstacle, self.own_maps[i], self.world.resolution,
                            self.world.origin, self.poses[i], robot.sensor, self.sensing_rng)
        return changed

    def merged_map(self) -> OccupancyMap:
        """The paper's merged map of the robots' own maps (``maps.merge_maps``)."""
        w = self.world
        return merge_maps([OccupancyMap(m, w.resolution, w.origin) for m in self.own_maps])

    def distance(self, points) -> np.ndarray:
        """Collision-check distance (m) from world points to the true obstacles (numba kernel)."""
        w = self.world
        return distance_to_obstacles(self.obstacle, w.resolution, w.origin, points,
                                     window=float(self.radii.max()) + 1.0)

    # ------------------------------------------------------------------------------------- inputs
    def saturate(self, inputs) -> tuple[list[np.ndarray], list[int]]:
        """Inputs clipped to each robot's input bounds; also the indices of robots that needed clipping.
        A missing, wrongly shaped or non-finite input is a ``ValueError`` (a planner bug)."""
        if len(inputs) != len(self.ids):
            raise ValueError(f"planner returned {len(inputs)} inputs for {len(self.ids)} robots")
        out, clipped = [], []
        for i, u in enumerate(inputs):
            u = np.asarray(u, dtype=float).reshape(-1)
            if u.shape != (self.robots[i].model.m,) or not np.all(np.isfinite(u)):
                raise ValueError(f"planner input for {self.ids[i]} must be {self.robots[i].model.m} finite "
                                 f"numbers, got {u!r}")
            c = np.clip(u, self.lower[i], self.upper[i])
            if np.any(np.abs(c - u) > 1e-9):
                clipped.append(i)
            out.append(c)
        return out, clipped

    # --------------------------------------------------------------------------------------- step
    def propose(self, inputs) -> np.ndarray:
        """Proposed poses ``(N, 3)`` after one period: the true continuous-time motion plus the disturbance
        (``motion`` at the end of the period). Draws the disturbances and keeps them (``self.step_w``)."""
        self._draw(inputs)
        proposed = self.poses.copy()
        for i, robot in enumerate(self.robots):
            proposed[i, :robot.model.n] = self._motion(i, np.array([1.0]))[0]
        proposed[:, 2] = (proposed[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return proposed

    def _draw(self, inputs) -> None:
        """This period's inputs and disturbances, drawn for every robot in team order every step (so the
        random stream does not depend on contacts); a robot given the zero input gets none (it stays put)."""
        self.step_start = self.poses.copy()
        self.step_u, self.step_w = [], []
        for robot, u in zip(self.robots, inputs):
            u = np.asarray(u, dtype=float).reshape(-1)
            w = self.dynamics_rng.uniform(-robot.disturbance, robot.disturbance)
            if self.extreme:  # every component at its bound, a random sign each
                w = np.where(w < 0, -robot.disturbance, robot.disturbance)
            if not np.any(u != 0.0):  # the disturbance models the error of driving: a robot at rest stays put
                w = np.zeros_like(w)
            self.step_u.append(u)
            self.step_w.append(np.asarray(w, dtype=float))

    def _motion(self, i: int, fractions) -> np.ndarray:
        """Robot i's state ``(K, n)`` at fractions ``g`` of the current period: the model's continuous-time
        motion (the exact arc for a unicycle) with the disturbance growing linearly, ``g * w``
        (``models.Model``); the zero input keeps the robot exactly where it is."""
        robot = self.robots[i]
        n = robot.model.n
        x0 = self.step_start[i, :n]
        g = np.atleast_1d(np.asarray(fractions, dtype=float))
        if not np.any(self.step_u[i] != 0.0):
            return np.repeat(x0[None, :], len(g), axis=0)
        return robot.model.motion(x0, self.step_u[i], self.tau, self.step_w[i], g)

    def _position(self, i: int, g) -> np.ndarray:
        """Robot i's position ``(K, 2)`` at fractions ``g`` (array) of the current period."""
        return self._motion(i, g)[:, :2]

    def step(self, inputs) -> StepOutcome:
        """Advance every robot one sampling period with ``inputs`` (already saturated), resolving contacts
        along the true motion (arcs, not chords)."""
        p0 = self.poses[:, :2].copy()
        proposed = self.propose(inputs)
        n = len(self.ids)
        # path length per robot, from a fine polyline of the motion (sets the substep count)
        fine = np.linspace(0.0, 1.0, 33)
        tracks = [self._position(i, fine) for i in range(n)]
        reach = np.array([float(np.sqrt((np.diff(t, axis=0) ** 2).sum(axis=1)).sum()) for t in tracks])
        moving = np.array([float(np.abs(t - t[0]).max()) > 0.0 for t in tracks], dtype=bool)
        longest = float(reach.max()) if n else 0.0
        k = max(self.substeps, int(math.ceil(longest / (0.5 * self.world.resolution))))
        fractions = np.arange(1, k + 1) / k

        # Robot-obstacle: the first contact along each robot's own path.
        contact = np.full(n, np.inf)
        for i in range(n):
            if not moving[i]:
                continue
            d = self.distance(self._position(i, fractions))
            bad = np.nonzero(d < self.radii[i])[0]
            if len(bad):
                s = bad[0]
                lo = fractions[s - 1] if s > 0 else 0.0
                contact[i] = self._bisect(
                    lambda g, i=i: self.distance(self._position(i, [g]))[0] >= self.radii[i], lo, fractions[s])
        stop = np.minimum(contact, 1.0)

        def at(i, g):
            return self._position(i, [min(g, stop[i])])[0]

        # Robot-robot: walk the substeps; stop both members of an overlapping pair where contact begins.
        blocked_pairs = set()
        pairs = [(a, b) for a in range(n) for b in range(a + 1, n)
                 if np.linalg.norm(p0[a] - p0[b]) < self.radii[a] + self.radii[b] + reach[a] + reach[b] + 1e-9]
        if pairs:
            f_prev = 0.0
            for f in fractions:
                for _ in range(4 * n * n):
                    pos = np.array([at(i, f) for i in range(n)])
                    hit = next(((a, b) for a, b in pairs
                                if np.linalg.norm(pos[a] - pos[b]) < self.radii[a] + self.radii[b]), None)
                    if hit is None:
                        break
                    a, b = hit

                    def apart(g, a=a, b=b):
                        return np.linalg.norm(at(a, g) - at(b, g)) >= self.radii[a] + self.radii[b]

                    g = self._bisect(apart, f_prev, f)
                    stop[a] = min(stop[a], g)
                    stop[b] = min(stop[b], g)
                    blocked_pairs.add((a, b))
                else:  # no consistent contact point found: everyone stays where the last substep was safe
                    stop = np.minimum(stop, f_prev)
                f_prev = f

        blocked_obstacle = np.isfinite(contact) & (stop >= contact)
        new = proposed.copy()
        new[:, :2] = np.array([at(i, 1.0) for i in range(n)]).reshape(n, 2)
        displacement = stop * reach
        self.poses = new

        # Independent monitor along the executed motion.
        pos = np.stack([self._position(i, np.minimum(fractions, stop[i])) for i in range(n)], axis=1)
        flat = pos.reshape(-1, 2)
        clear = self.monitor.distance(flat).reshape(k, n) - self.radii[None, :]
        out = StepOutcome(poses=new.copy(), displacement=displacement, blocked_obstacle=blocked_obstacle,
                          blocked_pairs=sorted(blocked_pairs), min_clearance=clear.min(axis=0))
        for a in range(n):
            for b in range(a + 1, n):
                diff = pos[:, a] - pos[:, b]
                out.min_separation = min(out.min_separation, float(np.sqrt((diff ** 2).sum(axis=1)).min()))
                out.min_separation_inf = min(out.min_separation_inf, float(np.abs(diff).max(axis=1).min()))

        # Contact events: a new one only after the robot (pair) was free again.
        end_clear = self.distance(new[:, :2]) - self.radii
        for i in range(n):
            if blocked_obstacle[i]:
                if not self.in_contact_obstacle[i]:
                    out.obstacle_events.append(i)
                self.in_contact_obstacle[i] = True
            elif end_clear[i] > self.contact_release:
                self.in_contact_obstacle[i] = False
        for a in range(n):
            for b in range(a + 1, n):
                if (a, b) in blocked_pairs:
                    if not self.in_contact_pair[a, b]:
                        out.pair_events.append((a, b))
                    self.in_contact_pair[a, b] = True
                elif np.linalg.norm(new[a, :2] - new[b, :2]) - self.radii[a] - self.radii[b] > self.contact_release:
                    self.in_contact_pair[a, b] = False
        return out

    @staticmethod
    def _bisect(ok, lo: float, hi: float) -> float:
        """Largest fraction in ``[lo, hi)`` found by bisection with ``ok(lo)`` true and ``ok(hi)`` false."""
        for _ in range(_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            if ok(mid):
                lo = mid
            else:
                hi = mid
        return lo

    def snapshot_monitor(self) -> tuple[np.ndarray, float, float]:
        """Monitor values at the current poses: per-robot clearance, Euclidean and inf-norm separation."""
        clear = self.monitor.distance(self.poses[:, :2]) - self.radii
        sep, sep_inf = math.inf, math.inf
        n = len(self.ids)
        for a in range(n):
            for b in range(a + 1, n):
                diff = self.poses[a, :2] - self.poses[b, :2]
                sep = min(sep, float(np.hypot(*diff)))
                sep_inf = min(sep_inf, float(np.abs(diff).max()))
        return clear, sep, sep_inf


# --------------------------------------------------------------------------------------------- episode
def prepare_episode_dir(path, overwrite: bool = False) -> Path:
    """Create the episode folder. A non-empty folder is refused unless ``overwrite``, which removes what an
    earlier episode wrote there (``episode.json`` first, so the folder never looks complete meanwhile)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a folder", path)
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            raise InputError("episode folder exists and is not empty (give a new folder or --overwrite)", path)
        for name in ("episode.json", "trajectory.csv", "events.jsonl", "final_map.yaml", "final_map.pgm",
                     "episode.png"):
            (path / name).unlink(missing_ok=True)
        shutil.rmtree(path / "rounds", ignore_errors=True)
        shutil.rmtree(path / "decisions", ignore_errors=True)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the episode folder: {exc.strerror or exc}", path) from None
    return path


def _json_float(x: float):
    """JSON has no infinity: unbounded values are written as null."""
    return None if x is None or not math.isfinite(x) else float(x)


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
                name: str | None = None) -> dict:
    """Run one closed-loop exploration episode and write its folder; returns the ``episode.json`` content.

    ``world``: the true map (unknown cells count as obstacles); ``team``: a ``team.Team``; ``planner``: a
    planner object (see the module docstring) or a name in ``planners.PLANNERS``; ``episode_dir``: the folder
    to write (``prepare_episode_dir`` checks that it is new or empty). ``starts``: ``{id: (3,) pose}``
    (default: the team's); they are validated (``InputError`` naming ``starts_path`` or the team file).
    Ends when the planner says done
    ("complete"), at ``max_time`` simulated seconds ("max_time") or when for ``stall_limit`` seconds no robot
    got ``STALL_MOVE_M`` away from where it was and the merged map did not grow ("stalled").
    ``disturbance``: ``uniform`` (within the bound) or ``extreme`` (every component at its bound, random sign).
    ``progress(status)`` is called after every step with ``{"t", "step", "round", "explored_fraction"}``
    (and ``"status"``, the planner's info string of that step, when it gives one). ``name``: the arena's
    name in episode.json (default: ``names.arena_name`` of ``world_path``).
    ``max_wall``: wall-clock seconds at most ("wall_budget"); ``stop``: a ``StopRequest`` (``stop_on_signals``)
    that ends the episode at the next step ("interrupted"). Either way the folder is written as usual, with
    ``"partial": true`` and the metrics up to that moment. A planner with a ``deadline`` attribute gets the
    ``time.monotonic()`` by which it should return (None: no limit), set before each call and moved to now
    when ``stop`` is set.
    """
    wall0 = time.perf_counter()
    wall_deadline = None if max_wall is None else time.monotonic() + max_wall
    episode_dir = Path(episode_dir)
    if isinstance(planner, str):
        planner_name = planner_name or planner
        planner = get_planner(planner)
    planner_name = planner_name or getattr(planner, "name", type(planner).__name__)
    if not (max_time > 0 and math.isfinite(max_time)):
        raise InputError(f"max_time must be a positive number of seconds, got {max_time!r}")
    if max_wall is not None and not (max_wall > 0 and math.isfinite(max_wall)):
        raise InputError(f"max_wall must be a positive number of seconds, got {max_wall!r}")
    poses0 = {i: np.asarray(p, dtype=float).copy() for i, p in (starts or team.start_poses()).items()}
    validate_starts(world, team, poses0, starts_path if starts_path is not None else team.path)
    episode_dir.mkdir(parents=True, exist_ok=True)

    seeds = np.random.SeedSequence(int(seed)).spawn(3)
    dynamics_rng, sensing_rng, planner_rng = (np.random.default_rng(s) for s in seeds)
    sim = Simulator(world, team, poses0, dynamics_rng, sensing_rng, disturbance=disturbance)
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
            "planner_params": _jsonable(getattr(planner, "params", {})),
            "seed": int(seed),
            "max_time_s": float(max_time),
            "stall_limit_s": float(stall_limit),
            "max_wall_s": None if max_wall is None else float(max_wall),
            "disturbance": disturbance,
            "sampling_time_s": sim.tau,
        },
        "versions": versions(),
        "metrics": loop.metrics(),
        "timing": {"wall_s": None, "planning_wall_s": round(loop.planning_wall, 6)},
        "files": {"trajectory": "trajectory.csv", "events": "events.jsonl", "final_map": "final_map.yaml",
                  "picture": "episode.png",
                  "decisions": "decisions/" if (episode_dir / "decisions").is_dir() else None,
                  "rounds": "rounds/" if (episode_dir / "rounds").is_dir() else None},
    }
    _write_episode(episode_dir, episode, loop.rec, world, loop.merged, sim)
    episode["timing"]["wall_s"] = round(time.perf_counter() - wall0, 6)
    from .fileio import write_json

    write_json(episode_dir / "episode.json", episode)  # last: the folder is complete once this exists
    return episode


class _ClosedLoop:
    """The sampling loop of one episode (module docstring, "The step" and the metrics): at each instant check
    the limits, ask the planner, saturate and apply its inputs, sense; tally the safety monitor, collisions,
    path lengths and coverage on the way. ``run`` ends with ``termination`` set."""

    def __init__(self, sim: Simulator, planner, max_time: float, stall_limit: float, wall_deadline, stop,
                 progress):
        from .metrics import ExploreBenchTracker

        world, tau, n = sim.world, sim.tau, len(sim.ids)
        self.sim, self.planner, self.wall_deadline, self.stop, self.progress = (
            sim, planner, wall_deadline, stop, progress)
        self.max_steps = int(math.ceil(max_time / tau - 1e-9))
        self.stall_steps = int(math.ceil(stall_limit / tau - 1e-9))
        self.coverage_every = max(1, int(round(COVERAGE_EVERY_S / tau)))
        self.true_free = np.asarray(world.occ) == FREE
        self.n_true_free = int(self.true_free.sum())
        self.reachable = _reachable_free(world, sim.poses, float(sim.radii.min()))
        self.n_reachable = int(self.reachable.sum())
        self.bench = ExploreBenchTracker(self.reachable)
        self.rec = _Recorder(sim.ids, tau)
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
            known = int(np.count_nonzero(np.asarray(self.merged.occ) != UNKNOWN))
            self.explored = int(np.count_nonzero(self.true_free & (np.asarray(self.merged.occ) == FREE)))
            self.fraction = self.explored / self.n_true_free if self.n_true_free else 1.0
            if known > known_before or np.any(np.hypot(*(sim.poses[:, :2] - anchor).T) > STALL_MOVE_M):
                last_progress = self.step
                anchor = sim.poses[:, :2].copy()
            known_before = max(known, known_before)
            self.bench.update(t, self.merged.occ)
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
        t_plan = time.perf_counter()
        inputs, done, info = planner.act(self.step, self.merged, [p.copy() for p in self.sim.poses])
        dt_plan = time.perf_counter() - t_plan
        self.planning_wall += dt_plan
        info = info or {}
        self.rec.planner_info(self.step, t, info, dt_plan)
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
        self._tally(sim.step(inputs), t)
        sim.sense()
        self.merged = sim.merged_map()
        self.step += 1
        if self.progress is not None:
            explored = np.count_nonzero(self.true_free & (np.asarray(self.merged.occ) == FREE))
            self.progress({"t": self.step * sim.tau, "step": self.step, "round": rec.current_round,
                           "explored_fraction": explored / max(1, self.n_true_free), "status": info.get("status")})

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
            "min_clearance_m": _json_float(float(self.min_clear.min())),
            "min_clearance_per_robot_m": {i: _json_float(float(c)) for i, c in zip(sim.ids, self.min_clear)},
            "min_separation_m": _json_float(self.min_sep),
            "min_separation_inf_m": _json_float(self.min_sep_inf),
            "path_length_m": {i: round(float(d), 6) for i, d in zip(sim.ids, self.path_length)},
            "rounds": len(rec.rounds),
            "synthesis_s": [round(r["synthesis_s"], 6) for r in rec.rounds.values()],
            "planning_s": [round(r["planning_s"], 6) for r in rec.rounds.values()],
            "termination": self.termination,
            **self.termination_detail,
        }
        metrics.update(self.bench.result(sim.own_maps, sim.ids, metrics["path_length_m"]))
        return metrics


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def _reachable_free(world: OccupancyMap, poses: np.ndarray, radius: float) -> np.ndarray:
    """True free cells reachable by the footprint from the starts: the union of the box footprints (half-width
    ``radius``) of every centre cell whose footprint lies on true free cells and that is 8-connected through
    such cells to a start (``windows.footprint_cells``). A room behind a gap narrower than the footprint is
    not reachable, even when a scan sees into it."""
    from scipy import ndimage

    from .windows import footprint_cells, footprint_halfwidth

    occ = np.asarray(world.occ)
    free = occ == FREE
    centres = footprint_cells(occ, world.resolution, radius)
    rows, cols = world.cell_of(poses[:, 0], poses[:, 1])
    inside = world.in_bounds(rows, cols)
    for r, c, ok in zip(rows, cols, inside):
        if ok and free[r, c]:
            centres[r, c] = True
    labels, _ = ndimage.label(centres, structure=np.ones((3, 3), dtype=int))
    keep = {int(labels[r, c]) for r, c, ok in zip(rows, cols, inside) if ok and labels[r, c] > 0}
    if not keep:
        return np.zeros_like(free)
    h = footprint_halfwidth(radius, world.resolution)
    touched = ndimage.maximum_filter(np.isin(labels, sorted(keep)), size=2 * h + 1, mode="constant", cval=0)
    return touched & free


class _Recorder:
    """Collects what the episode writes: trajectory rows, events, rounds, coverage, targets."""

    def __init__(self, ids, tau):
        self.ids = ids
        self.tau = tau
        self.rows: list[tuple] = []
        self.events: list[dict] = []
        self.rounds: dict = {}
        self.current_round = None
        self.coverage: list = []
        self.targets: dict = {}
        self.collisions: list = []
        self.trails = [[] for _ in ids]

    def event(self, step, t, payload: dict) -> None:
        self.events.append({"t": round(float(t), 9), "step": int(step), **payload})

    def trajectory(self, t, poses, inputs, robots) -> None:
        for i, (rid, robot) in enumerate(zip(self.ids, robots)):
            u = np.asarray(inputs[i], dtype=float)
            if robot.model.input_names == ("v", "omega"):  # unicycle models (exact arc or Euler)
                v, omega = float(u[0]), float(u[1])
            else:  # omni: speed of the commanded velocity, no turn rate (documented in the episode format)
                v, omega = float(np.hypot(*u[:2])), 0.0
            self.rows.append((t, rid, *poses[i], v, omega))
            self.trails[i].append(poses[i, :2].copy())

    def planner_info(self, step, t, info: dict, wall: float) -> None:
        rnd = info.get("round")
        if rnd is not None:
            rnd = int(rnd)
            if rnd not in self.rounds:
                self.rounds[rnd] = {"planning_s": 0.0, "synthesis_s": 0.0, "reported_synthesis": False}
                self.event(step, t, {"type": "round", "round": rnd})
            self.current_round = rnd
            entry = self.rounds[rnd]
            entry["planning_s"] += float(info.get("planning_s", wall))
            if "synthesis_s" in info:
                entry["reported_synthesis"] = True
                entry["synthesis_s"] += float(info["synthesis_s"])
            elif not entry["reported_synthesis"]:
                entry["synthesis_s"] = entry["planning_s"]
        targets = info.get("targets")
        if targets is not None:
            clean = {str(k): [round(float(v), 6) for v in box] for k, box in targets.items()}
            if clean != self.targets:
                self.event(step, t, {"type": "targets", "targets": clean})
            self.targets = clean
        for ev in info.get("events", ()) or ():
            payload = {"type": "planner", **_jsonable(ev)}
            self.event(step, t, payload)


def _write_episode(episode_dir: Path, episode: dict, rec: _Recorder, world, merged, sim) -> None:
    from .fileio import write_bytes, write_text
    from .maps import save_ros_map

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["t", "robot", "x", "y", "theta", "v", "omega"])
    for t, rid, x, y, th, v, om in rec.rows:
        writer.writerow([f"{t:.6f}", rid, f"{x:.6f}", f"{y:.6f}", f"{th:.6f}", f"{v:.6f}", f"{om:.6f}"])
    write_text(episode_dir / "trajectory.csv", buf.getvalue())
    write_text(episode_dir / "events.jsonl", "".join(json.dumps(e, sort_keys=False) + "\n" for e in rec.events))
    save_ros_map(merged, episode_dir / "final_map.yaml")
    import cv2

    image = render_episode(world, merged, [np.array(tr) for tr in rec.trails], sim.radii, rec.targets,
                           rec.collisions, sim.ids)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("cv2 could not encode episode.png")
    write_bytes(episode_dir / "episode.png", png.tobytes())


# ------------------------------------------------------------------------------------------------ picture
ROBOT_COLOURS_BGR = [(40, 40, 220), (200, 120, 20), (30, 160, 30), (160, 40, 160), (0, 140, 230),
                     (140, 140, 0), (90, 60, 20), (60, 0, 120)]


def render_episode(world: OccupancyMap, merged: OccupancyMap, trails, radii, targets: dict, collisions, ids,
                   max_side: int = 900) -> np.ndarray:
    """The episode picture, BGR ``uint8``: the true map (obstacles not yet seen light grey), the explored free
    area light blue, what the team knows as occupied black, the merged map's frontier cells, each robot's
    trajectory in its colour from its start (circle) to its footprint at the end, its last target box,
    collisions as crosses; axes in metres, a scale bar and a legend, cropped to the known area plus a
    margin (``pictures``). Without matplotlib: the plain OpenCV picture (``render_episode_cv2``)."""
    from . import pictures

    if not pictures.have_matplotlib():
        return render_episode_cv2(world, merged, trails, radii, targets, collisions, ids, max_side)
    from .targets import frontier_cells

    res, origin = world.resolution, world.origin
    extent = pictures.crop_extent(merged.occ, res, origin)
    fig, ax = pictures.figure(extent, max_side_in=max_side / 110)
    pictures.draw_map(ax, pictures.map_rgb(merged.occ, world.occ), res, origin, extent)
    pictures.draw_frontiers(ax, frontier_cells(np.asarray(merged.occ)), res, origin)
    for i, trail in enumerate(trails):
        colour = pictures.ROBOT_COLOURS[i % len(pictures.ROBOT_COLOURS)]
        trail = np.asarray(trail)
        if len(trail) == 0:
            continue
        ax.plot(trail[:, 0], trail[:, 1], color=colour, lw=1.2, label=f"{ids[i]} trajectory")
        ax.plot(trail[0, 0], trail[0, 1], "o", mfc="none", mec=colour, ms=6, label="_start")
        pictures.draw_robot(ax, trail[-1], float(radii[i]), colour, label=f"{ids[i]} at the end")
        box = targets.get(ids[i]) if targets else None
        if box is not None and len(box) == 4:
            pictures.draw_box(ax, box, colour, label=f"{ids[i]} last target", ls="--")
    for xy, kind in collisions:
        ax.plot(xy[0], xy[1], "x", color="red" if kind == "obstacle" else "magenta", ms=8, mew=2,
                label=f"collision ({kind})")
    pictures.legend(ax)
    return pictures.to_bgr(fig)


def render_episode_cv2(world: OccupancyMap, merged: OccupancyMap, trails, radii, targets: dict, collisions, ids,
                       max_side: int = 900) -> np.ndarray:
    """The episode picture without matplotlib, BGR ``uint8`` (top row = highest y), cropped to the known area
    plus a margin: the true map in greys (occupied dark, free light, unknown mid), explored free area tinted
    blue, each robot's trajectory in its colour with a disc at its final pose, the last targets as boxes,
    collisions as red (obstacle) or magenta (robot) crosses. No axes (the matplotlib picture has them)."""
    import cv2

    rows, cols = world.shape
    scale = max(1, min(12, max_side // max(rows, cols)))
    occ = np.asarray(world.occ)
    known = np.asarray(merged.occ)
    img = np.empty((rows, cols, 3), dtype=np.uint8)
    img[occ == FREE] = (235, 235, 235)
    img[occ == OCCUPIED] = (60, 60, 60)
    img[occ == UNKNOWN] = (150, 150, 150)
    tint = (known == FREE) & (occ == FREE)
    img[tint] = (250, 215, 170)
    img[(known == OCCUPIED) & (occ != FREE)] = (25, 25, 25)
    img = cv2.resize(img[::-1], (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)
    ox, oy = world.origin
    res = world.resolution

    def px(xy):
        x = (xy[..., 0] - ox) / res * scale
        y = (rows - (xy[..., 1] - oy) / res) * scale
        return np.stack([x, y], axis=-1)

    for i, trail in enumerate(trails):
        colour = ROBOT_COLOURS_BGR[i % len(ROBOT_COLOURS_BGR)]
        if len(trail) == 0:
            continue
        pts = np.round(px(trail)).astype(np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, colour, max(1, scale // 4), cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[0]), max(2, scale // 2), colour, -1, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[-1]), max(2, int(round(radii[i] / res * scale))), colour,
                   max(1, scale // 4), cv2.LINE_AA)
        box = targets.get(ids[i]) if targets else None
        if box is not None and len(box) == 4:
            corners = px(np.array([[box[0], box[3]], [box[1], box[2]]]))
            a, b = np.round(corners).astype(int)
            cv2.rectangle(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), colour, max(1, scale // 4))
        label_at = tuple(int(v) for v in pts[-1] + np.array([4, -4]))
        cv2.putText(img, ids[i], label_at, cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
    for xy, kind in collisions:
        c = tuple(int(v) for v in np.round(px(np.asarray(xy))))
        colour = (0, 0, 255) if kind == "obstacle" else (255, 0, 255)
        cv2.drawMarker(img, c, colour, cv2.MARKER_TILTED_CROSS, max(6, scale * 2), 2)
    from .pictures import crop_extent

    x0, x1, y0, y1 = crop_extent(merged.occ, res, world.origin)
    c0, c1 = int(round((x0 - ox) / res)) * scale, int(round((x1 - ox) / res)) * scale
    r0, r1 = int(round(rows - (y1 - oy) / res)) * scale, int(round(rows - (y0 - oy) / res)) * scale
    return np.ascontiguousarray(img[max(0, r0):r1, max(0, c0):c1])
