"""People in the building: the people file and the people's motion on the true map (issue 24; the paper
names dynamic environments as future work, section V).

The people file (``--people PEOPLE.yaml``) is a mapping ``people:`` with a list of people, each
``{id, radius (m, default 0.25), speed (m/s), path: [[x, y], ...], pause_s (s, default 0)}`` (a looped
waypoint path walked at ``speed``, pausing ``pause_s`` at every waypoint) or ``{id, radius, speed,
region: [x0, x1, y0, y1], pause_s}`` (a wanderer: it walks at ``speed`` to random waypoints in the region,
drawn from the episode seed). Unknown keys are refused; a path segment (the closing one included) along
which the person's disc would meet a true obstacle (an occupied or unknown cell of the true map, or the
outside of the grid) is refused, naming the person and the segment (``check_people``).

Motion (``Crowd``): piecewise linear at exactly ``speed`` between waypoints, standing still during pauses,
so a person never exceeds its speed. People move on the true map and are not stopped by robots (a robot
cannot push a person aside; the world counts the contact, ``sim.world``). A wanderer starts at a random
place of its region where its disc is clear of the true obstacles and of the robots' start footprints;
each next waypoint is a random place of the region whose straight segment from where it stands is clear
for its disc (redrawn up to ``WANDER_TRIES`` times, else it stands for one sampling period and tries
again). Segments are checked at points ``res / 2`` apart with the distance to the true obstacles at least
``radius + res / 4`` (the distance is 1-Lipschitz, so the whole segment keeps ``radius``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import check_box, check_keys, check_mapping, check_str, check_vector, number_at
from ..errors import InputError
from ..fileio import read_yaml
from ..maps.occupancy import OccupancyMap
from ..maps.raster import distance_to_obstacles
from .sensing import solid_cells

PERSON_KEYS = ("id", "radius", "speed", "path", "pause_s", "region")
DEFAULT_RADIUS_M = 0.25
MAX_SPEED_MPS = 10.0        # a sanity bound: beyond it a value is a typo, not a person
MAX_RADIUS_M = 5.0
MAX_PAUSE_S = 3600.0
MAX_PEOPLE = 1000
WANDER_TRIES = 50           # waypoint draws per attempt before a wanderer stands for a period
START_TRIES = 2000          # draws for a wanderer's start


@dataclass(frozen=True)
class Person:
    """One person of the people file: ``path`` ``(K, 2)`` looped waypoints or ``region``
    ``(x0, x1, y0, y1)`` (exactly one is set), ``radius`` (m) of its disc, ``speed`` (m/s) and ``pause_s``."""

    id: str
    radius: float
    speed: float
    pause_s: float
    path: np.ndarray | None = None
    region: tuple | None = None


def people_from_dict(data, path=None) -> list[Person]:
    """Validate the contents of a people file (module docstring); errors name the file and the key."""
    check_mapping(data, None, path, "a mapping with the key people")
    check_keys(data, ("people",), path)
    items = data.get("people")
    if not isinstance(items, list):
        raise InputError("expected a list of people", path, "people")
    if len(items) > MAX_PEOPLE:
        raise InputError(f"at most {MAX_PEOPLE} people, got {len(items)}", path, "people")
    out, seen = [], set()
    for k, item in enumerate(items):
        where = f"people[{k}]"
        check_mapping(item, where, path)
        check_keys(item, PERSON_KEYS, path, where)
        pid = check_str(item.get("id"), f"{where}.id", path)
        if pid in seen:
            raise InputError(f"duplicate person id {pid!r}", path, f"{where}.id")
        seen.add(pid)
        radius = number_at(item, "radius", path, default=DEFAULT_RADIUS_M, prefix=where + ".", positive=True,
                           maximum=MAX_RADIUS_M)
        speed = number_at(item, "speed", path, prefix=where + ".", nonnegative=True, maximum=MAX_SPEED_MPS)
        pause = number_at(item, "pause_s", path, default=0.0, prefix=where + ".", nonnegative=True,
                          maximum=MAX_PAUSE_S)
        if ("path" in item) == ("region" in item):
            raise InputError("give exactly one of path and region", path, where)
        if "region" in item:
            region = tuple(check_box(item["region"], f"{where}.region", path))
            out.append(Person(pid, radius, speed, pause, region=region))
            continue
        waypoints = _waypoints(item["path"], f"{where}.path", path)
        for j in range(len(waypoints) if len(waypoints) > 1 else 0):
            if np.array_equal(waypoints[j], waypoints[(j + 1) % len(waypoints)]):
                raise InputError(f"waypoints {j} and {(j + 1) % len(waypoints)} are the same point (the path "
                                 f"loops by itself)", path, f"{where}.path")
        out.append(Person(pid, radius, speed, pause, path=waypoints))
    return out


def _waypoints(points, key, path) -> np.ndarray:
    """A path's waypoints ``(K, 2)``: a non-empty list of ``[x, y]``."""
    if not isinstance(points, list) or not points:
        raise InputError("expected a list of [x, y] waypoints", path, key)
    for j, p in enumerate(points):
        if not isinstance(p, list):
            raise InputError(f"expected [x, y], got {p!r}", path, f"{key}[{j}]")
    return np.array([check_vector(p, 2, f"{key}[{j}]", path) for j, p in enumerate(points)], dtype=float)


