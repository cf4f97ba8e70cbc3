"""Which targets a robot tries, best first (paper section III-A's targets, chosen for the team by information
gain per time; README, "Exploration episodes").

``rank_targets`` scores the safe frontier targets of the SFTD (``targets.sftd``) by the unknown cells a scan
from the target could reveal (``maps.gain``) over the time to get there: the footprint geodesic at the robot's
pace (seconds per metre: what its certified plans have taken so far in the worst case, its top speed until it
has driven), the turn towards it for a robot with a heading (``turn_time``), and a fixed cost per decision. Targets are assigned **for the team** (``assign``): the robots that are still driving
take part with their current target as start and their time left to it, the best (robot, target) pair goes
first and claims what a scan from its target will see, and the deciding robot keeps only what no other robot
gets sooner, so two robots do not head for the same unknown region and a far robot does not cross the map for
what a near one will see. A target farther than ``max_target_m`` is reached through a *transit* target on its
path (``transit_target``), so every synthesis stays local; where no safe frontier target fits, the robot
*visits* the nearest frontier (``visit_target``). Targets from which no line of sight reaches an unknown cell
are *blind*: the caller exhausts their unknown cells."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..maps.footprint import footprint_halfwidth
from ..maps.frontiers import frontier_clusters
from ..maps.gain import visible_mask, visible_unknown
from ..maps.geodesic import geodesic_from, path_to

HEADING_BONUS = 1.5   # score factor of a target within 1 m of where the robot is already heading (no dithering)


@dataclass(frozen=True)
class Teammate:
    """Another robot as the team assignment sees it: where it will decide next (``start``, world metres: its
    current target's centre, or where it stands), in how many seconds (``delay_s``), its geodesic distance
    field from there (metres, on the known map) and its pace (seconds per metre)."""

    start: tuple
    delay_s: float
    dist: np.ndarray
    pace: float


def top_speed(robot) -> float:
    """The robot's top speed (m/s) from its input grid: the largest speed component."""
    inputs = np.asarray(robot.inputs, dtype=float)
    cols = [q for q, name in enumerate(robot.model.input_names) if name.startswith("v")]
    return max(float(np.abs(inputs[:, cols]).max()) if cols else 0.0, 0.05)


def rank_targets(entry, known, state, targets, params, rule, claimed_centres=(), avoid_windows=(), teammates=(),
                 goal=None, pace=None):
    """``(targets to try, blind)`` for robot ``entry`` (a ``robots.team.RobotEntry``) standing in ``state`` on
    the known map: ``targets`` are its ``targets.json`` entries (its submap's, best SFTD rank first),
    ``claimed_centres`` the centres other robots are driving to and ``avoid_windows`` their frontier windows
    (a visit keeps out of them), ``teammates`` the ``Teammate`` robots the assignment weighs against (module
    docstring), ``goal`` the far target the robot is heading for (or None), ``pace`` its seconds per metre
    (default: its top speed's). ``rule``: the team's stopping rule
    (``maps.completion.StoppingRule``): a target whose scan would reveal no more than ``min_gain_m2`` of what
    no other robot claims is not worth driving to, and a visit only goes to a frontier cluster at least
    ``min_frontier_m`` long, so the planner does not chase what the rule says is done (chasing such remnants
    kept nav2_warehouse open to 1200 s instead of complete at 648 s). A robot with a localization error that
    has nothing else (no such target, no visit) still takes the small ones: its scans certify free space only
    near it and leave small unknown pockets everywhere, so every target's gain is small while the rule,
    measuring a cluster's gain from viewpoints on it, still says open (it would idle from the first step).
    ``params``: ``candidates``, ``max_target_m``, ``gain_range_m``, ``decision_cost_s``. Each candidate is a
    dict with ``label``, ``rank``, ``box`` (xmin, xmax, ymin, ymax), ``T``, ``S``, ``F``, ``geodesic_m``,
    ``gain``; transit and visit candidates have no ``S``."""

    dist = geodesic_from(known, entry.radius, np.asarray(state)[None, :2])
    items = _reachable(known, dist, state, targets)
    for it in items:
        it["turn_s"] = turn_time(entry.robot, known, state, dist, it["rc"])
    blind = []
    reach = min(float(entry.robot.sensor.range), params["gain_range_m"])
    if items:
        occ, res = np.asarray(known.occ), known.resolution
        centers = np.array([it["center"] for it in items])
        seen = visible_unknown(occ, res, known.origin, centers, reach)
        blind = [it["F"] for it, g in zip(items, seen) if g == 0]
        items = [it for it, g in zip(items, seen) if g > 0]
        claimed = visible_mask(occ, res, known.origin, np.array(claimed_centres).reshape(-1, 2), reach)
        pace = 1.0 / top_speed(entry.robot) if pace is None else pace
        items = assign(known, items, claimed, reach, pace, teammates, params["decision_cost_s"], goal)
    out = _with_transits(entry, known, dist, [it for it in items if it["gain"] * known.resolution ** 2
                                              > rule.min_gain_m2], params)
    if not out:
        # stand where the robot's whole cell is clear, not just its centre: a controller can hold there
        slack = min(float(np.max(entry.robot.eta[:2])), 0.05)  # half a coarse cell: refinement does the rest
        slack += float(np.max(entry.robot.localization_error[:2]))  # where the true position may be
        visit = visit_target(entry, known, geodesic_from(known, entry.radius + slack, np.asarray(state)[None, :2]),
                             slack, avoid_windows, rule.min_frontier_m)
        if visit is not None:
            x0, x1, y0, y1 = visit["box"]
            centre = np.array([[0.5 * (x0 + x1), 0.5 * (y0 + y1)]])
            seen = visible_unknown(np.asarray(known.occ), known.resolution, known.origin, centre, reach)[0]
            if seen * known.resolution ** 2 > rule.min_gain_m2:
                far = np.isfinite(dist[visit["rc"]]) and visit["geodesic_m"] > params["max_target_m"]
                out.extend(_with_transits(entry, known, dist, [visit], params) if far else [visit])  # local too
            else:
                blind.append(visit["F"])
    if not out and entry.robot.localization_error.any():
        out = _with_transits(entry, known, dist, items, params)
    return out, blind


def _with_transits(entry, known, dist, items, params) -> list[dict]:
    """The first ``candidates`` of ``items``, a target farther than ``max_target_m`` replaced by transit
    targets on its path (only for the first such target)."""
    out = []
    for it in items[: params["candidates"]]:
        if it["geodesic_m"] <= params["max_target_m"]:
            out.append(it)
        elif not any(o.get("towards") is not None for o in out):
            # a long hop at the coarse quantization, else a short one that may refine (narrow passages)
            out.append({**transit_target(entry, known, dist, it, 0.8 * params["max_target_m"]), "refine": False})
            out.append(transit_target(entry, known, dist, it, 0.4 * params["max_target_m"]))
    return out


def _reachable(known, dist, state, targets) -> list[dict]:
    """The targets the robot's footprint can reach and does not stand in, as candidate dicts."""
    res, (ox, oy) = known.resolution, known.origin
    items = []
    for t in targets:
        cx, cy = t["center"]
        r, c = int(np.floor((cy - oy) / res)), int(np.floor((cx - ox) / res))
        if not (0 <= r < dist.shape[0] and 0 <= c < dist.shape[1]) or not np.isfinite(dist[r, c]):
            continue
        (x0, y0), (x1, y1) = t["T"]
        if x0 <= state[0] <= x1 and y0 <= state[1] <= y1:
            continue  # standing in it already: nothing to drive to
        items.append({"label": f"rank {t['rank']}", "rank": int(t["rank"]), "box": (x0, x1, y0, y1),
                      "T": t["T"], "S": t["S"], "F": t["F"], "geodesic_m": float(dist[r, c]), "rc": (r, c),
                      "center": (float(cx), float(cy))})
    return items


def assign(known, items, claimed, reach, pace, teammates, decision_cost_s, goal=None) -> list[dict]:
    """The deciding robot's candidates, best first, after a greedy team assignment by information gain per
    time (module docstring): repeatedly the (robot, target) pair of best score ``gain / (delay + geodesic *
    pace + decision_cost_s)`` is assigned and its scan claims what it will see; a teammate's target is gone
    for the deciding robot, whose own list is ranked by the gains left when it is served. Each returned item
    gets ``gain`` (cells) and ``score``."""
    occ, res = np.asarray(known.occ), known.resolution
    centers = np.array([it["center"] for it in items]).reshape(-1, 2)
    cells = np.array([it["rc"] for it in items], dtype=np.int64).reshape(-1, 2)
    own_time = np.array([it["geodesic_m"] * pace + it.get("turn_s", 0.0) for it in items]) + decision_cost_s
    times = [own_time]
    for mate in teammates:
        d = mate.dist[cells[:, 0], cells[:, 1]] if len(cells) else np.zeros(0)
        times.append(np.where(np.isfinite(d), mate.delay_s + d * mate.pace + decision_cost_s, np.inf))
    bonus = np.ones(len(items))
    if goal is not None:
        bonus[np.abs(centers - np.asarray(goal, float)).max(axis=1) < 1.0] = HEADING_BONUS
    claimed = claimed.copy()
    free_robots = set(range(1, len(times)))
    left = np.ones(len(items), dtype=bool)
    while left.any():
        gains = np.zeros(len(items))
        gains[left] = visible_unknown(occ, res, known.origin, centers[left], reach, claimed=claimed)
        scores = np.stack([gains / t for t in times]) * bonus[None, :]
        scores[:, ~left] = -1.0
        for r in set(range(1, len(times))) - free_robots:
            scores[r] = -1.0
        r, q = np.unravel_index(int(np.argmax(scores)), scores.shape)
        if r == 0 or scores[r, q] <= 0:
            break
        free_robots.discard(r)  # a teammate takes q: it is not the deciding robot's
        left[q] = False
        claimed |= visible_mask(occ, res, known.origin, centers[q][None, :], reach)
    out = []
    for q in np.flatnonzero(left):
        if gains[q] > 0:
            out.append({**items[q], "gain": int(gains[q]), "score": float(gains[q] / own_time[q] * bonus[q])})
    out.sort(key=lambda it: (-it["score"], it["geodesic_m"], it["rank"]))
    return out


def turn_time(robot, known, state, dist, rc, ahead_m: float = 0.5) -> float:
    """Seconds a robot with a heading needs to turn towards the footprint geodesic path to the cell ``rc``
    (its direction ``ahead_m`` along), at its largest turn rate; 0 for a robot without a heading. A slow
    turner (R1 turns at most 0.11 rad/s) thus prefers targets ahead of it."""
    names = robot.model.input_names
    if "omega" not in names or len(state) < 3:
        return 0.0
    cells = path_to(dist, rc)
    if len(cells) < 2:
        return 0.0
    along = dist[cells[:, 0], cells[:, 1]]
    q = min(int(np.searchsorted(along, ahead_m)), len(cells) - 1)
    px, py = known.cell_center(cells[q, 0], cells[q, 1])
    turn = abs((math.atan2(py - state[1], px - state[0]) - state[2] + math.pi) % (2 * math.pi) - math.pi)
    rate = float(np.abs(np.asarray(robot.inputs, dtype=float)[:, names.index("omega")]).max())
    return turn / rate if rate > 0 else 0.0


def transit_target(entry, known, dist, far, along_m: float) -> dict:
    """A transit target on the footprint geodesic towards ``far``, ``along_m`` metres along: a box two position
    cells wide each side of the path point (a waypoint needs no more precision)."""

    cells = path_to(dist, far["rc"])
    along = dist[cells[:, 0], cells[:, 1]]
    q = int(np.searchsorted(along, along_m))
    q = min(max(q, 1), len(cells) - 1)
    px, py = known.cell_center(cells[q, 0], cells[q, 1])
    # the target cells must hold the robot's true position: the box grows by its localization error
    w = max(2.0 * float(np.max(entry.robot.eta[:2])), 0.1) + float(np.max(entry.robot.localization_error[:2]))
    return {"label": f"transit towards {far['label']}", "rank": None,
            "box": (float(px) - w, float(px) + w, float(py) - w, float(py) + w),
            "T": [[float(px) - w, float(py) - w], [float(px) + w, float(py) + w]], "S": None, "F": None,
            "geodesic_m": float(along[q]), "towards": far["center"]}


def visit_target(entry, known, dist, slack, avoid_windows=(), min_frontier_m: float = 0.0):
    """Where no safe frontier target fits (the paper's target structure needs more room than there is), a
    *visit*: the footprint cell nearest (by footprint geodesic ``dist``) to a reachable frontier cell of a
    cluster at least ``min_frontier_m`` long, outside the frontier windows ``avoid_windows`` (other robots'
    ``F``, ``[[x0, y0], [x1, y1]]``), to stand in and scan. Its unknown cells left unseen afterwards are
    exhausted, like a target's frontier window."""

    occ = np.asarray(known.occ)
    front = np.zeros(occ.shape, dtype=bool)
    for cl in frontier_clusters(occ, max(1, int(np.ceil(min_frontier_m / known.resolution - 1e-9)))):
        front[cl[:, 0], cl[:, 1]] = True
    for (x0, y0), (x1, y1) in avoid_windows:  # not where another robot is going
        r0, c0 = known.cell_of(x0, y0)
        r1, c1 = known.cell_of(x1, y1)
        front[max(int(r0), 0):max(int(r1) + 1, 0), max(int(c0), 0):max(int(c1) + 1, 0)] = False
    if not front.any():
        return None
    w = slack
    h = footprint_halfwidth(entry.radius + w, known.resolution) + 1
    near = ndimage.minimum_filter(np.where(np.isfinite(dist), dist, np.inf), size=2 * h + 1, mode="constant",
                                  cval=np.inf)
    score = np.where(front, near, np.inf)
    if not np.isfinite(score).any():
        return None
    fr, fc = np.unravel_index(int(np.argmin(score)), score.shape)
    r0, r1 = max(fr - h, 0), min(fr + h + 1, occ.shape[0])
    c0, c1 = max(fc - h, 0), min(fc + h + 1, occ.shape[1])
    win = dist[r0:r1, c0:c1]
    wr, wc = np.unravel_index(int(np.argmin(np.where(np.isfinite(win), win, np.inf))), win.shape)
    px, py = known.cell_center(r0 + wr, c0 + wc)
    fx, fy = known.cell_center(fr, fc)
    w *= 1.5
    reach = entry.radius + w + 2 * known.resolution
    return {"label": "visit a frontier", "rank": None, "rc": (int(r0 + wr), int(c0 + wc)),
            "center": (float(px), float(py)), "box": (float(px) - w, float(px) + w, float(py) - w, float(py) + w),
            "T": [[float(px) - w, float(py) - w], [float(px) + w, float(py) + w]], "S": None,
            "F": [[float(fx) - reach, float(fy) - reach], [float(fx) + reach, float(fy) + reach]],
            "geodesic_m": float(score[fr, fc])}
