"""Start poses: valid start configurations of a team on a map (paper section III-C, Remark 3.14: runs must
start where the distances hold).

A start configuration is valid (``check_start_set``) when ``sim.starts.validate_starts`` accepts it (every
footprint free, every pair at least d_ij apart in the infinity norm) and every robot can reach every other
robot's start through the map's free cells inflated by its own radius (``FreeSpace``: the cell centres whose
distance to any occupied or unknown cell, or to the outside, exceeds the radius, 4-connected; a start joins
the components of the free centres in its 3 x 3 cell neighbourhood). ``random_start_sets`` draws valid ones
from those cells, in the largest component, with ``numpy.random.default_rng(seed)``, rejecting draws until
they pass the same checks: the sweeps' ``random`` start sets and ``auto_starts`` (``simulate --starts
auto``). Deterministic for a seed.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..maps.occupancy import OccupancyMap
from ..maps.raster import distance_to_obstacles
from .sensing import solid_cells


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
    obstacle = solid_cells(world.occ)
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


AUTO = "auto"
RANDOM_START_TRIES = 2000


def auto_starts(world: OccupancyMap, team, seed: int, path=None) -> dict:
    """``{id: array([x, y, theta])}``: one random valid start configuration for ``team`` on ``world`` (module
    docstring), positions on cell centres, headings uniform in [-pi, pi). ``InputError`` (naming ``path``)
    when the free space has no room for the team at its distances."""
    (poses,) = random_start_sets(world, team, 1, seed, path=path, key="starts")
    return {rid: np.asarray(p, dtype=float) for rid, p in poses.items()}


# ------------------------------------------------------------------------------------ start set checks
class FreeSpace:
    """The map's free cells inflated by a robot radius, as 4-connected components of cell centres.

    A cell centre is free for radius r when its distance to every occupied or unknown cell (closed squares)
    and to the outside of the grid exceeds r (``maps.raster.distance_to_obstacles``, the simulator's own
    collision geometry). ``labels(r)`` is an ``int32`` ``(rows, cols)`` array, 0 where not free, computed once
    per radius.
    """

    def __init__(self, world):
        self.world = world
        self._labels: dict = {}

    def labels(self, radius: float):
        radius = float(radius)
        if radius not in self._labels:
            w = self.world
            xs, ys = w.cell_centers()
            pts = np.stack([np.ravel(xs), np.ravel(ys)], axis=1)
            d = distance_to_obstacles(solid_cells(w.occ), w.resolution, w.origin, pts,
                                      window=radius + 2 * w.resolution).reshape(w.shape)
            labels, _ = ndimage.label(d > radius)
            self._labels[radius] = labels.astype(np.int32)
        return self._labels[radius]

    def components_near(self, radius: float, x: float, y: float) -> set:
        """Labels of the free components among the 3 x 3 cells around the point (x, y)."""
        labels = self.labels(radius)
        r, c = self.world.cell_of(x, y)
        rows, cols = labels.shape
        r, c = int(r), int(c)
        window = labels[max(0, r - 1):min(rows, r + 2), max(0, c - 1):min(cols, c + 2)]
        return {int(v) for v in window.ravel() if v > 0}


def check_start_set(world, team, poses: dict, space: FreeSpace | None = None):
    """``None`` when the start poses are valid on ``world``, else ``(where, message)``: ``where`` is a robot
    id, a pair ``Ri-Rj`` or ``""``. Valid: ``sim.starts.validate_starts`` accepts them (footprints free, pairs
    at least d_ij apart in the infinity norm) and every robot reaches every other robot's start through the
    free space inflated by its own radius (``FreeSpace``)."""

    arrays = {rid: np.asarray(p, dtype=float) for rid, p in poses.items()}
    try:
        validate_starts(world, team, arrays, None)
    except InputError as exc:
        message = str(exc)
        if exc.key and message.startswith(f"{exc.key}: "):
            message = message[len(exc.key) + 2:]
        if exc.path:  # about the team file itself (e.g. mixed sampling times): name it
            message = f"{exc.path}: {message}"
        return (exc.key or "", message)
    space = space or FreeSpace(world)
    for a in team.robots:
        radius = a.radius
        home = space.components_near(radius, *arrays[a.id][:2])
        if not home:
            return (a.id, f"start ({arrays[a.id][0]:g}, {arrays[a.id][1]:g}) has no free room to move: no cell "
                          f"centre next to it is farther than the radius {radius:g} m from every obstacle")
        for b in team.robots:
            if b.id != a.id and not home & space.components_near(radius, *arrays[b.id][:2]):
                return (f"{a.id}", f"{a.id} cannot reach the start of {b.id} ({arrays[b.id][0]:g}, "
                                   f"{arrays[b.id][1]:g}) through the map's free space inflated by its radius "
                                   f"{radius:g} m: the starts are not mutually reachable")
    return None


def random_start_sets(world, team, n: int, seed: int, *, space: FreeSpace | None = None, path=None,
                      key="random") -> list[dict]:
    """``n`` random start configurations ``{id: (x, y, theta)}`` that pass ``check_start_set``.

    Each robot is placed on a cell centre drawn uniformly from the largest component of the free space
    inflated by its radius, its heading uniformly in [-pi, pi) (rounded to 1e-3 rad); a draw that fails the
    checks is redrawn, up to ``RANDOM_START_TRIES`` times per configuration (``InputError`` naming
    ``path`` and ``key`` when that is not enough). Deterministic for a given seed.
    """
    space = space or FreeSpace(world)
    rng = np.random.default_rng(int(seed))
    candidates = {}
    for entry in team.robots:
        labels = space.labels(entry.radius)
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        if sizes.max() == 0:
            raise InputError(f"the map has no free room for robot {entry.id} (radius {entry.radius:g} m)",
                             path, f"{key}.random")
        candidates[entry.id] = np.flatnonzero(labels.ravel() == int(sizes.argmax()))
    cols = world.shape[1]
    out = []
    for _ in range(int(n)):
        for _attempt in range(RANDOM_START_TRIES):
            poses = {}
            for entry in team.robots:
                cell = int(rng.choice(candidates[entry.id]))
                x, y = world.cell_center(cell // cols, cell % cols)
                theta = round(float(rng.uniform(-math.pi, math.pi)), 3)
                poses[entry.id] = (round(float(x), 6), round(float(y), 6), max(-math.pi, theta))
            if check_start_set(world, team, poses, space) is None:
                out.append(poses)
                break
        else:
            raise InputError(f"could not draw a valid start configuration in {RANDOM_START_TRIES} tries (the "
                             f"free space is too small for the team at its prescribed distances)", path,
                             f"{key}.random")
    return out
