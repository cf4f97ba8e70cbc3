"""Safe frontier targets: the Safe Frontier Target Detector (paper section III-A, Theorem 3.1; DESIGN section 3).

For every robot ``i`` the detector returns up to ``targets_per_robot`` ranked frontier targets, each made of
its target, safety and frontier windows ``T``, ``S`` and ``F`` (paper eqs. 3-5, ``windows``).

A target is kept only if the box hull of ``T u S``, inflated by the robot radius, meets free map cells only
(unknown and occupied both count as obstacles, the paper's ``Obs_i``; leaving the map counts too), and ``F``
contains unknown cells. Checking the hull rather than ``T`` and ``S`` separately also covers the straight
motion between two sampling instants (DESIGN section 3, inter-sample safety). Then Theorem 3.1 holds: from any
state of ``T`` under any input and disturbance, the next state lies in ``S``, whose footprint is known free.

Map conventions as in ``maps.occupancy`` (row 0 = lowest y); box tests as in ``windows`` (touching counts for
the clearance; ``unknown_cells`` counts the cells whose square overlaps ``F`` with positive area, and cells
outside the map are not unknown: a map's border is not a frontier).

Algorithm, all on numpy arrays with summed-area tables so every box test is O(1):

1. Frontier cells: free cells 8-adjacent to an unknown cell (``maps.frontiers.frontier_cells``).
2. Submaps: a multi-source Dijkstra over footprint cells from each robot's cell gives every reachable free
   cell its nearest robot by geodesic distance (``maps.geodesic.geodesic_submaps``); a region no robot can
   reach is nobody's. Submaps then grow into the free cells a footprint touches (``_grow_owner``).
3. Candidate centres: the centre of every cell of the robot's submap. By translation structure
   (``robots.models``) ``S = p + [s_lo, s_hi]`` with offsets computed once per robot
   (``windows.safety_offsets``), so the clearance of the hull, the unknown count of ``F`` and the presence of
   one of the robot's own frontier cells in ``F`` are three window sums per cell over the whole submap at once
   (``_screen``, ``maps.raster.box_sums``).
4. Ranking (the paper's rule against oscillation): fewest unknown cells in ``F`` first, ties by geodesic
   distance from the robot. Near-duplicates are suppressed greedily: a candidate whose ``T`` overlaps the
   ``T`` of a better-ranked kept target (centres closer than ``2 tau_win`` in the infinity norm) is dropped.
   Every kept target is re-checked exactly from its own boxes (``check_target``) before it is reported.

Example::

    >>> from symexp_cli.maps.map_files import load_map
    >>> from symexp_cli.robots.team import load_team
    >>> team = load_team("configs/teams/paper3.yaml")
    >>> rooms = load_map("maps/arena_rooms/arena_rooms.yaml")   # known everywhere inside its outer wall
    >>> detect_targets(rooms, team, team.start_poses()).complete
    True"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..errors import InputError
from ..maps.footprint import footprint_cells, footprint_halfwidth
from ..maps.frontiers import frontier_cells
from ..maps.geodesic import geodesic_submaps
from ..maps.raster import box_sums, summed_area_table
from .target_file import document
from .windows import box_is_clear, cells_in_box, safety_offsets, target_boxes, target_windows

INFORMATIVE_SPACING_M = 1.0  # m between the extra informative targets (detect_targets)
# Outward slack (in cells) of the whole-grid screen's integer offsets; the exact re-check decides.
_SCREEN_SLACK = 1e-7


# ------------------------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class Target:
    """One ranked frontier target. Boxes are ``(2, 2)`` arrays ``[[xmin, ymin], [xmax, ymax]]`` (metres)."""

    rank: int
    center: np.ndarray
    T: np.ndarray
    S: np.ndarray
    F: np.ndarray
    unknown_cells: int
    geodesic_m: float

    def to_json(self) -> dict:
        def box(b):
            return [[float(b[0, 0]), float(b[0, 1])], [float(b[1, 0]), float(b[1, 1])]]

        return {"rank": int(self.rank), "center": [float(self.center[0]), float(self.center[1])],
                "T": box(self.T), "S": box(self.S), "F": box(self.F), "unknown_cells": int(self.unknown_cells),
                "geodesic_m": round(float(self.geodesic_m), 6)}


@dataclass
class SFTDResult:
    """What ``detect_targets`` found.

    ``targets[id]``: ranked ``Target`` list (possibly empty). ``owner``: ``int32 (rows, cols)``, the index
    (in ``ids`` order) of the robot whose submap holds each free cell, -1 for nobody (not free or not
    reachable). ``geodesic``: ``float (rows, cols)``, metres from the owning robot, ``inf`` where unowned.
    ``frontier``: ``bool (rows, cols)``, the frontier cells. ``counts[id]``: candidates at each filter stage.
    """

    map_digest: str
    ids: list[str]
    targets: dict[str, list[Target]]
    owner: np.ndarray
    geodesic: np.ndarray
    frontier: np.ndarray
    timing_s: float = 0.0
    counts: dict = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """True when no robot has a safe frontier target: exploration is over (paper Problem 2.4)."""
        return not any(self.targets[i] for i in self.ids)

    def to_json(self) -> dict:
        """The ``targets.json`` document (``targets.target_file``, its format's owner)."""

        return document(self)

    def summary(self) -> dict:
        """The ``--json`` summary line: per-robot target counts, timing, completeness."""
        return {"complete": self.complete, "targets": {i: len(self.targets[i]) for i in self.ids},
                "frontier_cells": int(self.frontier.sum()), "timing_s": round(self.timing_s, 4),
                "map_digest": self.map_digest}


# ------------------------------------------------------------------------------------------ poses
def check_poses(occ_map, team, poses: dict, source=None) -> None:
    """Raise ``InputError`` (naming ``source``) unless every robot's pose is inside the map with its box
    footprint ``[x - r, x + r] x [y - r, y + r]`` on free cells only (outside ``Obs_i``, paper II-D)."""
    occ = np.asarray(occ_map.occ)
    sat_bad = summed_area_table(occ != 0)
    xmin, xmax, ymin, ymax = occ_map.extent
    for entry in team.robots:
        x, y = (float(v) for v in poses[entry.id][:2])
        if not (xmin <= x < xmax and ymin <= y < ymax):
            raise InputError(f"pose ({x:g}, {y:g}) is outside the map "
                             f"[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}]", source, entry.id)
        r = entry.radius
        box = np.array([[x - r, y - r], [x + r, y + r]])
        if not box_is_clear(sat_bad, occ.shape, occ_map.resolution, occ_map.origin, box):
            raise InputError(f"pose ({x:g}, {y:g}) is within the robot radius {r:g} m of an occupied or "
                             f"unknown cell or the map edge", source, entry.id)


# ------------------------------------------------------------------------------------------ detector
def _window_sums(sat, rr, cc, lo_r, hi_r, lo_c, hi_c, rows, cols):
    """Window sums for centre cells ``rr x cc`` (1-D index arrays) with inclusive integer offsets (every
    window holds its centre cell).

    Returns ``(sums, inside)``, both ``(len(rr), len(cc))``: sums over the windows clipped to the map, and
    which windows lie wholly in the map.
    """
    r0, r1 = rr + lo_r, rr + hi_r
    c0, c1 = cc + lo_c, cc + hi_c
    inside = ((r0 >= 0) & (r1 < rows))[:, None] & ((c0 >= 0) & (c1 < cols))[None, :]
    r0, r1 = np.clip(r0, 0, rows - 1), np.clip(r1, 0, rows - 1)
    c0, c1 = np.clip(c0, 0, cols - 1), np.clip(c1, 0, cols - 1)
    sums = box_sums(sat, r0[:, None], r1[:, None], c0[None, :], c1[None, :])
    return sums, inside


def _screen(sat_bad, sat_unknown, sat_front, rows, cols, rr, cc, res, hull_off, radius, phi_win):
    """Whole-window screen for centres at the cells ``rr x cc``: (clear, unknown count in F, own frontier in F).

    ``hull_off``: ``(2, 2)`` offsets of ``hull(T u S)`` from the centre. Integer offsets are rounded outward
    for the clearance window, so ``clear`` never accepts what the exact test rejects by more than rounding.
    """
    def closed(lo, hi):
        return (math.ceil(0.5 + (lo - radius) / res - 1.0 - _SCREEN_SLACK),
                math.floor(0.5 + (hi + radius) / res + _SCREEN_SLACK))

    def opened(lo, hi):
        return math.floor(0.5 + (lo - phi_win) / res), math.ceil(0.5 + (hi + phi_win) / res) - 1

    cx0, cx1 = closed(hull_off[0, 0], hull_off[1, 0])
    cy0, cy1 = closed(hull_off[0, 1], hull_off[1, 1])
    bad, inside = _window_sums(sat_bad, rr, cc, cy0, cy1, cx0, cx1, rows, cols)
    clear = inside & (bad == 0)
    fx0, fx1 = opened(hull_off[0, 0], hull_off[1, 0])
    fy0, fy1 = opened(hull_off[0, 1], hull_off[1, 1])
    unknown, _ = _window_sums(sat_unknown, rr, cc, fy0, fy1, fx0, fx1, rows, cols)
    front, _ = _window_sums(sat_front, rr, cc, fy0, fy1, fx0, fx1, rows, cols)
    return clear, unknown, front


def check_target(occ_map, robot, center, tau_win, phi_win, sat_bad=None, sat_unknown=None, first_speed=None):
    """Exact SFTD conditions for one centre ``(2,)``: ``(T, S, F, unknown_cells)`` if it is a safe frontier
    target (hull of ``T u S`` inflated by the radius on free cells, ``F`` holds unknown cells), else None."""
    occ = np.asarray(occ_map.occ)
    if sat_bad is None:
        sat_bad = summed_area_table(occ != 0)
    if sat_unknown is None:
        sat_unknown = summed_area_table(occ == -1)
    T, S, F = target_boxes(robot, center, tau_win, phi_win, first_speed=first_speed)
    hull = np.array([np.minimum(T[0], S[0]), np.maximum(T[1], S[1])])
    r = robot.radius
    if not box_is_clear(sat_bad, occ.shape, occ_map.resolution, occ_map.origin, hull + np.array([[-r], [r]])):
        return None
    unknown = cells_in_box(sat_unknown, occ.shape, occ_map.resolution, occ_map.origin, F)
    if unknown == 0:
        return None
    return T, S, F, unknown


_TEAM = object()


def detect_targets(occ_map, team, poses: dict, targets_per_robot: int | None = None,
                   first_speed=_TEAM, absent=(), informative: int = 0,
                   informative_spacing_m: float = INFORMATIVE_SPACING_M) -> SFTDResult:
    """The SFTD (paper section III-A): ranked safe frontier targets for every robot of ``team``.

    ``occ_map``: a ``maps.occupancy.OccupancyMap``; ``team``: a ``robots.team.Team``; ``poses``: id -> ``(3,)`` pose (metres,
    radians), already checked with ``check_poses``. ``targets_per_robot`` defaults to the team's.
    ``first_speed``: the speed bound of a plan's first step (``first_step_inputs_of``; default: the team's
    ``first_step_speed``, None: every input); ``S`` is computed for those inputs. ``absent``: ids of robots
    that take no part (an explorer's robots that cannot move): they own no submap, so the others' submaps
    cover what would have been theirs. ``informative``: after the ranked targets, up to that many more per
    robot with the *most* unknown cells in ``F`` first, ``informative_spacing_m`` apart (infinity norm) from
    each other and the ranked ones: an explorer that scores targets itself needs candidates next to the
    large unknown areas too, which the paper's ranking puts last. Where no target of half-width ``tau_win``
    fits, smaller ones are tried (``target_windows``). Submaps and geodesic distances are taken through footprint cells
    (``maps.footprint.footprint_cells``: centres whose box footprint is on free cells), so every target is
    reachable by the robot's footprint on the known map.
    """

    if first_speed is _TEAM:
        first_speed = getattr(team, "first_step_speed", None)
    t0 = time.perf_counter()
    occ = np.asarray(occ_map.occ)
    rows, cols = occ.shape
    res = float(occ_map.resolution)
    keep = team.targets_per_robot if targets_per_robot is None else int(targets_per_robot)
    free = occ == 0
    frontier = frontier_cells(occ)
    sources = []
    for entry in team.robots:
        r, c = occ_map.cell_of(poses[entry.id][0], poses[entry.id][1])
        sources.append((-1, -1) if entry.id in absent else (int(r), int(c)))  # off the map: owns nothing
    radius = min(e.radius for e in team.robots)
    passable = footprint_cells(occ, res, radius)
    for r, c in sources:  # a robot's own cell always belongs to it (its start was checked)
        if 0 <= r < rows and 0 <= c < cols and free[r, c]:
            passable[r, c] = True
    owner, dist = geodesic_submaps(passable, np.array(sources))
    # submaps hold every free cell nearest (by footprint geodesic) to a robot: grow the owners into the free
    # cells a footprint touches but whose centre cannot stand there (frontier cells lie on such fringes)
    owner, dist = _grow_owner(owner, dist, free, steps=footprint_halfwidth(radius, res) + 2)
    sat_bad = summed_area_table(~free)
    sat_unknown = summed_area_table(occ == -1)
    phi = float(team.phi_win)
    targets: dict[str, list[Target]] = {}
    counts: dict[str, dict] = {}
    for k, entry in enumerate(team.robots):
        robot = entry.robot
        mine = owner == k
        own_frontier = frontier & mine
        counts[entry.id] = {"submap_cells": int(mine.sum()), "frontier_cells": int(own_frontier.sum()),
                            "clear": 0, "candidates": 0}
        targets[entry.id] = []
        if not own_frontier.any():
            continue
        fr, fc = np.nonzero(own_frontier)
        mr, mc = np.nonzero(mine)
        sat_front = summed_area_table(own_frontier)
        best_tau = None
        cand_r = cand_c = cand_unknown = np.zeros(0, dtype=np.int64)
        cand_tau = np.zeros(0)
        for tau in target_windows(robot, team.tau_win):
            # Only centres within reach of one of the robot's frontier cells can see it in F: screen that band.
            s_off = safety_offsets(robot, tau, first_speed=first_speed)
            hull_off = np.array([np.minimum(-tau, s_off[0]), np.maximum(tau, s_off[1])])
            reach_cells = int(math.ceil((np.abs(hull_off).max() + phi) / res)) + 1
            r_lo, r_hi = max(fr.min() - reach_cells, mr.min()), min(fr.max() + reach_cells, mr.max())
            c_lo, c_hi = max(fc.min() - reach_cells, mc.min()), min(fc.max() + reach_cells, mc.max())
            rr, cc = np.arange(r_lo, r_hi + 1), np.arange(c_lo, c_hi + 1)
            clear, unknown, front = _screen(sat_bad, sat_unknown, sat_front, rows, cols, rr, cc, res, hull_off,
                                            robot.radius, phi)
            clear &= mine[r_lo:r_hi + 1, c_lo:c_hi + 1]
            ok = clear & (unknown > 0) & (front > 0)
            counts[entry.id]["clear"] += int(clear.sum())
            if best_tau is None and ok.any():
                best_tau = tau
            ci, cj = np.nonzero(ok)
            new_r, new_c = rr[ci], cc[cj]
            if len(cand_r):  # a centre keeps the largest window that fits it
                taken = set(zip(cand_r.tolist(), cand_c.tolist()))
                fresh = np.array([(a, b) not in taken for a, b in zip(new_r.tolist(), new_c.tolist())], dtype=bool)
            else:
                fresh = np.ones(len(new_r), dtype=bool)
            cand_r = np.concatenate([cand_r, new_r[fresh]])
            cand_c = np.concatenate([cand_c, new_c[fresh]])
            cand_unknown = np.concatenate([cand_unknown, unknown[ci, cj][fresh]])
            cand_tau = np.concatenate([cand_tau, np.full(int(fresh.sum()), tau)])
        counts[entry.id]["candidates"] = int(len(cand_r))
        if not len(cand_r):
            continue
        cand_dist = dist[cand_r, cand_c]
        order = np.lexsort((cand_dist, cand_unknown, -cand_tau))
        cand_r, cand_c, cand_tau = cand_r[order], cand_c[order], cand_tau[order]
        cand_dist, cand_unknown = cand_dist[order], cand_unknown[order]
        alive = np.ones(len(order), dtype=bool)
        cx, cy = occ_map.cell_center(cand_r, cand_c)
        kept: list[Target] = []

        def keep_in_order(seq, count, spacing_cells):
            """Greedily keep up to ``count`` exact targets from candidate indices ``seq``, each suppressing
            the candidates closer than ``spacing_cells`` (at least ``2 tau``: overlapping T are one target)."""
            added = 0
            for q in seq:
                if added >= count:
                    break
                if not alive[q]:
                    continue
                alive[q] = False
                center = np.array([float(cx[q]), float(cy[q])])
                tau = float(cand_tau[q])
                exact = check_target(occ_map, robot, center, tau, phi, sat_bad, sat_unknown, first_speed)
                if exact is None:
                    continue
                T, S, F, n_unknown = exact
                kept.append(Target(rank=len(kept) + 1, center=center, T=T, S=S, F=F, unknown_cells=n_unknown,
                                   geodesic_m=float(cand_dist[q]) * res))
                added += 1
                suppress = max(2.0 * tau / res - 1e-9, spacing_cells)
                alive[(np.abs(cand_r - cand_r[q]) < suppress) & (np.abs(cand_c - cand_c[q]) < suppress)] = False

        keep_in_order(range(len(order)), keep, 0.0)
        if informative:
            spacing = informative_spacing_m / res
            for t in kept:  # the informative ones keep their distance from the ranked ones too
                r0, c0 = occ_map.cell_of(t.center[0], t.center[1])
                alive &= ~((np.abs(cand_r - int(r0)) < spacing) & (np.abs(cand_c - int(c0)) < spacing))
            keep_in_order(np.lexsort((cand_dist, -cand_unknown)), int(informative), spacing)
        targets[entry.id] = kept
    return SFTDResult(map_digest=occ_map.digest, ids=team.ids, targets=targets, owner=owner,
                      geodesic=np.where(np.isfinite(dist), dist * res, np.inf), frontier=frontier,
                      timing_s=time.perf_counter() - t0, counts=counts)


@nb.njit(cache=True)
def _grow_owner(owner: np.ndarray, dist: np.ndarray, free: np.ndarray, steps: int = 8):
    """Give free cells next to a submap (within ``steps`` cells, 8-connected) the owner of their nearest
    owned neighbour, with the distance grown by one cell per step (synchronous steps: a cell grown in a step
    feeds the next step only)."""
    rows, cols = owner.shape
    owner = owner.copy()
    dist = dist.copy()
    diag = math.sqrt(2.0)
    for _ in range(steps):
        new_o = owner.copy()
        new_d = dist.copy()
        grew = False
        for r in range(rows):
            for c in range(cols):
                if not free[r, c] or owner[r, c] >= 0:
                    continue
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        rr, cc = r + dr, c + dc
                        if (dr == 0 and dc == 0) or rr < 0 or cc < 0 or rr >= rows or cc >= cols:
                            continue
                        if owner[rr, cc] < 0:
                            continue
                        dd = dist[rr, cc] + (diag if dr != 0 and dc != 0 else 1.0)
                        if dd < new_d[r, c]:
                            new_o[r, c] = owner[rr, cc]
                            new_d[r, c] = dd
                            grew = True
        owner, dist = new_o, new_d
        if not grew:
            break
    return owner, dist
