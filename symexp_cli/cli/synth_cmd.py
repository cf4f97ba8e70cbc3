"""`symexp synth` and `symexp verify`: per-robot reach controllers and their independent re-check."""

from __future__ import annotations

import contextlib
import json

import click

from ..errors import InputError, SymexpFailure
from .common import emit_json, json_option, log, progress_callback


def _floats(text: str, name: str, counts: tuple[int, ...], **rules) -> list[float]:
    from ..config import parse_numbers

    return parse_numbers(text, name, counts, **rules)


def read_targets_json(path) -> dict:
    """targets.json from a file, or from stdin when ``path`` is '-' (read directly: no temporary file)."""
    if str(path) != "-":
        from ..fileio import read_json

        return read_json(path)
    import json
    import sys

    raw = sys.stdin.buffer.read()
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text (expected targets.json)", "<stdin>") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON (line {exc.lineno})", "<stdin>") from None
    if not isinstance(data, dict):
        raise InputError("expected a JSON object at the top level", "<stdin>")
    return data


def target_from_targets_file(path, robot_id: str, rank: int, map_digest: str | None, data: dict | None = None):
    """The T box ``(xmin, xmax, ymin, ymax)`` of ``robot_id``'s target of the given rank in targets.json
    (``data``: its parsed contents, when already read)."""
    from ..config import check_box

    data = read_targets_json(path) if data is None else data
    path = "<stdin>" if str(path) == "-" else path
    if map_digest is not None and data.get("map_digest") not in (None, map_digest):
        raise InputError("map digest does not match the map given (targets were made for another map)", path,
                         "map_digest")
    robots = data.get("robots")
    if not isinstance(robots, dict) or robot_id not in robots:
        raise InputError(f"no targets for robot {robot_id!r}", path, "robots")
    entries = robots[robot_id]
    if not isinstance(entries, list):
        raise InputError("expected a list of targets", path, f"robots.{robot_id}")
    for q, entry in enumerate(entries):
        key = f"robots.{robot_id}[{q}]"
        if not isinstance(entry, dict):
            raise InputError("expected a target mapping {rank, T, ...}", path, key)
        entry_rank = entry.get("rank")
        if isinstance(entry_rank, bool) or not isinstance(entry_rank, int):
            raise InputError(f"expected a whole number, got {entry_rank!r}", path, f"{key}.rank")
        if entry_rank == rank:
            box = entry.get("T")
            if not (isinstance(box, list) and len(box) == 2 and all(isinstance(c, list) and len(c) == 2
                                                                    for c in box)):
                raise InputError(f"expected [[xmin, ymin], [xmax, ymax]], got {box!r}", path, f"{key}.T")
            (x0, y0), (x1, y1) = box
            return tuple(check_box([x0, x1, y0, y1], f"{key}.T", path))
    raise InputError(f"robot {robot_id!r} has no target of rank {rank} ({len(entries)} targets)", path, "rank")


def robot_with_eta(robot, eta_values):
    """``robot`` with ``--eta`` (validated like the robot file's ``eta``: a periodic state's eta must divide
    its period)."""
    from ..models import robot_config_from_dict

    source = dict(robot.source)
    source["eta"] = [float(e) for e in eta_values]
    checked = robot_config_from_dict(source, "--eta")
    return robot.with_overrides(eta=list(checked.eta))


def _check_synthesis_budget(occ_map, robot, grid, option, path) -> None:
    """Refuse (exit 2, naming the robot file or --eta) a synthesis whose grid (``grid``, default the whole
    map's) alone exceeds the budget."""
    from .. import budget
    from ..synthesis import grid_for_map

    grid = grid if grid is not None else grid_for_map(occ_map, robot)
    nx, ny, nk = grid.shape3
    budget.check(budget.estimate_abstraction(nx, ny, nk, len(robot.inputs)),
                 f"synthesis on a {nx} x {ny} x {nk} grid with {len(robot.inputs)} inputs", path,
                 option or "eta")


@click.command()
@click.argument("map_path", metavar="MAP", type=click.Path(dir_okay=False))
@click.option("--robot", "robot_path", required=True, type=click.Path(dir_okay=False),
              help="Robot model YAML (configs/robots/*.yaml).")
@click.option("--target", help="Target box XMIN,XMAX,YMIN,YMAX in metres (any heading).")
@click.option("--targets", "targets_path", type=click.Path(dir_okay=False), help="targets.json from `symexp targets`.")
@click.option("--id", "robot_id", help="Robot id in --targets.")
@click.option("--rank", default=1, show_default=True, help="Which ranked target of --targets to use.")
@click.option("--start", help="Start state X,Y[,THETA]: exit 1 unless it lies in the winning domain.")
@click.option("--eta", help="Override the robot's quantization, e.g. 0.05,0.05[,0.0997].")
@click.option("--reach", type=click.Choice(["interval", "growth_bound"]), help="Override the reach method.")
@click.option("--intersample/--no-intersample", default=True, show_default=True,
              help="Also require the hull of each cell and its successors to be obstacle-free "
                   "(--no-intersample: the paper's sampling-instant semantics exactly).")
