"""Independent re-check of the people a reservation decision was planned against (issue 24; ``people.json``
beside a decision's ``joint.npz``, written by ``exploration.people_guard.people_record``).

Shares no code with ``exploration.people_guard``. For every robot the record names, every moving row (action
>= 0) of its plan at a relative step ``k < plan_steps`` must keep an infinity-norm gap of at least
``r + R_p`` between its hull and person p's tube at the end of that step, the box
``(x_p, y_p) +- (error_p + max_speed (t + (k + 1) tau - t_p))``, where ``R_p`` is the record's person radius
(at least the assumed one) and ``r`` the robot's radius from the joint file. The stored hulls hold every true
position of the step whenever ``verify.plans`` accepts the file, so a file that passes both never drives a
robot into the tube of a person who respects the bound during those steps.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..robots.robot import robot_config_from_dict
from .controller import Verdict

EPS = 1e-9
KEYS = ("format", "step", "t", "tau", "robots", "max_speed", "radius", "assume", "plan_steps", "tracks")
TRACK_KEYS = ("id", "x", "y", "error", "t", "radius")


def check_record(record, path=None) -> dict:
    """``record`` (the parsed ``people.json``) when it has the form ``symexp-people/1``, else ``InputError``
    naming ``path`` and the key."""
    if not isinstance(record, dict) or record.get("format") != "symexp-people/1":
        raise InputError("expected a symexp-people/1 record", path, "format")
    for key in KEYS:
        if key not in record:
            raise InputError("missing key", path, key)
    for q, track in enumerate(record["tracks"]):
        for key in TRACK_KEYS:
            value = track.get(key) if isinstance(track, dict) else None
            if key != "id" and not isinstance(value, (int, float)):
                raise InputError(f"expected a number, got {value!r}", path, f"tracks[{q}].{key}")
    return record


def verify_people(jp, record) -> Verdict:
    """Re-check a loaded ``formats.plan_file.JointPlans`` against a checked people record (module docstring)."""
    tracks = record["tracks"]
    M, R, steps, tau, t = (float(record[k]) for k in ("max_speed", "radius", "plan_steps", "tau", "t"))
    rows = 0
    for rid in record["robots"]:
        if rid not in jp.ids:
            return Verdict(False, rows, f"the people record names robot {rid}, which the joint file lacks")
        table = jp.table(rid)
        r = float(robot_config_from_dict(table.model).radius)
        for n in np.flatnonzero((table.action >= 0) & (table.k < steps)):
            rows += 1
            x0, x1, y0, y1 = (float(v) for v in table.hull[n])
            end = t + (int(table.k[n]) + 1) * tau
            for p in tracks:
                half = float(p["error"]) + M * max(end - float(p["t"]), 0.0)
                gap = max(p["x"] - half - x1, x0 - p["x"] - half, p["y"] - half - y1, y0 - p["y"] - half, 0.0)
                need = r + max(R, float(p["radius"]))
                if gap < need - EPS:
                    return Verdict(False, rows, f"robot {rid} moves at step {int(table.k[n])} within {gap:.4f} m "
                                                f"of person {p['id']}'s tube (needs {need:g} m)",
                                   {"robot": rid, "k": int(table.k[n]), "person": p["id"], "gap": gap})
    return Verdict(True, rows, f"ok: {rows} moving rows of {len(record['robots'])} robot(s) keep clear of "
                               f"{len(tracks)} person tube(s) for {int(steps)} steps")
