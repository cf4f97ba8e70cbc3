"""`symexp synth`: a per-robot reach controller (library: ``symbolic.synthesis``)."""

from __future__ import annotations

import time

import click

from ..errors import InputError, SymexpFailure
from .common import emit_json, json_option, log, overwrite_option, progress_callback, refuse_existing


def robot_with_eta(robot, eta_values):
    """``robot`` with ``--eta`` (validated like the robot file's ``eta``: a periodic state's eta must divide
    its period)."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..robots.robot import robot_config_from_dict

    source = dict(robot.source)
    source["eta"] = [float(e) for e in eta_values]
    checked = robot_config_from_dict(source, "--eta")
    return robot.with_overrides(eta=list(checked.eta))


def _check_synthesis_budget(occ_map, robot, grid, option, path) -> None:
    """Refuse (exit 2, naming the robot file or --eta) a synthesis whose grid (``grid``, default the whole
    map's) alone exceeds the budget."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from .. import budget
    from ..symbolic.synthesis import grid_for_map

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
@click.option("--window-margin", type=click.FloatRange(min=0.0, max=1000.0), default=1.0, show_default=True,
              metavar="METRES", help="Margin of the local window around start, target and path (an exploration "
                                     "decision records the one it used: decision.json window_margin).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Controller .npz to write.")
@overwrite_option
@json_option
def synth(map_path, robot_path, target, targets_path, robot_id, rank, start, eta, reach, intersample, window,
          window_margin, output, overwrite, as_json):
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
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    import numpy as np

    from ..config import check_box, parse_numbers
    from ..fileio import write_npz
    from ..formats.controller_file import value_at
    from ..maps.footprint import box_outside_map, footprint_problem
    from ..maps.map_files import load_map
    from ..provenance import process_age_s
    from ..robots.robot import load_robot
    from ..symbolic.controller_files import controller_arrays
    from ..symbolic.synthesis import synthesize
    from ..targets import target_file

    t_read = time.perf_counter()
    started_s = process_age_s() or 0.0  # Python, symexp and its libraries imported
    if (target is None) == (targets_path is None):
        raise click.UsageError("give exactly one of --target or --targets")
    if targets_path is not None and not robot_id:
        raise click.UsageError("--targets needs --id")
    if rank < 1:
        raise InputError(f"must be >= 1, got {rank}", key="--rank")
    box = tuple(check_box(parse_numbers(target, "--target", (4,)), "--target")) if target is not None else None
    start_state = parse_numbers(start, "--start", (2, 3)) if start else None
    eta_values = parse_numbers(eta, "--eta", (2, 3), positive=True) if eta else None
    refuse_existing(overwrite, output=output)
    targets_data = target_file.read(targets_path) if targets_path == "-" else None  # stdin before the map
    occ_map = load_map(map_path)
    robot = load_robot(robot_path)
    if eta_values is not None:
        if len(eta_values) != robot.model.n:
            raise InputError(f"expected {robot.model.n} numbers for {robot.model.name}, got {eta}", key="--eta")
        robot = robot_with_eta(robot, eta_values)
    if reach:
        robot = robot.with_overrides(reach=reach)
    if box is None:
        targets_data = target_file.read(targets_path) if targets_data is None else targets_data
        target_file.check_map(targets_data, occ_map.digest, targets_path)
        box = target_file.target_of(targets_data, robot_id, rank, targets_path)
    outside = box_outside_map(occ_map, box)
    if outside:
        raise InputError(outside, targets_path if target is None else None, "--target" if target else robot_id)
    if start_state is not None:
        wall = footprint_problem(occ_map, start_state[0], start_state[1], robot.radius)
        if wall:
            raise InputError(f"start {wall}", key="--start")
    read_s = time.perf_counter() - t_read

    grid = None
    t_domain = time.perf_counter()
    if start_state is not None and window:
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..symbolic.domains import domain_for

        padded = np.asarray(start_state + [0.0] * (robot.model.n - len(start_state)))[: robot.model.n]
        grid = domain_for(occ_map, robot, padded, box, margin=window_margin).grid
    domain_s = time.perf_counter() - t_domain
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
        start_value = value_at(ctrl.grid, ctrl.value, state)
        if start_value < 0:
            # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
            from ..maps.geodesic import narrowest_passage

            width = narrowest_passage(occ_map, state, box)
            eta_xy = ",".join(f"{e / 2:g}" for e in robot.eta[:2])
            why = ("no free route connects the start and the target" if width is None else
                   f"the narrowest passage on the way is {width:.2f} m (the robot is {2 * robot.radius:.3f} m "
                   f"across, cells {robot.eta[0]:g} m); try --eta {eta_xy}")
            raise SymexpFailure(f"start {start_state} is outside the winning domain for target {box}: {why}")
    t_write = time.perf_counter()
    write_npz(output, **controller_arrays(ctrl))
    # the process's start-up is the kernels' load and everything before the inputs were read
    stats.update(startup_s=round(started_s + stats["startup_s"], 4), read_s=round(read_s, 4),
                 domain_s=round(domain_s, 4), write_s=round(time.perf_counter() - t_write, 4))
    stats["start_value"] = start_value
    stats["output"] = str(output)
    if as_json:
        emit_json(stats)
    else:
        log(f"wrote {output}: {stats['winning_cells']} winning cells"
            + (f", start needs at most {start_value} steps" if start_value is not None else ""))
