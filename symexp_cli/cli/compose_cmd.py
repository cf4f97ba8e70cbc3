"""`symexp compose`: the joint controller of a team with distance guarantees (paper III-C, III-D)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import click

from .common import emit_json, json_option, log, overwrite_option, refuse_existing


@click.command()
@click.argument("controllers", nargs=-1, required=True, metavar="CTRL...")
@click.option("--team", "team_path", required=True, type=click.Path(dir_okay=False), help="Team YAML (d_ij, gamma).")
@click.option("--poses", "poses_path", required=True, type=click.Path(dir_okay=False),
              help="Current poses: JSON or YAML {id: [x, y] | [x, y, theta]}.")
@click.option("--targets", "targets_path", type=click.Path(dir_okay=False),
              help="targets.json: lower-ranked targets to fall back on (needs --map).")
@click.option("--map", "map_path", type=click.Path(dir_okay=False),
              help="The map (recommended): obstacle checks of every move, and synthesis for other targets.")
@click.option("--max-combinations", default=8, show_default=True,
              help="Target combinations to try in all, best ranks first.")
@click.option("--intersample/--no-intersample", default=True, show_default=True,
              help="Also keep every pair d_ij apart between samples (hulls of the straight motion).")
@click.option("--wait/--no-wait", default=True, show_default=True,
              help="Also try moves that let robots wait (their value does not increase), so they can yield.")
@click.option("--strategy", type=click.Choice(["auto", "priority", "concurrent"]), default="auto",
              show_default=True, help="Move order of the joint search (auto: priority, then concurrent, ...).")
@click.option("--max-states", default=1_000_000, show_default=True,
              help="(paper) Budget of explored joint states per group and move set.")
@click.option("--coordination", type=click.Choice(["reservations", "paper"]), default="reservations",
              show_default=True,
              help="reservations: robots planned in turn against each other's time-indexed tubes (they can wait "
                   "and step aside); paper: the paper's distance-function composition.")
@click.option("--reserved", "reserved_path", type=click.Path(dir_okay=False),
              help="(reservations) A symexp-joint/2 file of robots that keep their plans; CTRL robots are planned "
                   "against them (what simulate's decisions/NNNN/reserved.npz holds).")
@click.option("--order", help="(reservations) Planning order, e.g. R2,R1 (default: try orders, best first).")
@click.option("--max-wall", type=float, help="Wall-time budget in seconds; exit 1 when it runs out.")
@click.option("--first-speed", "first_speeds", multiple=True, metavar="[ID=]V",
              help="(reservations) Largest speed component (m/s) of a CTRL robot's first step: it stands in a "
                   "target whose safety window was computed for such inputs. ID=V for one robot (repeat it; "
                   "decision.json's first_speeds), V for every CTRL robot.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Joint controller .npz.")
@overwrite_option
@json_option
def compose(controllers, team_path, poses_path, targets_path, map_path, max_combinations, intersample, wait,
            strategy, max_states, coordination, reserved_path, order, max_wall, first_speeds, output, overwrite,
            as_json):
    """Compose per-robot controllers into one joint controller.

    Every robot reaches its target, touches no obstacle, and every pair keeps ||p_i - p_j||_inf >= d_ij at
    every sampling instant and between them. CTRL is a controller from `symexp synth`, one per robot: give
    ID=path, or name it ctrl/<id>.npz, or let its robot configuration (and the pose in its winning domain)
    pick the robot.

    Default (--coordination reservations, needs --map): robots are planned in turn; the first keeps its
    reach controller, each next one plays a reach game on (cell, step) against the closed-loop tubes of
    those before it, so it may wait or step aside. Priority orders are tried until every robot has a plan
    (exit 1 when none does within --max-wall). The file is symexp-joint/2 (symexp_cli/plans.py).
    With --coordination paper: the paper's composition (robots that never meet keep their controllers, the
    others play a joint game; lower-ranked --targets are tried), file symexp-joint/1.

    \b
      $ symexp compose ctrl/R1.npz ctrl/R2.npz ctrl/R3.npz --team configs/teams/paper3.yaml \\
          --poses poses.json --map map.npz -o joint.npz --json
      $ symexp verify joint.npz --map map.npz --team configs/teams/paper3.yaml
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..config import check_number
    from ..errors import InputError
    from ..fileio import write_npz
    from ..maps.map_files import load_map
    from ..robots.team import load_poses, load_team

    check_number(max_combinations, "--max-combinations", integer=True, minimum=1)
    check_number(max_states, "--max-states", integer=True, minimum=1)
    refuse_existing(overwrite, output=output)
    team = load_team(team_path)
    first_speed = _first_speeds(first_speeds, team, team_path)
    for spec in controllers:  # ID=path with an id the team does not have: name the id, not a missing file
        head, sep, tail = str(spec).partition("=")
        if sep and head not in team.ids and re.fullmatch(r"[A-Za-z0-9_]+", head) and not Path(spec).exists():
            raise InputError(f"robot id {head!r} is not in the team {team.ids}", team_path, spec)
    poses = load_poses(poses_path, team)
    if max_wall is not None and not (max_wall > 0 and max_wall < float("inf")):
        raise click.BadParameter(f"must be a positive number of seconds, got {max_wall}", param_hint="--max-wall")
    if coordination == "reservations":
        _compose_reservations(controllers, team, poses, map_path, reserved_path, order, max_wall, first_speed, output,
                              as_json)
        return
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..composition.compose import compose as compose_team
    from ..composition.compose import match_controllers
    from ..reservations.compose_stage import composition_summary
    from ..targets import target_file

    occ_map = load_map(map_path) if map_path else None
    targets = target_file.read(targets_path) if targets_path else None
    if targets is not None and occ_map is not None:
        target_file.check_map(targets, occ_map.digest, targets_path, "--map")
    ctrls = match_controllers(controllers, team, poses)
    for rid, ctrl in ctrls.items():
        log(f"symexp compose: {rid} <- {ctrl.source}", level=1)
    t0 = time.perf_counter()
    log(f"symexp compose: searching a joint strategy for {', '.join(ctrls)} (strategy {strategy}, up to "
        f"{max_combinations} target combination(s){' from ' + str(targets_path) if targets else ''}, "
        f"{max_states} joint states per group and move set)")

    def progress(message):  # what the search tries, with the elapsed wall time: compose can take minutes
        log(f"symexp compose: [{time.perf_counter() - t0:.1f} s] {message}")

    comp = compose_team(ctrls, team, poses, occ_map=occ_map, targets=targets, max_combinations=max_combinations,
                        intersample=intersample, wait=wait, strategy=strategy, max_states=max_states,
                        log=progress)
    write_npz(output, **comp.to_arrays())
    summary = {"output": str(output), **composition_summary(comp)}
    if as_json:
        emit_json(summary)
    else:
        log(f"wrote {output}: groups {summary['groups']}, every robot in its goal within "
            f"{summary['start_value']} steps ({summary['explored_states']} joint states explored)")


