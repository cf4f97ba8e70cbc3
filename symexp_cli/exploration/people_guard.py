"""Passive safety among people (issue 24; beyond the paper, which names dynamic environments as future work,
section V): the people's tubes, the guard that stops a robot whose next step could meet one, and the cascade
that keeps the reservations sound when a robot stops off its plan.

**Assumption** (the team file's ``people`` block, ``robots.team.PeopleAssumption``): no person walks faster
than ``M = max_speed`` or is wider than a disc of ``R = radius`` (a detection's own radius counts when larger).

**Tubes.** The planner keeps the latest detection of each person id (``latest_tracks``). Person p, detected at
``q_p`` at time ``t_p`` with error bound ``n_p`` (``sim.interface.Detection``, infinity norm), is at time
``t >= t_p`` inside the box ``q_p +- (n_p + M (t - t_p))`` (``tube_boxes``): a person within the bound cannot
leave it, and the box only grows with ``t``, so the box at ``t_{k+1}`` holds the person over ``[t_k, t_{k+1}]``.
A person detected now is guarded by that box. For one seen before but not now the box alone would soon cover
the whole map (1 m/s for a minute out of sight is 60 m); but a person no robot detects is not in a cell some
robot observes (``observed_cells``), so it stands in the open unobserved cells of its box, and by the next
instant it is within ``M tau`` of them through open cells (``possible_people``).

**The guard** (``moving_allowed``): a robot may apply a nonzero input at step k only when its step's hull (the
plan row's hull box ``H``: every true position over ``[t_k, t_{k+1}]``, localization error included,
``reservations.tubes.Plan``) keeps an infinity-norm gap of at least ``r + R`` from every tube at ``t_{k+1}``.
Then the robot's centre and the person's centre are at least ``r + R`` apart in the infinity norm, so at least
that far in the Euclidean norm, and the footprints cannot touch while the robot moves. Otherwise it gets the
zero input and is parked where it stands (a robot at rest cannot cause a contact).

**Cascade** (``cascade``): a robot that stops stays in its current place instead of following its tube, which
the others' plans were certified against for the later steps. Every other robot whose remaining plan rows
(this step's included) come within ``d_ij`` of a stopped robot's resting box stops too, and so on. Stopping is
robot-robot safe: the robots' true positions at this instant lie in hulls of the last step that were
``d_ij`` apart, and a robot at rest stays exactly where it is.

**Unobserved space** (``assume: unobserved``): every free or unknown cell of the known map that no robot
observes now (``observed_cells``: in line of sight of a robot's estimate within its sensor range on the known
map, detected people counted as occluders, shrunk by the localization error and a cell towards the open
unobserved cells) may hold a person who was never seen. Such a person walks at most ``M tau`` through
non-occupied cells by the next instant (``possible_people``: through doorways, not through walls), and the
guard keeps every step hull ``r + R`` from those cells too (``clear_of_cells``).

**What each assumption guarantees.** ``seen``: no robot-caused contact with a person the team has detected and
who respects the bound. ``unobserved``: also none with a person who steps out of unobserved space (never seen,
or out of sight since). Both rest on the bound and, for people out of sight, on the trackers detecting every
person whose centre lies in an observed cell (the simulator's do: beams end at people; a real tracker must be
shown to). Neither says anything about a person who walks into a robot at rest (``robot_person_contacts``
counts those), or about a person faster than ``max_speed``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..maps.gain import visible_mask
from ..maps.occupancy import OCCUPIED
from ..reservations.tubes import EPS


# ------------------------------------------------------------------------------------------------ tubes
def latest_tracks(tracks: dict, detections) -> dict:
    """``tracks`` (``{person id: Detection}``) updated with ``detections``: the latest per id (by time, the
    smallest error bound among those of one instant)."""
    out = dict(tracks)
    for det in detections:
        old = out.get(det.person)
        if old is None or det.t > old.t or (det.t == old.t and det.error < old.error):
            out[det.person] = det
    return out


def track_arrays(tracks: dict, radius: float) -> dict:
    """The tracks as arrays: ``ids`` (P,), ``centre`` ``(P, 2)`` m, ``error`` ``(P,)`` m, ``t`` ``(P,)`` s and
    ``radius`` ``(P,)`` m (the larger of the assumed and the reported radius)."""
    ids = sorted(tracks)
    dets = [tracks[i] for i in ids]
    return {"ids": ids, "centre": np.array([[d.x, d.y] for d in dets], dtype=float).reshape(-1, 2),
            "error": np.array([d.error for d in dets], dtype=float),
            "t": np.array([d.t for d in dets], dtype=float),
            "radius": np.array([max(float(radius), d.radius) for d in dets], dtype=float)}


def tube_boxes(centre, error, t_seen, t: float, max_speed: float) -> np.ndarray:
    """Boxes ``(P, 4)`` ``(xmin, xmax, ymin, ymax)`` that hold each person's centre at time ``t`` (s): the
    detected ``centre`` ``(P, 2)`` grown by ``error + max_speed (t - t_seen)``.

    >>> tube_boxes([[1.0, 2.0]], [0.1], [0.0], 0.5, 1.0).tolist()
    [[0.4, 1.6, 1.4, 2.6]]
    """
    centre = np.asarray(centre, dtype=float).reshape(-1, 2)
    half = np.asarray(error, dtype=float) + float(max_speed) * np.maximum(float(t) - np.asarray(t_seen, float), 0.0)
    return np.stack([centre[:, 0] - half, centre[:, 0] + half, centre[:, 1] - half, centre[:, 1] + half], axis=1)


def box_gaps(a, b) -> np.ndarray:
    """Infinity-norm gaps ``(N, P)`` between boxes ``a`` ``(N, 4)`` and ``b`` ``(P, 4)`` (0 where they meet).

    >>> box_gaps([[0.0, 1.0, 0.0, 1.0]], [[2.0, 3.0, 0.5, 0.6], [0.5, 0.7, 0.5, 0.7]]).tolist()
    [[1.0, 0.0]]
    """
    a = np.asarray(a, dtype=float).reshape(-1, 4)[:, None, :]
    b = np.asarray(b, dtype=float).reshape(-1, 4)[None, :, :]
    gx = np.maximum(np.maximum(b[..., 0] - a[..., 1], a[..., 0] - b[..., 1]), 0.0)
    gy = np.maximum(np.maximum(b[..., 2] - a[..., 3], a[..., 2] - b[..., 3]), 0.0)
    return np.maximum(gx, gy)


# ------------------------------------------------------------------------------------------------ guard
def moving_allowed(hulls, robot_radius, tubes, person_radius) -> np.ndarray:
    """``(N,)`` bool: robot n's step hull ``hulls[n]`` ``(N, 4)`` keeps a gap of at least
    ``robot_radius[n] + person_radius[p]`` from every tube ``tubes[p]`` ``(P, 4)`` (module docstring)."""
    hulls = np.asarray(hulls, dtype=float).reshape(-1, 4)
    if len(tubes) == 0:
        return np.ones(len(hulls), dtype=bool)
    need = np.asarray(robot_radius, float).reshape(-1, 1) + np.asarray(person_radius, float).reshape(1, -1)
    return np.all(box_gaps(hulls, tubes) >= need - EPS, axis=1)


def cascade(stopped, resting: dict, future: dict, d) -> set:
    """Every robot that must stop once the robots ``stopped`` do (module docstring): ``resting`` maps each id
    to the box ``(4,)`` it rests in, ``future`` each id to its remaining plan rows' hulls ``(n, 4)``, ``d(i, j)``
    the team's separation. Returns the closed set of stopped ids.

    >>> boxes = {"A": [0.0, 0.1, 0.0, 0.1], "B": [1.0, 1.1, 0.0, 0.1], "C": [3.0, 3.1, 0.0, 0.1]}
    >>> future = {"A": [[0.0, 0.1, 0.0, 0.1]], "B": [[0.3, 1.1, 0.0, 0.1]], "C": [[1.2, 3.1, 0.0, 0.1]]}
    >>> sorted(cascade({"A"}, boxes, future, lambda i, j: 0.25))
    ['A', 'B', 'C']
    """
    out = set(stopped)
    todo = list(out)
    while todo:
        i = todo.pop()
        for j, rows in future.items():
            if j in out or len(rows) == 0:
                continue
            if float(box_gaps(resting[i], rows).min()) < d(i, j) - EPS:
                out.add(j)
                todo.append(j)
    return out


# ------------------------------------------------------------------------------- planning against people
class PersonTube:
    """A person's tube as a reservation of ``reservations.game.forbidden_cells`` for the first ``steps`` steps
    of a plan made at time ``t`` (s): at relative step ``k`` the box at ``t + (k + 1) tau``; nothing from
    ``steps`` on (the guard checks each step as it comes)."""

    def __init__(self, centre, error, t_seen, t: float, tau: float, max_speed: float, steps: int):
        self.horizon = int(steps)
        self._boxes = np.concatenate([tube_boxes([centre], [error], [t_seen], t + (k + 1) * tau, max_speed)
                                      for k in range(self.horizon)] + [np.zeros((0, 4))])

    def boxes(self, k: int) -> np.ndarray:
        return self._boxes[k:k + 1] if k < self.horizon else np.zeros((0, 4))


class CellTube:
    """The possible people's cells (one bool mask per step, ``possible_people``) as a reservation of
    ``reservations.game.forbidden_cells``: at relative step ``k`` the boxes of the runs of marked cells of
    ``masks[k]`` along each row; nothing from ``len(masks)`` on."""

    def __init__(self, masks, resolution: float, origin):
        self.horizon = len(masks)
        self._boxes = [row_runs(m, resolution, origin) for m in masks]

    def boxes(self, k: int) -> np.ndarray:
        return self._boxes[k] if k < self.horizon else np.zeros((0, 4))


def row_runs(mask, resolution: float, origin) -> np.ndarray:
    """Boxes ``(n, 4)`` (m) of the runs of marked cells along each row of ``mask``: their union is the mask.

    >>> row_runs(np.array([[0, 1, 1, 0, 1]], bool), 1.0, (0.0, 0.0)).tolist()
    [[1.0, 3.0, 0.0, 1.0], [4.0, 5.0, 0.0, 1.0]]
    """
    m = np.asarray(mask, dtype=np.int8)
    edges = np.diff(np.pad(m, ((0, 0), (1, 1))), axis=1)
    r0, c0 = np.nonzero(edges == 1)
    r1, c1 = np.nonzero(edges == -1)
    ox, oy = float(origin[0]), float(origin[1])
    return np.stack([ox + c0 * resolution, ox + c1 * resolution, oy + r0 * resolution, oy + (r0 + 1) * resolution],
                    axis=1).astype(float).reshape(-1, 4)


def people_reservations(arrays: dict, t: float, tau: float, max_speed: float, steps: int, robot_radius: float):
    """``[(PersonTube, r + R_p)]`` for ``reservations.coordination.plan_robot``'s ``reserved`` list."""
    return [(PersonTube(c, e, ts, t, tau, max_speed, steps), float(robot_radius) + float(rp))
            for c, e, ts, rp in zip(arrays["centre"], arrays["error"], arrays["t"], arrays["radius"])]


