"""The compose stage over files (``symexp compose``, paper III-C and III-D): the CTRL arguments matched to the
team's robots, the planning of ``--coordination reservations`` (``reservations.coordination.plan_team``), and the summary
line of either coordination (``--coordination paper``: ``composition.compose.compose``).

The summaries are what ``compose --json`` prints: one JSON object per run, ``output`` first.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..symbolic.controller_files import controller_from_file
from .coordination import plan_team
from .tubes import plans_to_arrays


def reservation_bases(controllers, team, occ_map, reserved: dict, reserved_path=None) -> dict:
    """``{id: ReachController}`` of the CTRL arguments (``ID=path``, or a file named ``<id>.npz``), each
    made for ``occ_map``; every robot of ``team`` needs a controller or a plan in ``reserved``, not both."""

    bases = {}
    for spec in controllers:
        head, sep, tail = str(spec).partition("=")
        path = tail if sep else head
        ctrl = controller_from_file(path)
        rid = head if sep else Path(path).stem
        if rid not in team.ids:
            raise InputError(f"robot id {rid!r} is not in the team {team.ids} (name the file <id>.npz or give "
                             "ID=path)", path)
        if ctrl.map_digest != occ_map.digest:
            raise InputError(f"controller made for map {ctrl.map_digest[:12]}, the map given is "
                             f"{occ_map.digest[:12]}", path)
        bases[rid] = ctrl
    for rid in reserved:
        if rid in bases:
            raise InputError(f"robot {rid} is both reserved and to be planned", reserved_path)
    missing = [r for r in team.ids if r not in bases and r not in reserved]
    if missing:
        raise InputError(f"no controller or reserved plan for robot(s) {missing}")
    return bases


def plan_reservations(bases: dict, team, poses: dict, occ_map, reserved: dict, order=None, max_wall=None,
                      first_speed=None, log=None, started: float | None = None) -> tuple[dict, dict]:
    """Plan the robots of ``bases`` against ``reserved`` and each other (``reservations.coordination.plan_team``).
    ``first_speed``: the first-step speed bound of every robot (a number), or ``{id: bound}`` (None: free).

    Returns ``(arrays, summary)``: the arrays of the symexp-joint/2 file (``formats.plan_file``) holding every robot's
    plan, reserved ones included, and the summary line without ``output``. ``compose_s`` counts from
    ``started`` (a ``time.perf_counter()``; default: now), so a caller can include its reading of the files."""

    t0 = time.perf_counter() if started is None else started
    plans, stats = plan_team(bases, team, poses, occ_map, reserved=reserved, order=order, max_wall=max_wall,
                             first_speed=first_speed if isinstance(first_speed, dict)
                             else {r: first_speed for r in bases}, log=log)
    ids = list(team.ids)
    everyone = {**reserved, **plans}
    d = np.array([[0.0 if a == b else team.d_ij(a, b) for b in ids] for a in ids])
    stats["compose_s"] = round(time.perf_counter() - t0, 4)
    arrays = plans_to_arrays(everyone, d, ids, list(reserved) + stats["order"], occ_map.digest, stats)
    summary = {"ids": ids, "order": stats["order"], "coordination": "reservations",
               "modes": {r: p.mode for r, p in plans.items()},
               "horizons": {r: p.horizon for r, p in everyone.items()},
               "rows": {r: int(len(p.k)) for r, p in everyone.items()}, "compose_s": stats["compose_s"],
               "attempts": len(stats["attempts"])}
    return arrays, summary


def composition_summary(comp) -> dict:
    """The summary line (without ``output``) of a ``composition.compose.Composition`` (``--coordination paper``)."""
    stats = comp.stats
    return {"ids": comp.ids, "groups": stats["decoupling"], "ranks": stats["ranks"], "wait": stats["moves"]["wait"],
            "start_value": stats["start_value"], "explored_states": stats["explored_states"],
            "stored_states": stats["stored_states"], "compose_s": stats["compose_s"],
            "peak_rss_mb": stats["peak_rss_mb"],
            "joint": [{k: g[k] for k in ("robots", "explored_states", "stored_states", "value", "order")}
                      for g in stats["groups"]]}