@click.option("--window/--no-window", default=True, show_default=True,
              help="With --start: synthesize on a local window (start, target and the footprint path between "
                   "them, plus 1 m); outside it counts as obstacle. --no-window: the whole known free space.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Controller .npz to write.")
@json_option
def synth(map_path, robot_path, target, targets_path, robot_id, rank, start, eta, reach, intersample, window, output,
          as_json):
    """Synthesize a correct-by-construction reach controller for one robot.

    The controller brings the robot from every state of its winning domain into the target box without
    touching an obstacle (occupied or unknown map cells, inflated by the robot radius), for every
    disturbance within the model's bound.

    \b
      $ symexp synth maps/arena_blocks/arena_blocks.yaml --robot configs/robots/r1_unicycle.yaml \\
          --target 5.0,5.6,0.4,1.0 --start 0.5,0.5,0 -o R1.npz --json
      $ symexp targets map.npz --team configs/teams/paper3.yaml -o - \\
          | symexp synth map.npz --robot configs/robots/r2_omni.yaml --targets - --id R2 -o R2.npz
    """
    import numpy as np

    from ..controller import controller_arrays
    from ..fileio import write_npz
    from ..maps import load_map
    from ..models import load_robot
    from ..synthesis import synthesize

    from ..config import check_box

    if (target is None) == (targets_path is None):
        raise click.UsageError("give exactly one of --target or --targets")
    if targets_path is not None and not robot_id:
        raise click.UsageError("--targets needs --id")
    if rank < 1:
        raise InputError(f"must be >= 1, got {rank}", key="--rank")
    box = tuple(check_box(_floats(target, "--target", (4,)), "--target")) if target is not None else None
    start_state = _floats(start, "--start", (2, 3)) if start else None
    eta_values = _floats(eta, "--eta", (2, 3), positive=True) if eta else None
    targets_data = read_targets_json(targets_path) if targets_path == "-" else None
    occ_map = load_map(map_path)
    robot = load_robot(robot_path)
    if eta_values is not None:
        if len(eta_values) != robot.model.n:
            raise InputError(f"expected {robot.model.n} numbers for {robot.model.name}, got {eta}", key="--eta")
        robot = robot_with_eta(robot, eta_values)
    if reach:
        robot = robot.with_overrides(reach=reach)
    if box is None:
        box = target_from_targets_file(targets_path, robot_id, rank, occ_map.digest, data=targets_data)

    grid = None
    if start_state is not None and window:
        from ..windows import window_for

        padded = np.asarray(start_state + [0.0] * (robot.model.n - len(start_state)))[: robot.model.n]
        grid = window_for(occ_map, robot, padded, box).grid
    _check_synthesis_budget(occ_map, robot, grid, "--eta" if eta else None, None if eta else robot_path)
    log(f"symexp synth: {robot.model.name} on {map_path}, target {box}", level=1)
    with progress_callback("fixed point") as report:
        ctrl = synthesize(occ_map, robot, box, grid=grid, intersample=intersample, progress=report)
    stats = dict(ctrl.stats)
    log(f"symexp synth: {stats['cells']} cells, {stats['inputs']} inputs "
        f"({stats['inputs_after_pruning']} kept over all headings), {stats['winning_cells']} winning; "
        f"abstraction {stats['abstraction_s']:.2f} s, fixed point {stats['synthesis_s']:.2f} s", level=1)
    if stats["winning_cells"] == 0:
        raise SymexpFailure(f"no winning controller: the target {box} has no reachable obstacle-free cell")
    start_value = None
    if start_state is not None:
        state = np.asarray(start_state + [0.0] * (robot.model.n - len(start_state)))[: robot.model.n]
        idx = ctrl.grid.cell_of(state)
        inside = bool(ctrl.grid.contains(idx)[0])
        start_value = int(ctrl.value[tuple(idx[0])]) if inside else -1
        if start_value < 0:
            from ..windows import narrowest_passage

            width = narrowest_passage(occ_map, state, box)
            eta_xy = ",".join(f"{e / 2:g}" for e in robot.eta[:2])
            why = ("no free route connects the start and the target" if width is None else
                   f"the narrowest passage on the way is {width:.2f} m (the robot is {2 * robot.radius:.3f} m "
                   f"across, cells {robot.eta[0]:g} m); try --eta {eta_xy}")
            raise SymexpFailure(f"start {start_state} is outside the winning domain for target {box}: {why}")
    write_npz(output, **controller_arrays(ctrl))
    stats["start_value"] = start_value
    stats["output"] = str(output)
    if as_json:
        emit_json(stats)
    else:
        log(f"wrote {output}: {stats['winning_cells']} winning cells"
            + (f", start needs at most {start_value} steps" if start_value is not None else ""))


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
@json_option
def verify(controller_path, map_path, robot_path, target, team_path, robot_id, require_intersample, as_json):
    """Re-check every guarantee of a controller file, independently of synthesis.

    Exit 0 if every cell of the winning domain is obstacle-free, its stored input is admissible, and every
    successor (recomputed cell by cell with the verifier's own reach boxes) lies in the domain with a smaller
    value; exit 1 with the first counterexample otherwise. With --robot (or --team and --id) and --target it
    certifies the user's specification: a file whose stored model or target is weaker than the user's
    (smaller radius or disturbance, other dynamics, wider target, inter-sample safety off) is rejected.
    Without a specification the file is only checked against itself ("self-consistent only"). A joint
    controller from `symexp compose` is re-checked by `verify_joint` (separation of every pair with the file's
    d_ij; with --team the file's d_ij must be at least the team's).

    \b
      $ symexp verify R1.npz --map maps/arena_blocks/arena_blocks.yaml \\
          --robot configs/robots/r1_unicycle.yaml --target 5.0,5.6,0.4,1.0 && echo certified
      $ symexp verify R2.npz --map map.npz --team configs/teams/paper3.yaml --id R2
      $ symexp verify joint.npz --map map.npz --team configs/teams/paper3.yaml
    """
    from ..controller import Controller, validate
    from ..fileio import read_npz
    from ..joint import FORMAT as JOINT_FORMAT
    from ..maps import load_map
    from ..models import robot_config_from_dict
    from ..verify import Specification, verify_controller

    data = read_npz(controller_path)
    box = None
    if target is not None:
        box = tuple(_floats(target, "--target", (4,)))
        if box[1] <= box[0] or box[3] <= box[2]:
            raise click.BadParameter("need XMIN < XMAX and YMIN < YMAX", param_hint="--target")
    from ..plans import FORMAT as PLANS_FORMAT

    if str(data.get("format", "")) in (PLANS_FORMAT, JOINT_FORMAT):
        _validate_joint(data, controller_path)

    if str(data.get("format", "")) in (PLANS_FORMAT, JOINT_FORMAT):
        from ..team import load_team

        if str(data["format"]) == PLANS_FORMAT:
            from ..plans import JointPlans as Loader
            from ..verify_plans import verify_plans as check
        else:
            from ..joint import JointController as Loader
            from ..verify_joint import verify_joint as check
        if robot_path or robot_id or box is not None:
            raise click.UsageError("a joint controller is certified against --team only (no --robot, --id, "
                                   "--target)")
        try:
            joint = Loader(data)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            raise InputError(f"joint controller file is missing or has a bad field: {exc}", controller_path) from None
        occ_map, team = load_map(map_path), load_team(team_path) if team_path else None
        with _naming(controller_path):
            verdict = check(joint, occ_map, team)
        _report_verdict(controller_path, verdict, as_json, {"source": str(team_path)} if team_path else None)
        return
    try:
        validate(data)
        ctrl = Controller(data)
        robot_config_from_dict(ctrl.model, controller_path)
    except InputError:
        raise
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"bad controller file: {exc}", controller_path) from None
    spec = None
    if robot_path and team_path:
        raise click.UsageError("give --robot or --team with --id, not both")
    if team_path:
        from ..team import load_team

        if not robot_id:
            raise click.UsageError("--team with a per-robot controller needs --id")
        team = load_team(team_path)
        if robot_id not in team.ids:
            raise InputError(f"no robot {robot_id!r} in the team {team.ids}", team_path, "robots")
        spec = Specification(team.entry(robot_id).robot, box, require_intersample, f"{team_path} {robot_id}")
    elif robot_path:
        from ..models import load_robot

        spec = Specification(load_robot(robot_path), box, require_intersample, str(robot_path))
    elif robot_id:
        raise click.UsageError("--id needs --team")
    elif box is not None:
        raise click.UsageError("--target needs --robot (or --team and --id): a target alone is no specification")
    occ_map = load_map(map_path)
    verdict = verify_controller(ctrl, occ_map, spec=spec)
    _report_verdict(controller_path, verdict, as_json, verdict.specification)


def _validate_joint(data: dict, path) -> None:
    """Before a joint controller file is used: its ids, and every robot's grid and configuration."""
    from ..controller import validate_grid
    from ..models import robot_config_from_dict

    ids = data.get("ids")
    if ids is None or ids.ndim != 1 or ids.dtype.kind not in "US" or len(ids) < 1:
        raise InputError("expected a list of robot ids", path, "ids")
    for q in range(len(ids)):
        try:
            validate_grid(data, None, f"r{q}_")
            model = json.loads(str(data[f"r{q}_model"]))
        except (KeyError, ValueError) as exc:
            raise InputError(f"bad joint controller file: {exc}", path) from None
        if not isinstance(model, dict):
            raise InputError("expected the JSON object of a robot configuration", path, f"r{q}_model")
        robot_config_from_dict(model, f"{path}: r{q}_model")


@contextlib.contextmanager
def _naming(path):
    """An ``InputError`` raised about a file's contents without naming the file (the robot configuration
    stored in a joint controller) names ``path``."""
    try:
        yield
    except InputError as exc:
        if exc.path is None:
            raise InputError(str(exc), path) from None
        raise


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


COMMANDS = [synth, verify]
