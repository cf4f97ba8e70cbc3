"""Making way when a robot has a reach controller but no plan against the others' reservations (beyond the
paper; README, "Exploration episodes").

Two moves, tried in turn by the planner (``exploration.reservation_planner``), each only ever adding plans
that keep ``d_ij`` from every other plan (``reservations.coordination.plan_robot``):

* ``plan_with_yield``: the robot is planned first and the robots that are still driving are re-planned after
  it, to their same targets (one of them, else all of them in turn: the earlier plans give way);
* ``make_way``: robots that stand idle in the way are sent, each in turn, to a free spot 0.8 to 2.5 m away
  along their own footprint geodesic and off the robot's footprint path; then the robot is planned against
  that."""

from __future__ import annotations

import time

import numpy as np

from ..maps.geodesic import geodesic_from, path_to
from ..reservations.coordination import cell_box, plan_robot


def plan_with_yield(team, rid, base, states, known, others, bases, first_speed, deadline, controller_for,
                    fresh=None, people=lambda robot_id: [], cache=None):
    """``(plan of rid, {other: its new plan}, {other: its new controller})`` with robots that are still driving
    re-planned after ``rid``, or ``(None, {}, {})``: first one of them (the longest plan first), then all of
    them in turn. ``others``: ``{id: plan}`` re-based to now; ``bases``: ``{id: reach controller}``. A
    re-planned robot gets a controller for its same target made on this decision's map (``controller_for``,
    as ``make_way``'s), so the decision replays from its own files; ``fresh`` (a dict) keeps them between the
    calls of one decision. ``people(id)``: more reservations a robot's plan must respect (the people's tubes,
    ``people_guard.PeopleWatch.reserved``); ``cache``: ``plan_robot``'s."""

    lo, hi = base.grid.lower[:2], base.grid.upper[:2]

    def in_reach(o) -> bool:
        """Whether a hull of ``o``'s tube comes within ``d_ij`` of ``rid``'s grid: re-planning a robot whose
        tube stays farther away frees none of ``rid``'s cells, so only these may give way."""
        h, d = others[o].hull, team.d_ij(rid, o)
        return bool(((h[:, 0] <= hi[0] + d) & (h[:, 1] >= lo[0] - d) & (h[:, 2] <= hi[1] + d)
                     & (h[:, 3] >= lo[1] - d)).any())

    driving = sorted((o for o in others if others[o].horizon > 0 and o in bases and in_reach(o)),
                     key=lambda o: -others[o].horizon)
    fresh = {} if fresh is None else fresh
    for group in [[o] for o in driving] + ([driving] if len(driving) > 1 else []):
        if _past(deadline):
            break
        rest = {o: p for o, p in others.items() if o not in group}
        mine, _ = plan_robot(rid, base, states[rid], known,
                             [(p, team.d_ij(rid, o)) for o, p in rest.items()] + people(rid), first_speed,
                             deadline=deadline, cache=cache,
                             step0=[(_cell_box(team, bases, o, states), team.d_ij(rid, o)) for o in group])
        if mine is None:
            continue
        made = {rid: mine}
        for q, other in enumerate(group):
            if _past(deadline):
                break
            if other not in fresh:
                fresh[other] = controller_for(team.entry(other).robot, known, states[other], bases[other].target)[0]
            if fresh[other] is None:
                break
            against = [(p, team.d_ij(other, o)) for o, p in {**rest, **made}.items()] + people(other)
            later = [(_cell_box(team, bases, o, states), team.d_ij(other, o)) for o in group[q + 1:]]
            theirs, _ = plan_robot(other, fresh[other], states[other], known, against, None, deadline=deadline,
                                   step0=later, cache=cache)
            if theirs is None:
                break
            made[other] = theirs
        else:
            mine = made.pop(rid)
            return mine, made, {o: fresh[o] for o in made}
    return None, {}, {}


def _past(deadline) -> bool:
    """Whether the decision's wall-time budget (``time.monotonic()``; None: none) is spent."""
    return deadline is not None and time.monotonic() > deadline


