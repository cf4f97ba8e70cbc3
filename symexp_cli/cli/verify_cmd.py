"""`symexp verify`: the independent re-check of a controller file (library: ``verify.controller``,
``verify.joint``, ``verify.plans``)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import InputError, SymexpFailure
from .common import emit_json, json_option, log


@click.command()
@click.argument("controller_path", metavar="CTRL.npz", type=click.Path(dir_okay=False))
@click.option("--map", "map_path", required=True, type=click.Path(dir_okay=False), help="The map it was made for.")
@click.option("--robot", "robot_path", type=click.Path(dir_okay=False),
              help="Certify against this robot file (dynamics, radius, disturbance, inputs, sampling time).")
@click.option("--target", help="Certify that the controller reaches this box XMIN,XMAX,YMIN,YMAX (metres).")
@click.option("--team", "team_path", type=click.Path(dir_okay=False),
              help="Joint controllers: check against this team's robots, d_ij and gamma; per-robot "
                   "controllers: certify against the team's robot --id.")
@click.option("--id", "robot_id", help="With --team and a per-robot controller: which robot of the team.")
@click.option("--intersample/--no-intersample", "require_intersample", default=True, show_default=True,
              help="With a specification: require inter-sample safety (--no-intersample accepts the "
                   "paper's sampling-instant semantics).")
@click.option("--people", "people_path", type=click.Path(dir_okay=False),
              help="Reservation joint files: also re-check that the plans keep clear of the people tubes this "
                   "people.json records (default: the people.json beside the joint file, if there is one).")
@json_option
def verify(controller_path, map_path, robot_path, target, team_path, robot_id, require_intersample, people_path,
           as_json):
    """Re-check every guarantee of a controller file, independently of synthesis.

    Exit 0 if every cell of the winning domain is obstacle-free, its stored input is admissible, and every
    successor (recomputed cell by cell with the verifier's own reach boxes) lies in the domain with a smaller
    value; exit 1 with the first counterexample otherwise. With --robot (or --team and --id) and --target it
    certifies the user's specification: a file whose stored model or target is weaker than the user's
    (smaller radius or disturbance, other dynamics, wider target, inter-sample safety off) is rejected.
    Without a specification the file is only checked against itself ("self-consistent only"). A joint
    controller from `symexp compose` is re-checked by `verify_joint` (separation of every pair with the file's
    d_ij; with --team the file's d_ij must be at least the team's); with --people (or a people.json beside
    it, as in a decision folder of an episode with people) also that every plan it records as planned
    against the people keeps clear of their tubes.

    \b
      $ symexp verify R1.npz --map maps/arena_blocks/arena_blocks.yaml \\
          --robot configs/robots/r1_unicycle.yaml --target 5.0,5.6,0.4,1.0 && echo certified
      $ symexp verify R2.npz --map map.npz --team configs/teams/paper3.yaml --id R2
      $ symexp verify joint.npz --map map.npz --team configs/teams/paper3.yaml
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..config import parse_numbers
    from ..fileio import read_npz
    from ..maps.map_files import load_map
    from ..symbolic.controller_files import read_controller
    from ..verify.controller import Specification, verify_controller
    from ..verify.files import is_joint, naming, read_joint

    data = read_npz(controller_path)
    box = None
    if target is not None:
        box = tuple(parse_numbers(target, "--target", (4,)))
        if box[1] <= box[0] or box[3] <= box[2]:
            raise click.BadParameter("need XMIN < XMAX and YMIN < YMAX", param_hint="--target")
    if is_joint(data):
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..robots.team import load_team

        if robot_path or robot_id or box is not None:
            raise click.UsageError("a joint controller is certified against --team only (no --robot, --id, "
                                   "--target)")
        joint, check = read_joint(data, controller_path)
        occ_map, team = load_map(map_path), load_team(team_path) if team_path else None
        record = _people_record(controller_path, people_path, joint)
        with naming(controller_path):
            verdict = check(joint, occ_map, team)
        if verdict.ok and record is not None:
            # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
            from ..verify.people import verify_people

            verdict = verify_people(joint, record)
        _report_verdict(controller_path, verdict, as_json, {"source": str(team_path)} if team_path else None)
        return
    if people_path:
        raise click.UsageError("--people applies to reservation joint files (symexp-joint/2) only")
    ctrl, _ = read_controller(controller_path, data)
    spec = None
    if robot_path and team_path:
        raise click.UsageError("give --robot or --team with --id, not both")
    if team_path:
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..robots.team import load_team

        if not robot_id:
            raise click.UsageError("--team with a per-robot controller needs --id")
        team = load_team(team_path)
        if robot_id not in team.ids:
            raise InputError(f"no robot {robot_id!r} in the team {team.ids}", team_path, "robots")
        spec = Specification(team.entry(robot_id).robot, box, require_intersample, f"{team_path} {robot_id}")
    elif robot_path:
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..robots.robot import load_robot

        spec = Specification(load_robot(robot_path), box, require_intersample, str(robot_path))
    elif robot_id:
        raise click.UsageError("--id needs --team")
    elif box is not None:
        raise click.UsageError("--target needs --robot (or --team and --id): a target alone is no specification")
    occ_map = load_map(map_path)
    verdict = verify_controller(ctrl, occ_map, spec=spec)
    _report_verdict(controller_path, verdict, as_json, verdict.specification)


def _people_record(controller_path, people_path, joint):
    """The checked people record for a reservation joint file: ``--people``, else a ``people.json`` beside
    the joint file; None when there is none. ``--people`` with another kind of file is a usage error."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..fileio import read_json
    from ..formats.plan_file import JointPlans
    from ..verify.people import check_record

    if not isinstance(joint, JointPlans):
        if people_path:
            raise click.UsageError("--people applies to reservation joint files (symexp-joint/2) only")
        return None
    path = Path(people_path) if people_path else Path(controller_path).with_name("people.json")
    if not people_path and not path.is_file():
        return None
    return check_record(read_json(path), path)


def _report_verdict(controller_path, verdict, as_json: bool, specification: dict | None = None) -> None:
    """Print a verification verdict (one JSON line with --json) and exit 1 on a counterexample. The
    specification certified is printed with it; without one the verdict is "self-consistent only"."""
    certified = ("self-consistent only (no specification given: checked against the model and target the "
                 "file stores)" if specification is None else
                 "certified against " + ", ".join(f"{k} {v}" for k, v in specification.items() if v is not None))
    if as_json:
        emit_json({"ok": verdict.ok, "checked_cells": verdict.checked_cells, "message": verdict.message,
                   "counterexample": verdict.counterexample, "specification": specification,
                   "self_consistent_only": specification is None})
    if not verdict.ok:
        raise SymexpFailure(f"{controller_path}: {verdict.message}")
    if not as_json:
        log(f"{controller_path}: {verdict.message}; {certified}")
