"""When exploration is done: the stopping rule every planner shares (paper Problem 2.4, "till no safe
exploration targets can be found", made one rule for the symbolic planner and both baselines).

Exploration is **complete** when no *open* frontier cluster is left on the merged map. A frontier cluster
(``frontiers.frontier_clusters``: frontier cells, 8-connected) is open when

* it is at least ``min_frontier_m`` long: cell count times resolution, as explore_lite measures its
  ``min_frontier_size`` (whose default, 0.5 m, is ours);
* some robot can reach it: one of its cells lies within one cell of the box footprint of a place the robot's
  centre can get to (``geodesic.reachable_centres``, with that robot's radius, from where it stands); and
* a scan from such a place could still reveal more than ``min_gain_m2`` of unknown area
  (``gain.visible_unknown``, with that robot's sensor range; a few viewpoints along the cluster, the best
  counts): frontier along the inside of a wall or a grazed corner that no line of sight reaches is done.

``min_frontier_m: 0`` with ``min_gain_m2: 0`` is the strict rule: every reachable frontier cell from which a
scan could see an unknown cell must be explored. The rule reads the merged map and the unknown cells the
planner has *given up* on after a robot stood next to them and they stayed unknown (the symbolic planner's
exhausted cells, the baselines' blacklisted goals: what no scan from there reaches, such as the inside of a
wall), which count as known; a planner left with nothing to try while open clusters remain ends ``stuck``.

>>> occ = np.zeros((20, 40), np.int8); occ[:, 30:] = -1       # a room whose east part is unknown
>>> open_frontiers(occ, 0.05, (0.0, 0.0), StoppingRule(), [(0.5, 0.5)], [0.1], [3.0]).complete
False
>>> occ[:, 30:] = 1                                              # ... or a wall
>>> open_frontiers(occ, 0.05, (0.0, 0.0), StoppingRule(), [(0.5, 0.5)], [0.1], [3.0]).complete
True
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .footprint import footprint_halfwidth
from .frontiers import frontier_clusters
from .gain import visible_unknown
from .geodesic import reachable_centres

DEFAULT_MIN_FRONTIER_M = 0.5  # explore_lite's min_frontier_size (its default, metres of frontier)
DEFAULT_MIN_GAIN_M2 = 0.1     # less unknown area than this visible from a cluster: nothing left to see there
VIEWPOINTS = 3                # viewpoints per cluster: near its first, middle and last cell
CELLS_PER_CHECK_STEP = 200_000  # map cells per sampling period between two checks (CompletionCheck)


@dataclass(frozen=True)
class StoppingRule:
    """The stopping rule's two thresholds (module docstring)."""

    min_frontier_m: float = DEFAULT_MIN_FRONTIER_M
    min_gain_m2: float = DEFAULT_MIN_GAIN_M2

    def to_json(self) -> dict:
        return {"min_frontier_m": float(self.min_frontier_m), "min_gain_m2": float(self.min_gain_m2)}


@dataclass(frozen=True)
class OpenFrontiers:
    """The open clusters of a map (``(K, 2)`` row, col arrays, largest first), the unknown area a scan could
    reveal from each (m^2), and the frontier area they hold (m^2)."""

    clusters: list = field(default_factory=list)
    gains_m2: list = field(default_factory=list)
    area_m2: float = 0.0

    @property
    def complete(self) -> bool:
        return not self.clusters