def _cell_box(team, bases, rid, states) -> tuple:
    """Where robot ``rid`` may truly be: its cell on its controller's grid, grown by its localization error."""
    return cell_box(bases[rid].grid, states[rid], team.entry(rid).robot.localization_error)


def make_way(team, rid, base, box, states, known, others, busy, first_speed, deadline, controller_for,
             trace=lambda message: None, people=lambda robot_id: [], cache=None):
    """Send an idle robot in the way aside (module docstring). ``busy``: ids of robots that have a target;
    ``controller_for(robot, known, state, box) -> (controller or None, eta)`` synthesizes a spot's controller;
    ``people`` and ``cache`` as ``plan_with_yield``'s.
    Returns ``(plan of rid, {other: its plan}, {other: (its controller, its spot box)})`` or
    ``(None, {}, {})``."""

    me = team.entry(rid)
    dist = geodesic_from(known, me.radius, np.asarray(states[rid])[None, :2])
    goal = known.cell_of(0.5 * (box[0] + box[1]), 0.5 * (box[2] + box[3]))
    path = path_to(dist, (int(goal[0]), int(goal[1])))
    if not len(path):
        return None, {}, {}
    px, py = known.cell_center(path[:, 0], path[:, 1])
    path_xy = np.stack([px, py], axis=1)
    for other in sorted(others, key=lambda o: np.abs(path_xy - states[o][:2]).max(axis=1).min()):
        if others[other].horizon != 0 or other in busy:
            trace(f"make_way: {other} is busy (horizon {others[other].horizon})")
            continue
        entry = team.entry(other)
        gap = team.d_ij(rid, other) + 2 * float(np.max(entry.robot.eta[:2])) + 0.1
        if np.abs(path_xy - states[other][:2]).max(axis=1).min() > gap + 1.0:
            trace(f"make_way: {other} is not near the path")
            continue
        for spot in _spots(known, entry, states[other], path_xy, gap, trace):
            if _past(deadline):
                return None, {}, {}
            spot_base, _ = controller_for(entry.robot, known, states[other], spot)
            if spot_base is None:
                trace(f"make_way: {other} cannot reach {spot}")
                continue
            rest = {o: p for o, p in others.items() if o != other}
            moved, _ = plan_robot(other, spot_base, states[other], known,
                                  [(p, team.d_ij(other, o)) for o, p in rest.items()] + people(other), None,
                                  deadline=deadline, cache=cache)
            if moved is None:
                trace(f"make_way: no plan for {other} to {spot}")
                continue
            against = [(p, team.d_ij(rid, o)) for o, p in rest.items()] + [(moved, team.d_ij(rid, other))] + people(rid)
            mine, _ = plan_robot(rid, base, states[rid], known, against, first_speed, deadline=deadline, cache=cache)
            trace(f"make_way: {rid} after {other} moved to {spot}: {mine is not None}")
            if mine is not None:
                return mine, {other: moved}, {other: (spot_base, spot)}
    return None, {}, {}


def _spots(known, entry, state, path_xy, gap, trace) -> list[tuple]:
    """Up to three spot boxes for ``entry``'s robot, nearest first: 0.8 to 2.5 m along its own footprint
    geodesic (with a cell of slack) and farther than ``gap`` from the path ``path_xy``."""
    slack = float(np.max(entry.robot.eta[:2]))
    dj = geodesic_from(known, entry.radius + slack, np.asarray(state)[None, :2])
    X, Y = known.cell_centers()
    ok = np.isfinite(dj) & (dj >= 0.8) & (dj <= 2.5)
    if not ok.any():
        trace(f"make_way: {entry.id} cannot move 0.8 m")
        return []
    rr, cc = np.nonzero(ok)
    pts = np.stack([X[rr, cc], Y[rr, cc]], axis=1)
    far = np.array([np.abs(path_xy - p).max(axis=1).min() > gap for p in pts])
    if not far.any():
        trace(f"make_way: no spot for {entry.id} off the path ({len(pts)} spots)")
        return []
    w = 1.5 * slack
    return [(float(x) - w, float(x) + w, float(y) - w, float(y) + w)
            for x, y in pts[far][np.argsort(dj[rr, cc][far])[:3]]]
