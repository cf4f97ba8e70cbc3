"""`symexp synth` and `symexp verify`: per-robot reach controllers and their independent re-check."""

from __future__ import annotations

import click

from ..errors import InputError, SymexpFailure
from .common import emit_json, json_option, log, progress_callback


def _floats(text: str, name: str, counts: tuple[int, ...]) -> list[float]:
    try:
        values = [float(t) for t in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected comma-separated numbers, got {text!r}", param_hint=name) from None
    if len(values) not in counts:
        raise click.BadParameter(f"expected {' or '.join(map(str, counts))} numbers, got {len(values)}",
                                 param_hint=name)
    return values


def target_from_targets_file(path, robot_id: str, rank: int, map_digest: str | None):
    """The T box ``(xmin, xmax, ymin, ymax)`` of ``robot_id``'s target of the given rank in targets.json."""
    from ..fileio import read_json

    data = read_json(path)
    if map_digest is not None and data.get("map_digest") not in (None, map_digest):
        raise InputError("map digest does not match the map given (targets were made for another map)", path,
                         "map_digest")
    robots = data.get("robots")
    if not isinstance(robots, dict) or robot_id not in robots:
        raise InputError(f"no targets for robot {robot_id!r}", path, "robots")
    entries = robots[robot_id]
    for entry in entries:
        if int(entry.get("rank", -1)) == rank:
            try:
                (x0, y0), (x1, y1) = entry["T"]
                return float(x0), float(x1), float(y0), float(y1)
            except (KeyError, TypeError, ValueError):
                raise InputError(f"target rank {rank} of {robot_id} has no valid T box", path, "T") from None
    raise InputError(f"robot {robot_id!r} has no target of rank {rank} ({len(entries)} targets)", path, "rank")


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

    if (target is None) == (targets_path is None):
        raise click.UsageError("give exactly one of --target or --targets")
    if targets_path is not None and not robot_id:
        raise click.UsageError("--targets needs --id")
    occ_map = load_map(map_path)
    robot = load_robot(robot_path)
    if eta:
        robot = robot.with_overrides(eta=_floats(eta, "--eta", (robot.model.n,)))
    if reach:
        robot = robot.with_overrides(reach=reach)
    if target is not None:
        box = tuple(_floats(target, "--target", (4,)))
        if box[1] <= box[0] or box[3] <= box[2]:
            raise click.BadParameter("need XMIN < XMAX and YMIN < YMAX", param_hint="--target")
    else:
        if targets_path == "-":
            import sys
            import tempfile

            with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as tmp:
                tmp.write(sys.stdin.read())
            targets_path = tmp.name
        box = target_from_targets_file(targets_path, robot_id, rank, occ_map.digest)
    start_state = _floats(start, "--start", (2, 3)) if start else None

    grid = None
    if start_state is not None and window:
        from ..windows import window_for

        padded = np.asarray(start_state + [0.0] * (robot.model.n - len(start_state)))[: robot.model.n]
        grid = window_for(occ_map, robot, padded, box).grid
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
@click.option("--team", "team_path", type=click.Path(dir_okay=False),
              help="Joint controllers: check against this team's robots, d_ij and gamma.")
@json_option
def verify(controller_path, map_path, team_path, as_json):
    """Re-check every guarantee of a controller file, independently of synthesis.

    Exit 0 if every cell of the winning domain is obstacle-free, its stored input is admissible, and every
    successor (recomputed from the model and the map, cell by cell) lies in the domain with a smaller value;
    exit 1 with the first counterexample otherwise. A joint controller from `symexp compose` is re-checked
    by `verify_joint` (separation of every pair, with --team its d_ij and gamma).

    \b
      $ symexp verify R1.npz --map maps/arena_blocks/arena_blocks.yaml && echo sound
      $ symexp verify joint.npz --map map.npz --team configs/teams/paper3.yaml
    """
    from ..controller import FORMATS, Controller
    from ..fileio import read_npz
    from ..joint import FORMAT as JOINT_FORMAT
    from ..maps import load_map
    from ..verify import verify_controller

    data = read_npz(controller_path)
    from ..plans import FORMAT as PLANS_FORMAT

    if str(data.get("format", "")) == PLANS_FORMAT:
        from ..plans import JointPlans
        from ..team import load_team
        from ..verify_plans import verify_plans

        try:
            jp = JointPlans(data)
        except (KeyError, ValueError, IndexError) as exc:
            raise InputError(f"joint controller file is missing or has a bad field: {exc}", controller_path) from None
        verdict = verify_plans(jp, load_map(map_path), load_team(team_path) if team_path else None)
        _report_verdict(controller_path, verdict, as_json)
        return
    if str(data.get("format", "")) == JOINT_FORMAT:
        from ..joint import JointController
        from ..team import load_team
        from ..verify_joint import verify_joint

        try:
            joint = JointController(data)
        except (KeyError, ValueError) as exc:
            raise InputError(f"joint controller file is missing or has a bad field: {exc}", controller_path) from None
        verdict = verify_joint(joint, load_map(map_path), load_team(team_path) if team_path else None)
        _report_verdict(controller_path, verdict, as_json)
        return
    if str(data.get("format", "")) not in FORMATS:
        raise InputError(f"not a symexp reach controller (format {str(data.get('format'))!r})", controller_path)
    try:
        ctrl = Controller(data)
    except (KeyError, ValueError) as exc:
        raise InputError(f"controller file is missing or has a bad field: {exc}", controller_path) from None
    occ_map = load_map(map_path)
    _report_verdict(controller_path, verify_controller(ctrl, occ_map), as_json)


def _report_verdict(controller_path, verdict, as_json: bool) -> None:
    """Print a verification verdict (one JSON line with --json) and exit 1 on a counterexample."""
    if as_json:
        emit_json({"ok": verdict.ok, "checked_cells": verdict.checked_cells, "message": verdict.message,
                   "counterexample": verdict.counterexample})
    if not verdict.ok:
        raise SymexpFailure(f"{controller_path}: {verdict.message}")
    if not as_json:
        log(f"{controller_path}: {verdict.message}")


COMMANDS = [synth, verify]