class CompletionCheck:
    """The rule as a planner consults it during an episode: ``due(step)`` at every sampling instant on maps of
    up to ``CELLS_PER_CHECK_STEP`` cells, else every ``cells // CELLS_PER_CHECK_STEP`` instants (a check costs
    about 0.1 s on a million cells), the same for every planner; ``__call__`` evaluates it on the merged map
    for the robots' positions."""

    def __init__(self, rule: StoppingRule, radii, scan_ranges, shape):
        self.rule = rule
        self.radii = [float(r) for r in radii]
        self.scan_ranges = [float(s) for s in scan_ranges]
        self.period = max(1, int(np.prod(shape)) // CELLS_PER_CHECK_STEP)

    def due(self, step: int) -> bool:
        return int(step) % self.period == 0

    def __call__(self, merged_map, positions, first_only: bool = True, given_up=None) -> OpenFrontiers:
        return open_frontiers(merged_map.occ, merged_map.resolution, merged_map.origin, self.rule, positions,
                              self.radii, self.scan_ranges, first_only=first_only, given_up=given_up)


def open_frontiers(occ, resolution: float, origin, rule: StoppingRule, positions, radii, scan_ranges,
                   first_only: bool = False, given_up=None) -> OpenFrontiers:
    """The open frontier clusters (module docstring) of the map ``occ`` (``int8 (rows, cols)``, row 0 = lowest
    y) for robots at ``positions`` (``(N, 2)`` world metres) with footprint ``radii`` and sensor
    ``scan_ranges`` (m). ``given_up``: ``bool (rows, cols)``, unknown cells the planner has given up on (they
    count as occupied). ``first_only``: stop at the first open cluster (enough to tell ``complete``)."""
    occ = np.asarray(occ)
    if given_up is not None and (given_up & (occ == -1)).any():
        occ = np.where(given_up & (occ == -1), np.int8(1), occ)
    min_cells = max(1, int(np.ceil(rule.min_frontier_m / resolution - 1e-9)))
    clusters = sorted(frontier_clusters(occ, min_cells), key=len, reverse=True)
    if not clusters:
        return OpenFrontiers()
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    src = np.stack([np.floor((positions[:, 1] - origin[1]) / resolution),
                    np.floor((positions[:, 0] - origin[0]) / resolution)], axis=1).astype(np.int64)
    groups = []  # (where centres can get, how far a scan reaches) per footprint size
    for radius in sorted(set(float(r) for r in radii)):
        members = [q for q, r in enumerate(radii) if float(r) == radius]
        centres = reachable_centres(occ, resolution, radius, src[members])
        if centres.any():
            groups.append((centres, footprint_halfwidth(radius, resolution) + 1,
                           max(float(scan_ranges[q]) for q in members)))
    out, gains = [], []
    for cl in clusters:
        best = 0.0
        for centres, reach, scan in groups:
            views = _viewpoints(centres, cl, reach)
            if len(views):
                xy = np.stack([origin[0] + (views[:, 1] + 0.5) * resolution,
                               origin[1] + (views[:, 0] + 0.5) * resolution], axis=1)
                best = max(best, float(visible_unknown(occ, resolution, origin, xy, scan).max()) * resolution ** 2)
        if best > rule.min_gain_m2 or (best > 0 and rule.min_gain_m2 == 0):
            out.append(cl)
            gains.append(round(best, 6))
            if first_only:
                break
    return OpenFrontiers(out, gains, round(sum(len(c) for c in out) * resolution ** 2, 6))


def _viewpoints(centres: np.ndarray, cluster: np.ndarray, reach: int) -> np.ndarray:
    """Up to ``VIEWPOINTS`` reachable centre cells ``(K, 2)``, each the one nearest to a cell of ``cluster``
    (its first, middle, last) within ``reach`` cells (infinity norm); empty when none is that close."""
    rows, cols = centres.shape
    picks = cluster[np.unique(np.linspace(0, len(cluster) - 1, VIEWPOINTS).round().astype(int))]
    out = []
    for r, c in picks:
        r0, r1, c0, c1 = max(r - reach, 0), min(r + reach + 1, rows), max(c - reach, 0), min(c + reach + 1, cols)
        rr, cc = np.nonzero(centres[r0:r1, c0:c1])
        if len(rr):
            q = int(np.argmin((rr + r0 - r) ** 2 + (cc + c0 - c) ** 2))
            out.append((rr[q] + r0, cc[q] + c0))
    if not out:
        touched = ndimage.maximum_filter(centres, size=2 * reach + 1, mode="constant", cval=0)
        inside = touched[cluster[:, 0], cluster[:, 1]]
        if inside.any():  # the cluster's ends are out of reach but some other cell of it is not
            return _viewpoints(centres, cluster[inside], reach)
    return np.array(out, dtype=np.int64).reshape(-1, 2)
