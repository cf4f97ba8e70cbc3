"""The world of an episode: the robots on the true map, with their true dynamics and contacts (paper IV).

All robots share one sampling time ``tau``. Robots move with their true continuous-time dynamics
(``robots.models.Model.motion``): the input is held for the period, a unicycle drives the exact arc
(whatever model its controller was synthesized with: ``unicycle_euler`` is only the paper's approximation of
the same robot), an omni robot the straight segment, and the disturbance ``w_k`` (uniform in
``[-disturbance, disturbance]``, or at its bound with ``extreme``) grows linearly over the period,
``(s / tau) w_k`` at time ``s``, so the pose at the next sample is the flow's end point plus ``w_k``
(headings wrapped to [-pi, pi)). The disturbance models the error of driving, so a robot given the zero input
(at rest) stays exactly where it is (the composition's "park" goal relies on this). Contacts are checked along
the true path (the arc, not its chord), at ``substeps`` points (more when a step is longer than half a map
cell). A robot whose footprint (disc of its radius) would overlap a true obstacle (occupied or unknown cell of
the true map, or outside it) or another robot's footprint (centre distance < r_i + r_j) stops where the contact
begins (bisection, to 1e-4 of the step); its heading still turns (a disc's footprint does not depend on it).
Contacts are counted once per contact event: a new event starts only after the robot (the pair) was free
again, i.e. its footprint edge got more than ``contact_release`` metres away. Robot-obstacle and robot-robot
events are counted separately (Fig. 2). Every robot knows its pose only up to its ``localization`` bound: the
localizer (``localization``) gives it an estimate at every sampling instant, and its scans (``sensing``), taken
from the true pose, are registered into its own map M_i at the estimate. Dynamics, contacts and the monitor use
the true poses; the planner sees the estimates and the merge of the robots' maps
(``maps.merge.merge_certified``: a free mark is a certificate and wins).

People (``people``, a ``sim.people.Crowd``; issue 24) walk the true map and are not stopped by robots. Along
the same substeps (counted with the longest walk of the period added, so robot and person move at most half a
cell relative to each other between substeps) a moving robot whose footprint would meet a person's disc stops
where the contact begins (bisection), as for robot-robot contacts; a resting robot cannot move away and the
person walks through it. Robot-person contact events are counted per (robot, person) pair, released as the
others; an event is *robot-caused* when the robot was driving when it began (a nonzero input, not yet
stopped). The lidar's beams end at people (``sensing.scan``), and every beam that does makes a detection
(``interface.Detection``): the person's offset from the true pose placed from the estimate, plus the
tracker's error within ``sensor.people_noise`` (``detection_rng``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..maps.merge import merge_certified
from ..maps.occupancy import UNKNOWN, OccupancyMap
from ..maps.raster import distance_to_obstacles
from .interface import Detection, detection_error_bound
from .localization import LOCALIZATION_MODES, Localizer
from .monitor import SafetyMonitor
from .sensing import scan, solid_cells

DISTURBANCE_MODES = ("uniform", "extreme")
CONTACT_RELEASE_M = 0.05    # a contact ends when the footprints are this far apart again (beyond the
                            # random walk a resting robot makes under its disturbance)
_BISECT_STEPS = 14          # 2**-14 of a step: a stopped robot is within ~15 micrometres of the contact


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
    person_events: list = field(default_factory=list)    # [(i, j, caused)]: new robot-person contact events
    min_person_clearance: float = math.inf              # footprint edge to a person's disc edge, m (0 at contact)
    min_clearance: np.ndarray | None = None             # (N,) footprint clearance along the motion, m
    min_separation: float = math.inf                    # Euclidean centre distance, m
    min_separation_inf: float = math.inf                # infinity-norm centre distance, m


class Simulator:
    """The team on the true map: poses, true dynamics with disturbance, contacts, lidar and own maps.

    ``poses`` is ``(N, 3)`` (x, y, theta) in team order, the true poses; ``estimates`` the localizer's
    ``(N, 3)`` estimates of them at the last ``sense()`` (``localization`` mode, drawn from
    ``localization_rng``; needed only when some robot's bound is non-zero); ``own_maps[i]`` is robot i's map
    M_i (int8, the true map's grid, starting all unknown). Call ``sense()`` at every sampling instant (the
    first before any step), ``step(inputs)`` to advance one sampling period.
    """

    def __init__(self, world: OccupancyMap, team, starts: dict | None, dynamics_rng, sensing_rng,
                 substeps: int = 10, contact_release: float = CONTACT_RELEASE_M, disturbance: str = "uniform",
                 localization_rng=None, localization: str = "uniform", people=None, detection_rng=None):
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
        self.obstacle = solid_cells(world.occ)
        self.monitor = SafetyMonitor(world)
        self.own_maps = [np.full(world.shape, UNKNOWN, dtype=np.int8) for _ in self.ids]
        self.dynamics_rng = dynamics_rng
        if disturbance not in DISTURBANCE_MODES:
            raise InputError(f"disturbance must be one of {DISTURBANCE_MODES}, got {disturbance!r}")
        self.extreme = disturbance == "extreme"
        if localization not in LOCALIZATION_MODES:
            raise InputError(f"localization must be one of {LOCALIZATION_MODES}, got {localization!r}")
        bounds = np.array([r.localization for r in self.robots], dtype=float).reshape(-1, 3)
        if localization_rng is None and np.any(bounds > 0):
            raise ValueError("a team with a localization error needs a localization_rng")
        rates = np.array([np.inf * np.ones(3) if r.localization_rate is None else r.localization_rate
                          for r in self.robots], dtype=float).reshape(-1, 3)
        self.localizer = Localizer(bounds, localization, localization_rng, self.tau, rates)
        self.estimates = self.poses.copy()
        self.step_u = None  # the inputs of the last period (None before the first step)
        self.sensing_rng = sensing_rng
        self.substeps = int(substeps)
        self.contact_release = float(contact_release)
        n = len(self.ids)
        self.in_contact_obstacle = np.zeros(n, dtype=bool)
        self.in_contact_pair = np.zeros((n, n), dtype=bool)
        self.lower = [np.array([ax.min() for ax in r.input_axes]) for r in self.robots]
        self.upper = [np.array([ax.max() for ax in r.input_axes]) for r in self.robots]
        self.people = people if people is not None and len(people.people) else None
        self.detection_rng = detection_rng
        self.in_contact_person = np.zeros((n, 0 if self.people is None else len(self.people.people)), dtype=bool)
        self.detections: list[Detection] = []
        self.t = 0.0

    # --------------------------------------------------------------------------- sensing and maps
    def sense(self) -> int:
        """The localizer's estimates at this instant (``estimates``), then every robot scans from its true
        pose and registers the scan at its estimate in its own map; returns the number of changed cells."""
        resting = None if self.step_u is None else [not np.any(u != 0.0) for u in self.step_u]
        self.estimates = self.localizer.estimate(self.poses, resting)
        changed = 0
        crowd = self.people
        discs = None if crowd is None else (crowd.positions.copy(), crowd.radii)
        self.detections = []
        for i, robot in enumerate(self.robots):
            result = scan(self.world.occ, self.obstacle, self.own_maps[i], self.world.resolution,
                          self.world.origin, self.poses[i], robot.sensor, self.sensing_rng,
                          estimate=self.estimates[i], localization=robot.localization, people=discs)
            changed += result.changed
            if crowd is not None:
                self.detections.extend(self._detect(i, np.unique(result.person[result.person >= 0])))
        return changed

    def _detect(self, i: int, seen) -> list[Detection]:
        """Robot i's detections of the people ``seen`` (indices) at this instant, as its tracker reports
        them: the person's offset from the true pose, placed from the *estimate* (rotated by the heading
        error), plus a uniform error within ``sensor.people_noise`` per component (``detection_rng``);
        ``error`` is ``interface.detection_error_bound``."""
        robot, crowd = self.robots[i], self.people
        noise = float(robot.sensor.people_noise)
        true, est = self.poses[i], self.estimates[i]
        d = est[2] - true[2]
        rot = np.array([[math.cos(d), -math.sin(d)], [math.sin(d), math.cos(d)]])
        out = []
        for j in seen:
            v = crowd.positions[j] - true[:2]
            reported = est[:2] + rot @ v
            if noise > 0.0:
                reported = reported + self.detection_rng.uniform(-noise, noise, size=2)
            bound = detection_error_bound(noise, robot.localization, float(np.hypot(*(reported - est[:2]))))
            out.append(Detection(crowd.ids[j], float(reported[0]), float(reported[1]), round(self.t, 9), bound,
                                 self.ids[i], float(crowd.radii[j])))
        return out

    def merged_map(self) -> OccupancyMap:
        """The team's merge of the robots' own maps: free wins (``maps.merge.merge_certified``)."""
        w = self.world
        return merge_certified([OccupancyMap(m, w.resolution, w.origin) for m in self.own_maps])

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
        (``robots.models.Model``); the zero input keeps the robot exactly where it is."""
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
        crowd = self.people
        if crowd is not None:
            crowd.advance(self.tau)
        n = len(self.ids)
        # path length per robot, from a fine polyline of the motion (sets the substep count)
        fine = np.linspace(0.0, 1.0, 33)
        tracks = [self._position(i, fine) for i in range(n)]
        reach = np.array([float(np.sqrt((np.diff(t, axis=0) ** 2).sum(axis=1)).sum()) for t in tracks])
        moving = np.array([float(np.abs(t - t[0]).max()) > 0.0 for t in tracks], dtype=bool)
        longest = float(reach.max()) if n else 0.0
        walk = 0.0 if crowd is None else crowd.step_length()  # robots and people: relative motion per substep
        k = max(self.substeps, int(math.ceil((longest + walk) / (0.5 * self.world.resolution))))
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

        # Robot-person: a moving robot stops where its footprint would first meet a person's disc.
        people_at = None if crowd is None else crowd.at(fractions)        # (k, P, 2)
        person_stop, blocker = np.full(n, np.inf), np.full(n, -1)
        for i in np.flatnonzero(moving) if crowd is not None else ():
            person_stop[i], blocker[i] = self._person_contact(i, fractions, stop[i], people_at)
        stop = np.minimum(stop, person_stop)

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
        if crowd is not None:
            self._person_events(out, pos, people_at, fractions, stop, np.where(stop >= person_stop, blocker, -1))
        self.t += self.tau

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

    def _person_contact(self, i: int, fractions, stop_i: float, people_at) -> tuple[float, int]:
        """The fraction of the period at which moving robot i's footprint, driven until ``stop_i``, first
        meets a person's disc (bisection between substeps), and that person's index; ``(inf, -1)`` when it
        meets none."""
        crowd = self.people
        reach = self.radii[i] + crowd.radii
        pos = self._position(i, np.minimum(fractions, stop_i))
        gap = np.sqrt(((pos[:, None, :] - people_at) ** 2).sum(axis=2)) - reach[None, :]
        bad = np.nonzero((gap < 0.0).any(axis=1))[0]
        if not len(bad):
            return math.inf, -1
        s = bad[0]

        def apart(g):
            p = self._position(i, [min(g, stop_i)])[0]
            return bool(np.all(np.hypot(*(crowd.at([g])[0] - p).T) >= reach))

        return self._bisect(apart, fractions[s - 1] if s > 0 else 0.0, fractions[s]), int(np.argmin(gap[s]))

    def _person_events(self, out: StepOutcome, pos, people_at, fractions, stop, blocked_by) -> None:
        """Robot-person contacts of the executed motion ``pos`` ``(k, N, 2)`` against the people
        ``people_at`` ``(k, P, 2)``: a contact (robot i stopped by person ``blocked_by[i]``, or a footprint
        overlapping a disc at a substep) starts an event unless the pair is still in contact from before; it
        is robot-caused when the robot was driving at that moment (a nonzero input, not yet stopped: a robot
        stopped by a person was). A pair is released when footprint and disc are ``contact_release`` apart
        again at the end of the period."""
        crowd = self.people
        reach = self.radii[:, None] + crowd.radii[None, :]                              # (N, P)
        gap = np.sqrt(((pos[:, :, None, :] - people_at[:, None, :, :]) ** 2).sum(axis=3)) - reach[None]  # (k, N, P)
        out.min_person_clearance = max(0.0, float(gap.min()))
        end_gap = np.sqrt(((self.poses[:, None, :2] - crowd.positions[None]) ** 2).sum(axis=2)) - reach
        for i in range(len(self.ids)):
            driving = bool(np.any(self.step_u[i] != 0.0))
            for j in range(len(crowd.people)):
                touching = np.nonzero(gap[:, i, j] < 0.0)[0]
                if j == blocked_by[i]:
                    caused = driving
                elif len(touching):
                    began = fractions[touching[0] - 1] if touching[0] > 0 else 0.0
                    caused = driving and stop[i] > began
                else:
                    if end_gap[i, j] > self.contact_release:
                        self.in_contact_person[i, j] = False
                    continue
                if not self.in_contact_person[i, j]:
                    out.person_events.append((i, j, caused))
                self.in_contact_person[i, j] = True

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
