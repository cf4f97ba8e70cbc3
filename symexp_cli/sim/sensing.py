"""2D lidar by ray casting on the true map, and each robot's own map M_i (paper sections II-D, III intro;
DESIGN section 3, "Exploration loop": "Sensing: 2D lidar by ray casting on the true map").

A scan has ``beams`` rays spread evenly over 360 degrees, beam ``k`` at heading ``theta + 2 pi k / beams``
from the robot centre. Each ray walks the grid cell by cell (Amanatides-Woo DDA at the map resolution) and
stops at the first cell of the *true* map that is not free: occupied and unknown cells of the ground truth
both reflect (unknown counts as obstacle), a ray that leaves the grid or runs ``max_range`` metres has no
hit. The true range of a hit is the distance to the boundary of the hit cell, where the ray enters it.

Range noise (``robots.robot.SensorConfig``): the robot file states a *bound* ``noise`` (m) on the error of a hit
range, and how it is drawn (uniform within it, or a Gaussian truncated at it). Noise-free is bound 0.

The map update of robot i's map M_i (``int8``, same grid as the true map, row 0 = lowest y, see the package
docstring) is sound for any range error within the bound and any pose error within the robot's
``localization`` bound (the scan is registered at the robot's pose *estimate*, ``sim.localization``): a cell
becomes free only when a true ray certainly crossed it before its true hit, and the unknown cells a true hit
may lie in become occupied (``update_map`` states both rules and proves the pose-error one). So free marks
are certificates and occupied marks may be false (a free cell in front of a wall, marked by a noisy reading):
a free mark wins over an occupied one and is never changed, in a robot's own map as in the team's merge
(``maps.merge.merge_certified``). With exact ranges and an exact pose no cell is ever both, and the update is
today's bit for bit.

People (issue 24): a beam that meets a person's disc before the map's hit ends there and, as the people
tracker marks its return, counts like a max-range reading of that range (``scan``, ``person_ranges``): it
frees only what it certainly crossed and marks nothing, so no person is ever written into a map.

>>> import numpy as np
>>> true = np.zeros((20, 20), np.int8); true[:, 15] = 1          # a wall at x in [1.5, 1.6)
>>> r = cast_rays(true, 0.1, (0.0, 0.0), (0.55, 1.05, 0.0), beams=4, max_range=8.0)
>>> round(float(r[0]), 6)                                      # beam 0 points along +x
0.95
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

NO_HIT = np.inf


# ------------------------------------------------------------------------------------------------ traversal
@nb.njit(cache=True, inline="always")
def _first_step(g, d):
    """DDA set-up along one axis: (step, distance to the first boundary, distance between boundaries), in
    units of cells along the ray (the caller scales by the resolution)."""
    if d > 0.0:
        return 1, (math.floor(g) + 1.0 - g) / d, 1.0 / d
    if d < 0.0:
        return -1, (g - math.floor(g)) / -d, -1.0 / d
    return 0, np.inf, np.inf


@nb.njit(cache=True, inline="always")
def _ray_start(gx, gy, angle):
    """DDA set-up of one beam from grid point ``(gx, gy)``: its cell ``(c, r)`` and, per axis, the step, the
    distance to the first boundary and the distance between boundaries (``_first_step``)."""
    dx = math.cos(angle)
    dy = math.sin(angle)
    sx, tx, ddx = _first_step(gx, dx)
    sy, ty, ddy = _first_step(gy, dy)
    return int(math.floor(gx)), int(math.floor(gy)), sx, tx, ddx, sy, ty, ddy


@nb.njit(cache=True, inline="always")
def _next_cell(c, r, sx, tx, ddx, sy, ty, ddy):
    """One DDA step into the next cell the ray enters: ``(distance at which it enters, c, r, tx, ty)``."""
    if tx < ty:
        return tx, c + sx, r, tx + ddx, ty
    return ty, c, r + sy, tx, ty + ddy


@nb.njit(cache=True)
def _cast(obstacle, gx, gy, angles, max_cells):
    """True hit distance in cells for each ray from grid point ``(gx, gy)``; ``inf`` for no hit.

    ``obstacle``: bool ``(rows, cols)``, row = y. A ray starting in an obstacle cell hits at 0.
    """
    rows, cols = obstacle.shape
    out = np.full(angles.shape[0], np.inf)
    for k in range(angles.shape[0]):
        c, r, sx, tx, ddx, sy, ty, ddy = _ray_start(gx, gy, angles[k])
        t = 0.0
        while t < max_cells:
            if r < 0 or r >= rows or c < 0 or c >= cols:
                break
            if obstacle[r, c]:
                out[k] = t
                break
            t, c, r, tx, ty = _next_cell(c, r, sx, tx, ddx, sy, ty, ddy)
    return out


@nb.njit(cache=True)
def _update(occ, gx, gy, angles, ranges, hits, bound):
    """Mark each ray's cells in ``occ`` (in place), all distances in cells along the ray. ``bound`` is the
    noise bound: the true range lies in ``[ranges[k] - bound, ranges[k] + bound]``. With ``bound`` 0 the
    ranges are the DDA's own: cells entered before the range are free, the cell holding the end point is hit
    (both cells entered at the range where the beam passes a grid corner there).

    A ray is reflected where it *enters* the first non-free cell, so every cell it entered before the true
    range is free: cells entered before ``ranges[k] - bound`` become free (free wins: also over an occupied
    mark, which may be a noisy reading's, module docstring). On a hit the true reflecting cell is one of those
    entered within ``[range - bound, range + bound]``: those still unknown become occupied. A miss (max-range reading) frees cells entered before ``max range - bound`` (a
    true hit just inside the range may read as a miss). Returns the number of cells whose value changed."""
    rows, cols = occ.shape
    changed = 0
    tol = 1e-9  # ranges went m -> cells; never free a cell entered within rounding of the certain range
    for k in range(angles.shape[0]):
        c, r, sx, tx, ddx, sy, ty, ddy = _ray_start(gx, gy, angles[k])
        certain = ranges[k] - bound - tol
        band_end = ranges[k] + bound + tol
        t_enter = 0.0
        while True:
            if r < 0 or r >= rows or c < 0 or c >= cols:
                break
            if bound == 0.0:
                # exact ranges: the measured end point is where the beam enters the hit cell (same DDA), so
                # the cells entered before it are free and the cell it lies in is the hit; where the beam
                # passes a grid corner there, the DDA enters two cells at that distance (one of zero length)
                # and either may be the hit: both are hit candidates, neither is freed
                t_exit = tx if tx < ty else ty
                if hits[k] and (t_exit > band_end or t_enter >= certain):
                    if t_enter > band_end:
                        break
                    if occ[r, c] == -1:
                        occ[r, c] = 1
                        changed += 1
                    if t_exit > band_end:
                        break
                elif occ[r, c] != 0:
                    occ[r, c] = 0
                    changed += 1
                if not hits[k] and t_exit >= ranges[k]:
                    break
            elif t_enter < certain:
                if occ[r, c] != 0:
                    occ[r, c] = 0
                    changed += 1
            elif hits[k] and t_enter <= band_end:
                if occ[r, c] == -1:
                    occ[r, c] = 1
                    changed += 1
            else:
                break
            t_enter, c, r, tx, ty = _next_cell(c, r, sx, tx, ddx, sy, ty, ddy)
    return changed


@nb.njit(cache=True)
def _density_radius(beams):
    """Condition (a) of ``update_map``, in cells: a disc of radius 1/2 whose farthest point is at distance
    ``D`` from the estimate spans more than the beam spacing iff ``D`` is below this (for two beams or fewer
    only a disc around the estimate is certainly crossed). Shrunk by a rounding margin."""
    spacing = 2.0 * math.pi / beams
    d_lim = 1.0 if spacing >= math.pi else 0.5 + 0.5 / math.sin(0.5 * spacing)
    return d_lim * (1.0 - 1e-9) - 1e-9


@nb.njit(cache=True)
def _mark_possible_hits(occ, gx, gy, theta, ranges, hits, noise, ex, ey, et):
    """Mark occupied every unknown cell that the true hit point of a hit beam within the density radius may
    lie in, for every true pose within the bound (lengths in cells, angles in rad; ``update_map``): the beam's
    points at ``s`` in ``[range - noise, range + noise]`` from the estimate, each grown by ``(ex + s et,
    ey + s et)``. Walked in segments of at most half a cell; a segment's boxes lie in the hull of its two end
    boxes (centre and half-width are linear in ``s``). Returns the number of cells changed."""
    rows, cols = occ.shape
    beams = ranges.shape[0]
    reach = _density_radius(beams)
    tol = 1e-9
    changed = 0
    for k in range(beams):
        if not hits[k] or ranges[k] - noise > reach:
            continue
        a = theta + 2.0 * math.pi * k / beams
        ux, uy = math.cos(a), math.sin(a)
        s0 = max(0.0, ranges[k] - noise)
        s1 = ranges[k] + noise
        segments = max(1, int(math.ceil(2.0 * (s1 - s0))))
        for j in range(segments):
            sa = s0 + (s1 - s0) * j / segments
            sb = s0 + (s1 - s0) * (j + 1) / segments
            x0 = min(gx + sa * ux - ex - sa * et, gx + sb * ux - ex - sb * et) - tol
            x1 = max(gx + sa * ux + ex + sa * et, gx + sb * ux + ex + sb * et) + tol
            y0 = min(gy + sa * uy - ey - sa * et, gy + sb * uy - ey - sb * et) - tol
            y1 = max(gy + sa * uy + ey + sa * et, gy + sb * uy + ey + sb * et) + tol
            # cell c meets the closed [x0, x1] iff c <= x1 and c + 1 >= x0
            for r in range(max(0, int(math.ceil(y0)) - 1), min(rows - 1, int(math.floor(y1))) + 1):
                for c in range(max(0, int(math.ceil(x0)) - 1), min(cols - 1, int(math.floor(x1))) + 1):
                    if occ[r, c] == -1:
                        occ[r, c] = 1
                        changed += 1
    return changed


@nb.njit(cache=True)
def _beams_leave_box(certain, ux, uy, k0, k1, gx, gy, bx0, bx1, by0, by1, far, tol):
    """Condition (b) of ``update_map`` for beams ``k0 .. k1`` (mod the beam count) from ``(gx, gy)``: each
    certain range reaches the distance at which the beam leaves the box ``[bx0, bx1] x [by0, by1]`` (at most
    ``far``; a beam that misses the box is held to the smaller of its far-slab distances, harmlessly)."""
    beams = certain.shape[0]
    for k in range(k0, k1 + 1):
        j = k % beams
        if certain[j] >= far + tol:
            continue
        t_x = (bx1 - gx) / ux[j] if ux[j] > 0.0 else ((bx0 - gx) / ux[j] if ux[j] < 0.0 else math.inf)
        t_y = (by1 - gy) / uy[j] if uy[j] > 0.0 else ((by0 - gy) / uy[j] if uy[j] < 0.0 else math.inf)
        if certain[j] < min(t_x, t_y, far) + tol:
            return False
    return True


@nb.njit(cache=True)
def _free_certain_cells(occ, gx, gy, theta, ranges, noise, ex, ey, et):
    """Mark free every cell that some beam's true ray crosses before its true hit, whatever the true pose
    within the bound (lengths in cells, angles in rad; the rule and its proof are ``update_map``'s). Free
    wins over an occupied mark. Returns the number of cells changed."""
    rows, cols = occ.shape
    beams = ranges.shape[0]
    spacing = 2.0 * math.pi / beams
    tol = 1e-9
    certain = ranges - noise
    d_lim = _density_radius(beams)                 # condition (a)
    reach = min(d_lim, certain.max())
    lowest = certain.min()
    ux = np.cos(theta + spacing * np.arange(beams))
    uy = np.sin(theta + spacing * np.arange(beams))
    shift = math.hypot(ex, ey)
    changed = 0
    for r in range(max(0, int(math.floor(gy - reach))), min(rows - 1, int(math.floor(gy + reach))) + 1):
        for c in range(max(0, int(math.floor(gx - reach))), min(cols - 1, int(math.floor(gx + reach))) + 1):
            if occ[r, c] == 0:
                continue
            rho = math.hypot(max(abs(c - gx), abs(c + 1.0 - gx)), max(abs(r - gy), abs(r + 1.0 - gy))) + shift
            bx0, bx1 = c - ex - rho * et, c + 1.0 + ex + rho * et
            by0, by1 = r - ey - rho * et, r + 1.0 + ey + rho * et
            far = math.hypot(max(abs(bx0 - gx), abs(bx1 - gx)), max(abs(by0 - gy), abs(by1 - gy)))
            if far >= d_lim:
                continue
            if lowest >= far + tol:                      # every beam runs past B
                ok = True
            elif bx0 <= gx <= bx1 and by0 <= gy <= by1:   # every beam may be the one that crosses
                ok = _beams_leave_box(certain, ux, uy, 0, beams - 1, gx, gy, bx0, bx1, by0, by1, far, tol)
            else:   # the beams within B's angular extent, seen from the estimate (less than pi wide)
                mid = math.atan2(0.5 * (by0 + by1) - gy, 0.5 * (bx0 + bx1) - gx)
                lo, hi = math.inf, -math.inf
                for cx, cy in ((bx0, by0), (bx1, by0), (bx0, by1), (bx1, by1)):
                    d = math.atan2(cy - gy, cx - gx) - mid
                    d = (d + math.pi) % (2.0 * math.pi) - math.pi
                    lo, hi = min(lo, d), max(hi, d)
                k0 = int(math.ceil((mid + lo - theta) / spacing - 1e-7))
                k1 = int(math.floor((mid + hi - theta) / spacing + 1e-7))
                ok = _beams_leave_box(certain, ux, uy, k0, k1, gx, gy, bx0, bx1, by0, by1, far, tol)
            if ok:
                occ[r, c] = 0
                changed += 1
    return changed


# ---------------------------------------------------------------------------------------------- public API
def beam_angles(theta: float, beams: int) -> np.ndarray:
    """World headings (rad) of the ``beams`` rays of a scan taken at heading ``theta``: ``(beams,)`` float."""
    return theta + 2.0 * math.pi * np.arange(beams, dtype=float) / beams


def solid_cells(true_occ: np.ndarray) -> np.ndarray:
    """What reflects a beam and blocks a robot: occupied *or* unknown cells of the true map, bool ``(rows, cols)``."""
    return np.ascontiguousarray(np.asarray(true_occ) != 0)


def cast_rays(true_occ, resolution: float, origin, pose, beams: int = 360, max_range: float = 8.0,
              obstacle: np.ndarray | None = None) -> np.ndarray:
    """True ranges (m) of one scan on the true map: ``(beams,)`` float, ``inf`` where a beam has no hit.

    ``true_occ``: int8 ``(rows, cols)`` (row 0 = lowest y); ``origin``: world ``(x, y)`` of the lower-left
    corner of cell (0, 0); ``pose``: ``(x, y, theta)`` of the sensor (theta in rad). A hit range is the
    distance from the sensor to where the beam enters the first non-free cell; a beam that leaves the grid or
    runs ``max_range`` without a hit has none. ``obstacle`` may pass a precomputed ``solid_cells``.
    """
    if obstacle is None:
        obstacle = solid_cells(true_occ)
    x, y = float(pose[0]), float(pose[1])
    theta = float(pose[2]) if len(pose) > 2 else 0.0
    gx = (x - origin[0]) / resolution
    gy = (y - origin[1]) / resolution
    cells = _cast(obstacle, gx, gy, beam_angles(theta, beams), max_range / resolution)
    ranges = cells * resolution
    ranges[ranges > max_range] = NO_HIT
    return ranges


def measure(true_ranges: np.ndarray, noise: float, max_range: float, rng: np.random.Generator | None,
            noise_model: str = "uniform", noise_std: float = 0.0):
    """Measured ranges and hit flags from true ranges. ``noise`` is the bound (m) on the range error of a hit:
    ``uniform`` in ``[-noise, noise]``, or ``gaussian`` of standard deviation ``noise_std`` redrawn until
    within the bound (``robots.robot.SensorConfig``). Ranges are clipped at 0; a noisy hit at or beyond
    ``max_range`` becomes a max-range reading (no hit). Misses read ``max_range``. Returns ``(ranges
    (beams,), hits bool (beams,))``."""
    ranges = np.asarray(true_ranges, dtype=float).copy()
    hits = np.isfinite(ranges)
    if noise > 0.0 and rng is not None:
        count = int(hits.sum())
        if noise_model == "gaussian":
            err = rng.normal(0.0, noise_std, size=count)
            for _ in range(1000):
                out = np.abs(err) > noise
                if not out.any():
                    break
                err[out] = rng.normal(0.0, noise_std, size=int(out.sum()))
            err = np.clip(err, -noise, noise)
        elif noise_model == "uniform":
            err = rng.uniform(-noise, noise, size=count)
        else:
            raise ValueError(f"unknown noise model {noise_model!r}")
        ranges[hits] += err
        np.clip(ranges, 0.0, None, out=ranges)
        hits &= ranges < max_range
    ranges[~hits] = max_range
    return ranges, hits


def update_map(occ: np.ndarray, resolution: float, origin, pose, ranges: np.ndarray, hits: np.ndarray,
               noise: float = 0.0, localization=None) -> int:
    """Apply one scan to a robot's own map ``occ`` (int8 ``(rows, cols)``, modified in place), registered at
    ``pose``: the robot's *estimate* of where it scanned from, within ``localization`` ``[ex, ey, etheta]``
    (m, m, rad; None or 0: exact) of the true pose.

    ``ranges`` (m) and ``hits`` (bool) per beam, beams laid out as in ``beam_angles``; ``noise`` (m) bounds
    the range error. A cell becomes free only if the true map certainly has it free, and free wins over an
    occupied mark; unknown cells a hit may lie in become occupied; free cells never change. Returns the
    number of cells that changed.

    **Exact pose** (bound 0): per beam, the cells it certainly entered (before ``range - noise``) become
    free; on a hit the unknown cells it enters within ``range +- noise`` become occupied (``_update``; both
    cells the beam enters at its range where it passes a grid corner there, either of which may reflect).

    **Pose error.** The per-beam rule is unsound (the true beam is shifted by up to ``ex + rho etheta`` at
    distance ``rho``), and a per-beam "free for every pose" rule frees almost nothing (once the shift passes
    half a cell, parallel shifted beams share no cell), so the scan is used as a whole. Let ``p^`` be the
    estimate and ``p`` a true pose with ``|p - p^| <= (ex, ey)`` and heading difference ``|d| <= etheta``.
    The point at ``s`` along the registered beam ``k`` (from ``p^``) is ``g(y^) = p + R(d)(y^ - p^)``, the
    point at ``s`` along the true beam ``k``; ``g`` is rigid with ``|g(y) - y| <= (ex, ey) + |y - p^| etheta``
    componentwise (``|(R(d) - I)v| = 2 |sin(d/2)| |v|``). A true cell ``q`` is free if some true ray crosses
    its interior before that ray's true hit (rays are reflected where they enter the first non-free cell).

    * Every ``g^-1(q)`` lies in ``B = q`` grown by ``delta = (ex + rho' etheta, ey + rho' etheta)``, with
      ``rho' = rho_q + hypot(ex, ey)``, ``rho_q`` the farthest corner of ``q`` from ``p^``: for ``w`` in
      ``g^-1(q)``, ``|w - p^| = |g(w) - p| <= rho_q + |p^ - p|`` (``g`` is rigid and maps ``p^`` to ``p``;
      tighter than bounding ``|w - p^|`` through ``|w - g(w)|``), so ``|w - g(w)| <= delta``.
    * ``g^-1(q)`` is a square of side ``res``; its inscribed disc (radius ``res/2``) lies in ``B``, so its
      centre is at most ``D - res/2`` from ``p^``, ``D`` = the farthest corner of ``B``, and the disc spans
      an open angle of at least ``2 asin(res / (2 (D - res/2)))`` from ``p^`` (every angle if ``p^`` is in
      it). (a) If that exceeds the beam spacing ``2 pi / beams`` (``D`` below the density radius
      ``res/2 + res / (2 sin(pi / beams))``), some registered beam crosses the disc's interior, at a
      distance below ``D``.
    * That beam lies in ``B``'s angular extent from ``p^`` (every beam if ``p^`` is in ``B``), and it crosses
      the disc before it leaves ``B`` (convex), at distance ``t_exit`` along it. (b) If every such beam has
      ``range - noise >= t_exit`` (at most ``D``; a max-range reading counts with ``max range - noise``: the
      true range is at least that or there is no hit), the true ray of the crossing beam passes the interior
      of ``q`` before its true hit, so ``q`` is free. This holds for every ``g``: ``q`` becomes free.

    Beyond the density radius (2.9 m for 360 beams at 0.05 m cells) a scan frees nothing: that is the price
    of the pose error. Occupied: for each hit within the density radius (``range - noise`` below it), the
    unknown cells that meet the hit band ``[range - noise, range + noise]`` grown by ``(ex + s etheta,
    ey + s etheta)`` at distance ``s`` (``_mark_possible_hits``), so every possible true hit cell is marked.
    Farther hits mark nothing: next to nothing this scan frees, their bands (up to ``2 (ex + 8 etheta)``
    thick at 8 m) would only hide frontiers (a corridor seen through a door would be walled off), and
    occupied marks certify nothing (unknown cells are obstacles to every planner too).
    """
    bound = np.zeros(3) if localization is None else np.asarray(localization, dtype=float)
    theta = float(pose[2]) if len(pose) > 2 else 0.0
    gx = (float(pose[0]) - origin[0]) / resolution
    gy = (float(pose[1]) - origin[1]) / resolution
    ranges = np.asarray(ranges, dtype=float) / resolution
    hits = np.asarray(hits, dtype=np.bool_)
    if not np.any(bound > 0):
        return int(_update(occ, gx, gy, beam_angles(theta, len(ranges)), ranges, hits, float(noise) / resolution))
    ex, ey, et = float(bound[0]) / resolution, float(bound[1]) / resolution, float(bound[2])
    n = float(noise) / resolution
    return int(_mark_possible_hits(occ, gx, gy, theta, ranges, hits, n, ex, ey, et)
               + _free_certain_cells(occ, gx, gy, theta, ranges, n, ex, ey, et))


class ScanResult(NamedTuple):
    """What one ``scan`` did: ``changed`` cells of the robot's map, and per beam the index of the person
    it ended at (``person`` ``(beams,)`` int, -1 where none)."""

    changed: int
    person: np.ndarray


def person_ranges(pose, beams: int, centres, radii) -> tuple[np.ndarray, np.ndarray]:
    """Where each beam of a scan from ``pose`` ``(x, y, theta)`` first meets a person's disc (centres
    ``(P, 2)``, radii ``(P,)``, m): ``(distance (beams,) m, inf where none; person index (beams,), -1 where
    none)``. A sensor inside a disc meets it at 0. Ray-disc intersection: the smallest ``t >= 0`` with
    ``|p + t u - c| = r``.

    >>> d, k = person_ranges((0.0, 0.0, 0.0), 4, [[2.0, 0.0]], [0.5])
    >>> float(d[0]), int(k[0]), int(k[1])
    (1.5, 0, -1)
    """
    angles = beam_angles(float(pose[2]) if len(pose) > 2 else 0.0, beams)
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)                      # (B, 2)
    f = np.asarray(centres, dtype=float).reshape(-1, 2) - np.asarray(pose[:2], dtype=float)  # (P, 2)
    r = np.asarray(radii, dtype=float).reshape(-1)
    if len(f) == 0:
        return np.full(beams, np.inf), np.full(beams, -1, dtype=np.int64)
    b = u @ f.T                                                                 # (B, P)
    c = (f ** 2).sum(axis=1) - r ** 2                                           # (P,)
    disc = b ** 2 - c[None, :]
    with np.errstate(invalid="ignore"):
        t = np.where((disc >= 0.0) & (b >= 0.0), b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    t = np.where(c[None, :] <= 0.0, 0.0, t)                                     # inside the disc
    which = np.argmin(t, axis=1)
    dist = t[np.arange(beams), which]
    return dist, np.where(np.isfinite(dist), which, -1).astype(np.int64)


def scan(true_occ, obstacle, own_occ, resolution, origin, pose, sensor, rng=None, estimate=None,
         localization=None, people=None) -> ScanResult:
    """One lidar scan from the true ``pose`` on the true map, applied to ``own_occ`` in place, registered at
    ``estimate`` (default: the true pose) within ``localization`` of it (see ``cast_rays``, ``measure``,
    ``update_map``). ``sensor`` has ``range``, ``beams``, ``noise`` (``robots.robot.SensorConfig``).

    ``people``: ``(centres (P, 2), radii (P,))`` of the people's discs at the scan's instant, or None. A beam
    that meets a person before the map's hit (within range) ends there (``person_ranges``): the people
    tracker marks its return as a person's, so it marks nothing occupied and, like a max-range reading,
    frees only the cells it certainly entered before its range (range minus the noise bound; every cell
    a true ray enters before a person it meets before its map hit is free on the true map). In the
    pose-error rule it counts as reaching only that far. So no person is ever written into the map."""
    true_ranges = cast_rays(true_occ, resolution, origin, pose, sensor.beams, sensor.range, obstacle=obstacle)
    person = np.full(sensor.beams, -1, dtype=np.int64)
    if people is not None and len(people[1]):
        dist, which = person_ranges(pose, sensor.beams, people[0], people[1])
        ends = (dist < true_ranges) & (dist < sensor.range)
        true_ranges = np.where(ends, dist, true_ranges)
        person = np.where(ends, which, -1)
    ranges, hits = measure(true_ranges, sensor.noise, sensor.range, rng, sensor.noise_model, sensor.noise_std)
    hits &= person < 0
    changed = update_map(own_occ, resolution, origin, pose if estimate is None else estimate, ranges, hits,
                         sensor.noise, localization)
    return ScanResult(int(changed), person)