def _first_speeds(values, team, team_path) -> dict | float | None:
    """``--first-speed`` values: ``V`` (every CTRL robot) or ``ID=V`` (one robot each); a dict, a number or None."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..config import check_number_text
    from ..errors import InputError

    if not values:
        return None
    per_robot, every = {}, None
    for text in values:
        rid, sep, number = str(text).rpartition("=")
        value = check_number_text(number, "--first-speed", nonnegative=True)
        if not sep:
            every = value
        elif rid not in team.ids:
            raise InputError(f"robot id {rid!r} is not in the team {team.ids}", team_path, "--first-speed")
        else:
            per_robot[rid] = value
    if every is not None and per_robot:
        raise click.BadParameter("give either one speed for every robot or ID=V per robot", param_hint="--first-speed")
    return per_robot or every


def _compose_reservations(controllers, team, poses, map_path, reserved_path, order, max_wall, first_speed, output,
                          as_json):
    """`compose --coordination reservations`: plan the CTRL robots against --reserved and each other."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..fileio import write_npz
    from ..maps.map_files import load_map
    from ..reservations.compose_stage import plan_reservations, reservation_bases
    from ..reservations.coordination import reserved_from_file

    if not map_path:
        raise click.UsageError("--coordination reservations needs --map (obstacle checks and the static games)")
    t0 = time.perf_counter()
    occ_map = load_map(map_path)
    reserved = reserved_from_file(reserved_path) if reserved_path else {}
    bases = reservation_bases(controllers, team, occ_map, reserved, reserved_path)
    seq = [s.strip() for s in order.split(",")] if order else None
    if seq and sorted(seq) != sorted(bases):
        raise click.BadParameter(f"must list exactly the robots to plan {sorted(bases)}", param_hint="--order")
    log(f"compose: planning {', '.join(bases)} against {len(reserved)} reserved plan(s)")
    arrays, summary = plan_reservations(bases, team, poses, occ_map, reserved, order=seq, max_wall=max_wall,
                                        first_speed=first_speed, log=lambda message: log(message), started=t0)
    write_npz(output, **arrays)
    summary = {"output": str(output), **summary}
    if as_json:
        emit_json(summary)
    else:
        log(f"wrote {output}: order {'>'.join(summary['order'])}, every robot parked in its target within "
            f"{max(summary['horizons'].values())} steps ({summary['compose_s']:.2f} s)")
