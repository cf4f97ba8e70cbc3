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
docstring) is sound for any error within the bound: a beam is reflected where it enters the first non-free
cell, so the cells it entered before ``measured range - bound`` are certainly free and become free; on a hit
the reflecting cell is one of the cells entered within ``measured range +- bound``, and those still unknown
become occupied (a free cell may be marked occupied, never an obstacle cell free). A max-range reading frees
only up to ``range - bound``. Known cells are never changed (the paper's max rule, Remark 2.3, is applied
again when the robots' maps are merged with ``maps.merge.merge_maps``).

>>> import numpy as np
>>> true = np.zeros((20, 20), np.int8); true[:, 15] = 1          # a wall at x in [1.5, 1.6)
>>> r = cast_rays(true, 0.1, (0.0, 0.0), (0.55, 1.05, 0.0), beams=4, max_range=8.0)
>>> round(float(r[0]), 6)                                      # beam 0 points along +x
0.95
"""

from __future__ import annotations

import math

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
            if tx < ty:
                t = tx
                tx += ddx
                c += sx
            else:
                t = ty
                ty += ddy
                r += sy
    return out


@nb.njit(cache=True)
def _update(occ, gx, gy, angles, ranges, hits, bound):
    """Mark each ray's cells in ``occ`` (in place), all distances in cells along the ray. ``bound`` is the
    noise bound: the true range lies in ``[ranges[k] - bound, ranges[k] + bound]``. With ``bound`` 0 the
    ranges are the DDA's own: cells left before the range are free, the cell holding the end point is hit.

    A ray is reflected where it *enters* the first non-free cell, so every cell it entered before the true
    range is free: cells entered before ``ranges[k] - bound`` become free (unknown -> free). On a hit the
    true reflecting cell is one of those entered within ``[range - bound, range + bound]``: those still
    unknown become occupied. A miss (max-range reading) frees cells entered before ``max range - bound`` (a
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
                # the cells left before it are free and the cell it lies in is the hit
                t_exit = tx if tx < ty else ty
                if hits[k] and t_exit > band_end:
                    if occ[r, c] != 1:
                        occ[r, c] = 1
                        changed += 1
                    break
                if occ[r, c] == -1:
                    occ[r, c] = 0
                    changed += 1
                if not hits[k] and t_exit >= ranges[k]:
                    break
            elif t_enter < certain:
                if occ[r, c] == -1:
                    occ[r, c] = 0
                    changed += 1
            elif hits[k] and t_enter <= band_end:
                if occ[r, c] == -1:
                    occ[r, c] = 1
                    changed += 1
            else:
                break
            if tx < ty:
                t_enter = tx
                tx += ddx
                c += sx
            else:
                t_enter = ty
                ty += ddy
                r += sy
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
               noise: float = 0.0) -> int:
    """Apply one scan to a robot's own map ``occ`` (int8 ``(rows, cols)``, modified in place).

    ``ranges`` (m) and ``hits`` (bool) per beam, beams laid out as in ``beam_angles``; ``noise`` (m) bounds
    the range error. Only cells the beam certainly entered (before ``range - noise``) become free (unknown
    -> free); on a hit, the unknown cells the beam enters within ``range +- noise`` become occupied (the true
    reflecting cell is one of them). Occupied and free cells are never changed. Returns the number of cells
    that changed.
    """
    theta = float(pose[2]) if len(pose) > 2 else 0.0
    gx = (float(pose[0]) - origin[0]) / resolution
    gy = (float(pose[1]) - origin[1]) / resolution
    angles = beam_angles(theta, len(ranges))
    return int(_update(occ, gx, gy, angles, np.asarray(ranges, dtype=float) / resolution,
                       np.asarray(hits, dtype=np.bool_), float(noise) / resolution))


def scan(true_occ, obstacle, own_occ, resolution, origin, pose, sensor, rng=None) -> int:
    """One lidar scan at ``pose`` on the true map, applied to ``own_occ`` in place (see ``cast_rays``,
    ``measure``, ``update_map``). ``sensor`` has ``range``, ``beams``, ``noise`` (``robots.robot.SensorConfig``).
    Returns the number of cells of ``own_occ`` that changed."""
    true_ranges = cast_rays(true_occ, resolution, origin, pose, sensor.beams, sensor.range, obstacle=obstacle)
    ranges, hits = measure(true_ranges, sensor.noise, sensor.range, rng, sensor.noise_model, sensor.noise_std)
    return update_map(own_occ, resolution, origin, pose, ranges, hits, sensor.noise)