def people_record(arrays: dict, assumption, step: int, tau: float, robots) -> dict:
    """``people.json`` of a decision folder: the tracks the plans of ``robots`` were planned against for their
    first ``plan_steps`` steps, and the assumption (README, "People"; ``symexp verify`` re-checks it)."""
    return {"format": "symexp-people/1", "step": int(step), "t": round(step * tau, 9), "tau": float(tau),
            "robots": list(robots), **assumption.to_json(),
            "tracks": [{"id": i, "x": float(c[0]), "y": float(c[1]), "error": float(e), "t": float(ts),
                        "radius": float(r)}
                       for i, c, e, ts, r in zip(arrays["ids"], arrays["centre"], arrays["error"], arrays["t"],
                                                 arrays["radius"])]}


class PeopleWatch:
    """What the planner knows of the people: the team's ``assumption`` (``robots.team.PeopleAssumption``), the
    latest detection of each person (``tracks``), those made at this instant (``current``: their tubes are
    boxes), and the cells an unseen person may stand in now (``unseen``: with ``assume: unobserved`` every open
    cell no robot observes; with ``seen`` the open unobserved cells of the tubes of the people seen before but
    not now, which a box alone would let grow over the whole map)."""

    def __init__(self, assumption):
        self.assumption = assumption
        self.tracks: dict = {}
        self.current: dict = {}
        self.unseen = None  # (known map, bool mask of the cells an unseen person may stand in now) or None
        self._made: dict = {}  # this instant's possible-people masks and reservations, made once

    def update(self, detections, t: float, merged_map, viewpoints, ranges, shrink: int = 1) -> None:
        """This instant's detections (at time ``t``, s) and what the robots observe from ``viewpoints`` (their
        estimates) with their sensor ``ranges`` on ``merged_map`` (``observed_cells``)."""
        self._made = {}
        self.tracks = latest_tracks(self.tracks, detections)
        self.current = {p: d for p, d in self.tracks.items() if d.t >= t - EPS}
        everywhere = self.assumption.assume == "unobserved"
        stale = [d for p, d in self.tracks.items() if p not in self.current]
        if not everywhere and not stale:
            self.unseen = None
            return
        boxes, radii = self.tubes(t)
        occluders = boxes + np.outer(radii, [-1.0, 1.0, -1.0, 1.0])
        observed = observed_cells(merged_map.occ, merged_map.resolution, merged_map.origin, viewpoints, ranges,
                                  occluders, shrink=shrink)
        start = (np.asarray(merged_map.occ) != OCCUPIED) & ~observed
        if not everywhere:
            a = track_arrays({d.person: d for d in stale}, self.assumption.radius)
            start &= box_cells(start.shape, tube_boxes(a["centre"], a["error"], a["t"], t, self.assumption.max_speed),
                               merged_map.resolution, merged_map.origin)
        self.unseen = (merged_map, start)

    def possible(self, steps: int, tau: float) -> np.ndarray:
        """Cells an unseen person's centre may be in ``steps`` sampling periods from now (``possible_people``)."""
        if ("possible", steps) not in self._made:
            known, start = self.unseen
            self._made["possible", steps] = possible_people(known.occ, start, known.resolution,
                                                            self.assumption.max_speed * steps * tau)
        return self._made["possible", steps]

    def arrays(self) -> dict:
        """``track_arrays`` of this instant's tracks (those guarded by their boxes)."""
        return track_arrays(self.current, self.assumption.radius)

    def tubes(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(boxes (P, 4), radii (P,))``: every tracked person's tube at time ``t`` and disc radius."""
        a = self.arrays()
        return tube_boxes(a["centre"], a["error"], a["t"], t, self.assumption.max_speed), a["radius"]

    def clear(self, hulls, robot_radius, t: float, tau: float) -> np.ndarray:
        """``moving_allowed`` against this instant's tubes at ``t`` (the end of the step the hulls cover, one
        period ``tau`` from now), and ``clear_of_cells`` of where an unseen person may be then."""
        boxes, radii = self.tubes(t)
        ok = moving_allowed(hulls, robot_radius, boxes, radii)
        if self.unseen is not None and ok.any():
            known = self.unseen[0]
            ok &= clear_of_cells(hulls, robot_radius, self.possible(1, tau), known.resolution, known.origin,
                                 self.assumption.radius)
        return ok

    def reserved(self, t: float, tau: float, robot_radius: float) -> list:
        """``people_reservations`` for a plan made at ``t``, for the assumption's ``plan_steps``, and where an
        unseen person may be at each of those steps (``CellTube``)."""
        key = ("reserved", float(robot_radius))
        if key not in self._made:
            out = people_reservations(self.arrays(), t, tau, self.assumption.max_speed, self.assumption.plan_steps,
                                      robot_radius)
            if self.unseen is not None and self.assumption.plan_steps:
                known = self.unseen[0]
                masks = [self.possible(k + 1, tau) for k in range(self.assumption.plan_steps)]
                out.append((CellTube(masks, known.resolution, known.origin),
                            float(robot_radius) + self.assumption.radius))
            self._made[key] = out
        return self._made[key]

    def record(self, step: int, tau: float, robots) -> dict:
        return people_record(self.arrays(), self.assumption, step, tau, robots)


# ------------------------------------------------------------------------------------ unobserved space
def observed_cells(occ, resolution: float, origin, viewpoints, ranges, occluders=(), beams: int = 1440,
                   shrink: int = 1) -> np.ndarray:
    """Bool mask (the map's shape) of the free cells some robot observes now: reached by a ray from one of
    ``viewpoints`` ``(n, 2)`` (m) within its range (``ranges`` ``(n,)``, m) before any occupied or unknown
    cell or any of the ``occluders`` boxes ``(K, 4)`` (the detected people), then eroded by ``shrink`` cells
    (a ray grazing a corner, a viewpoint that is only an estimate)."""
    occ = np.asarray(occ)
    blocked = (occ != 0) | box_cells(occ.shape, occluders, resolution, origin)
    marks = np.where(blocked, np.int8(1), np.int8(-1))       # visible_mask collects the "-1" cells a ray enters
    seen = np.zeros(occ.shape, dtype=bool)
    for p, rng in zip(np.asarray(viewpoints, dtype=float).reshape(-1, 2), ranges):
        seen |= visible_mask(marks, resolution, origin, p[None, :], float(rng), beams=beams)
    if shrink > 0:  # walls hide nobody: only the edge towards unobserved open cells shrinks
        wall = occ == OCCUPIED
        seen = ndimage.binary_erosion(seen | wall, np.ones((3, 3), bool), iterations=int(shrink), border_value=0)
        seen &= ~wall
    return seen


def possible_people(occ, start, resolution: float, walk_m: float) -> np.ndarray:
    """Bool mask of the cells a person's centre may be in after walking ``walk_m`` (m) from any cell of
    ``start``: grown by ``ceil(walk_m / res) + 1`` king moves through the non-occupied cells of ``occ`` (a
    person does not walk through a wall)."""
    open_ = np.asarray(occ) != OCCUPIED
    start = np.asarray(start, dtype=bool) & open_
    steps = int(math.ceil(float(walk_m) / resolution)) + 1
    if not start.any():
        return start
    return ndimage.binary_dilation(start, np.ones((3, 3), bool), iterations=steps, mask=open_)


def box_cells(shape, boxes, resolution: float, origin) -> np.ndarray:
    """Bool mask ``shape`` of the cells that meet any of ``boxes`` ``(K, 4)`` (m)."""
    out = np.zeros(shape, dtype=bool)
    for x0, x1, y0, y1 in np.asarray(boxes, dtype=float).reshape(-1, 4):
        c0, c1 = (int(math.floor((v - origin[0]) / resolution)) for v in (x0, x1))
        r0, r1 = (int(math.floor((v - origin[1]) / resolution)) for v in (y0, y1))
        out[max(r0, 0):max(r1 + 1, 0), max(c0, 0):max(c1 + 1, 0)] = True
    return out


def clear_of_cells(hulls, robot_radius, cells, resolution: float, origin, person_radius: float) -> np.ndarray:
    """``(N,)`` bool: hull n ``(N, 4)`` keeps a gap of at least ``robot_radius[n] + person_radius`` from every
    cell of the mask ``cells`` (the possible people). A hull meeting cells at king-move distance ``d`` from the
    nearest marked cell keeps a gap of at least ``(d - 1) res`` from its box."""
    cells = np.asarray(cells, dtype=bool)
    hulls = np.asarray(hulls, dtype=float).reshape(-1, 4)
    if not cells.any():
        return np.ones(len(hulls), dtype=bool)
    need = [int(math.ceil((float(r) + person_radius) / resolution - EPS)) + 1 for r in robot_radius]
    pad = max(need)  # cells beyond the grid hold nobody, but a hull reaching out there may pass marked edge cells
    dist = ndimage.distance_transform_cdt(~np.pad(cells, pad), metric="chessboard")
    rows, cols = dist.shape
    out = np.ones(len(hulls), dtype=bool)
    for n, (x0, x1, y0, y1) in enumerate(hulls):
        c0, c1 = (int(math.floor((v - origin[0]) / resolution)) + pad for v in (x0, x1))
        r0, r1 = (int(math.floor((v - origin[1]) / resolution)) + pad for v in (y0, y1))
        r0, r1, c0, c1 = max(r0, 0), min(r1, rows - 1), max(c0, 0), min(c1, cols - 1)
        if r0 <= r1 and c0 <= c1:
            out[n] = int(dist[r0:r1 + 1, c0:c1 + 1].min()) >= need[n]
    return out
