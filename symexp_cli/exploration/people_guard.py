"""Passive safety among people (issue 24; beyond the paper, which names dynamic environments as future work,
section V): the people's tubes, the guard that stops a robot whose next step could meet one, and the cascade
that keeps the reservations sound when a robot stops off its plan.

**Assumption** (the team file's ``people`` block, ``robots.team.PeopleAssumption``): no person walks faster
than ``M = max_speed`` or is wider than a disc of ``R = radius`` (a detection's own radius counts when larger).

**Tubes.** The planner keeps the latest detection of each person id (``latest_tracks``). Person p, detected at
``q_p`` at time ``t_p`` with error bound ``n_p`` (``sim.interface.Detection``, infinity norm), is at time
``t >= t_p`` inside the box ``q_p +- (n_p + M (t - t_p))`` (``tube_boxes``): a person within the bound cannot
leave it, and the box only grows with ``t``, so the box at ``t_{k+1}`` holds the person over ``[t_k, t_{k+1}]``.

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
observes now (``observed_cells``) may hold a person who was never seen: for the guard it is one more tube, the
cell grown by ``M tau`` at ``t_{k+1}``. ``seen`` guards only against people the team has detected (and who
respect the bound); a person who steps out of unobserved space next to a robot is not covered by it.
"""

from __future__ import annotations

import numpy as np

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
    """What the planner knows of the people: the team's ``assumption`` (``robots.team.PeopleAssumption``) and
    the latest detection of each person (``update`` with each instant's detections)."""

    def __init__(self, assumption):
        self.assumption = assumption
        self.tracks: dict = {}

    def update(self, detections) -> None:
        self.tracks = latest_tracks(self.tracks, detections)

    def arrays(self) -> dict:
        return track_arrays(self.tracks, self.assumption.radius)

    def tubes(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(boxes (P, 4), radii (P,))``: every tracked person's tube at time ``t`` and disc radius."""
        a = self.arrays()
        return tube_boxes(a["centre"], a["error"], a["t"], t, self.assumption.max_speed), a["radius"]

    def clear(self, hulls, robot_radius, t: float) -> np.ndarray:
        """``moving_allowed`` against the tubes at ``t`` (the end of the step the hulls cover)."""
        boxes, radii = self.tubes(t)
        return moving_allowed(hulls, robot_radius, boxes, radii)

    def reserved(self, t: float, tau: float, robot_radius: float) -> list:
        """``people_reservations`` for a plan made at ``t``, for the assumption's ``plan_steps``."""
        return people_reservations(self.arrays(), t, tau, self.assumption.max_speed, self.assumption.plan_steps,
                                   robot_radius)

    def record(self, step: int, tau: float, robots) -> dict:
        return people_record(self.arrays(), self.assumption, step, tau, robots)