def load_people(path) -> list[Person]:
    """Read and validate a people file (``people_from_dict``)."""
    return people_from_dict(read_yaml(path), path)


def segments(person: Person) -> list[tuple[np.ndarray, np.ndarray]]:
    """The looped path's segments ``[(a, b)]``, the closing one (last waypoint to the first) included."""
    pts = person.path
    if pts is None or len(pts) < 2:
        return []
    return [(pts[j], pts[(j + 1) % len(pts)]) for j in range(len(pts))]


class Clearance:
    """Disc-clearance tests on the true map: a disc of radius ``r`` at ``p`` is clear when the distance
    from ``p`` to the true obstacles (``maps.raster.distance_to_obstacles``) is at least ``r``."""

    def __init__(self, world: OccupancyMap):
        self.world = world
        self.solid = solid_cells(world.occ)

    def distance(self, points, window: float) -> np.ndarray:
        w = self.world
        return distance_to_obstacles(self.solid, w.resolution, w.origin, points, window=window)

    def segment_clear(self, a, b, radius: float) -> bool:
        """Whether the disc of ``radius`` stays clear all along the segment ``a -> b`` (module docstring)."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        h = 0.5 * self.world.resolution
        n = max(1, int(math.ceil(float(np.hypot(*(b - a))) / h)))
        pts = a + (np.arange(n + 1) / n)[:, None] * (b - a)
        margin = 0.5 * float(np.hypot(*(b - a))) / n
        return bool(np.all(self.distance(pts, radius + margin + 1.0) >= radius + margin))


def check_people(world: OccupancyMap, people, path=None) -> None:
    """Refuse a path segment along which a person's disc meets a true obstacle, and a region with no
    clear place for the disc in it (``InputError`` naming the file, the person and the segment)."""
    clear = Clearance(world)
    for k, person in enumerate(people):
        where = f"people[{k}]"
        if person.path is not None:
            pts = person.path
            if len(pts) == 1 and not clear.segment_clear(pts[0], pts[0], person.radius):
                raise InputError(f"person {person.id}: its disc at {pts[0].tolist()} meets a true obstacle", path,
                                 f"{where}.path")
            for j, (a, b) in enumerate(segments(person)):
                if not clear.segment_clear(a, b, person.radius):
                    raise InputError(f"person {person.id}: segment {j} from {a.tolist()} to {b.tolist()} meets a "
                                     f"true obstacle (disc of radius {person.radius:g} m)", path, f"{where}.path")
        else:
            x0, x1, y0, y1 = person.region
            gx = np.linspace(x0, x1, 41)
            gy = np.linspace(y0, y1, 41)
            pts = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
            if not np.any(clear.distance(pts, person.radius + 1.0) >= person.radius):
                raise InputError(f"person {person.id}: the region has no place where its disc of radius "
                                 f"{person.radius:g} m is clear of the true obstacles", path, f"{where}.region")


# ------------------------------------------------------------------------------------------------ motion
class Crowd:
    """The people's motion on the true map (module docstring), one sampling period at a time.

    ``positions`` ``(P, 2)`` now; ``advance(tau)`` walks everyone one period and keeps its piecewise-linear
    track, so ``at(g)`` gives the positions ``(len(g), P, 2)`` at fractions ``g`` in [0, 1] of that period.
    ``rng``: the people's own ``numpy.random.Generator`` (a child of the episode seed). ``avoid``: ``(N, 3)``
    robot centres and radii ``(x, y, r)`` a wanderer's start keeps clear of."""

    def __init__(self, people, world: OccupancyMap, rng, avoid=None):
        self.people = list(people)
        self.ids = [p.id for p in self.people]
        self.radii = np.array([p.radius for p in self.people], dtype=float)
        self.speeds = np.array([p.speed for p in self.people], dtype=float)
        self.rng = rng
        self.clear = Clearance(world)
        avoid = np.zeros((0, 3)) if avoid is None else np.asarray(avoid, dtype=float).reshape(-1, 3)
        n = len(self.people)
        self.positions = np.zeros((n, 2))
        self.waypoint = np.zeros((n, 2))   # where each is walking to
        self.next_index = np.zeros(n, dtype=int)  # a path's index of that waypoint
        self.pause_left = np.zeros(n)
        for k, p in enumerate(self.people):
            if p.path is not None:
                self.positions[k] = p.path[0]
                self.next_index[k] = 1 % len(p.path)
                self.waypoint[k] = p.path[self.next_index[k]]
            else:
                self.positions[k] = self._start_in_region(p, avoid)
                self.waypoint[k] = self.positions[k]
        self._track = [(np.zeros(1), self.positions[k:k + 1].copy()) for k in range(n)]

    def _random_place(self, person: Person) -> np.ndarray:
        x0, x1, y0, y1 = person.region
        return np.array([self.rng.uniform(x0, x1), self.rng.uniform(y0, y1)])

    def _start_in_region(self, person: Person, avoid) -> np.ndarray:
        for _ in range(START_TRIES):
            p = self._random_place(person)
            if not self.clear.segment_clear(p, p, person.radius):
                continue
            if len(avoid) and np.any(np.hypot(*(avoid[:, :2] - p).T) < avoid[:, 2] + person.radius + 0.05):
                continue
            return p
        raise InputError(f"person {person.id}: no clear start found in its region after {START_TRIES} draws")

    def _next_waypoint(self, k: int) -> bool:
        """Person k's next waypoint after reaching one; False when a wanderer found none this period."""
        p = self.people[k]
        if p.path is not None:
            self.next_index[k] = (self.next_index[k] + 1) % len(p.path)
            self.waypoint[k] = p.path[self.next_index[k]]
            return True
        for _ in range(WANDER_TRIES):
            q = self._random_place(p)
            if self.clear.segment_clear(self.positions[k], q, p.radius):
                self.waypoint[k] = q
                return True
        return False

    def advance(self, tau: float) -> None:
        """Walk everyone for ``tau`` seconds (module docstring); ``at`` then interpolates this period."""
        for k, p in enumerate(self.people):
            times, points = [0.0], [self.positions[k].copy()]
            left = float(tau)
            static = p.speed <= 0.0 or (p.path is not None and len(p.path) == 1)
            while left > 1e-12 and not static:
                if self.pause_left[k] > 0.0:
                    dt = min(self.pause_left[k], left)
                    self.pause_left[k] -= dt
                else:
                    gap = self.waypoint[k] - self.positions[k]
                    dist = float(np.hypot(*gap))
                    if dist <= 1e-12:
                        if not self._next_waypoint(k):
                            break  # a wanderer with no clear waypoint stands for the rest of the period
                        continue
                    need = dist / p.speed
                    if need <= left:
                        dt = need
                        self.positions[k] = self.waypoint[k].copy()
                        self.pause_left[k] = p.pause_s
                    else:
                        dt = left
                        self.positions[k] = self.positions[k] + gap * (dt / need)
                left -= dt
                times.append(tau - left)
                points.append(self.positions[k].copy())
            times.append(float(tau))
            points.append(self.positions[k].copy())
            self._track[k] = (np.array(times) / tau, np.array(points))

    def at(self, fractions) -> np.ndarray:
        """Positions ``(len(g), P, 2)`` at fractions ``g`` of the last ``advance``'s period (its end before
        any)."""
        g = np.atleast_1d(np.asarray(fractions, dtype=float))
        out = np.empty((len(g), len(self.people), 2))
        for k, (times, points) in enumerate(self._track):
            out[:, k, 0] = np.interp(g, times, points[:, 0])
            out[:, k, 1] = np.interp(g, times, points[:, 1])
        return out

    def step_length(self) -> float:
        """The longest distance a person walked in the last period (m)."""
        longest = 0.0
        for _, points in self._track:
            longest = max(longest, float(np.hypot(*np.diff(points, axis=0).T).sum()) if len(points) > 1 else 0.0)
        return longest


def person_source(person: Person) -> dict:
    """The person as the people file states it (what ``episode.json`` records)."""
    out = {"id": person.id, "radius": person.radius, "speed": person.speed, "pause_s": person.pause_s}
    if person.path is not None:
        out["path"] = person.path.tolist()
    else:
        out["region"] = list(person.region)
    return out
