"""`symexp targets`: ranked safe frontier targets per robot (the SFTD, paper section III-A)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log, overwrite_option, refuse_existing


@click.command()
@click.argument("map_path", metavar="MAP", type=click.Path(dir_okay=False))
@click.option("--team", "team_path", required=True, type=click.Path(dir_okay=False),
              help="Team YAML (configs/teams/*.yaml).")
@click.option("--poses", "poses_path", type=click.Path(dir_okay=False),
              help="Robot poses, YAML or JSON {id: [x, y] or [x, y, theta]}; default: the team's start poses.")
@click.option("-o", "--output", default="-", show_default=True, type=click.Path(dir_okay=False, allow_dash=True),
              help="targets.json to write ('-' for stdout).")
@click.option("--png", "png_path", type=click.Path(dir_okay=False),
              help="Also draw the submaps and every target's T (brown), S (green), F (red) boxes.")
@click.option("--per-robot", "per_robot", type=click.IntRange(min=1),
              help="Targets kept per robot (default: the team's targets_per_robot; the explorer keeps more, "
                   "see decision.json).")
@click.option("--absent", "absent", multiple=True, metavar="ID",
              help="A robot that takes no part (owns no submap), e.g. one an exploration decision found stuck "
                   "(decision.json absent); repeatable.")
@click.option("--informative", type=click.IntRange(min=0), default=0, show_default=True, metavar="N",
              help="Also keep up to N targets per robot with the most unknown cells in F, 1 m apart (the "
                   "explorer's extra candidates, see decision.json).")
@overwrite_option
@json_option
def targets(map_path, team_path, poses_path, output, png_path, per_robot, absent, informative, overwrite, as_json):
    """Find ranked safe frontier targets for every robot of a team.

    A target window T lies in known free space with the robot's radius to spare, and so does every state
    the robot can reach from T in one step under any input and disturbance (the safety window S); the
    frontier window F around them holds unknown cells. Targets are ranked by how few unknown cells F
    holds (the paper's rule against oscillation), then by geodesic distance. When no robot has a safe
    target the exploration is complete: exit 0 with "complete": true.

    \b
      $ symexp targets maps/arena_rooms/arena_rooms.yaml --team configs/teams/paper3.yaml -o targets.json
      $ symexp targets map.npz --team configs/teams/paper3.yaml --poses poses.yaml --png targets.png -o - \\
          | symexp synth map.npz --robot configs/robots/r2_omni.yaml --targets - --id R2 -o R2.npz
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..fileio import all_or_nothing
    from ..maps.map_files import load_map
    from ..robots.team import check_separation, load_poses, load_team
    from ..sim.episode_files import arena_name
    from ..targets.sftd import check_poses, detect_targets
    from ..viz.targets_picture import encode_png, render_targets

    if as_json and output == "-":
        raise click.UsageError("--json prints a summary on stdout; give -o FILE for targets.json")
    refuse_existing(overwrite, output=output, png=png_path)
    occ_map = load_map(map_path)
    team = load_team(team_path)
    if poses_path:
        poses, source = load_poses(poses_path, team), poses_path
    else:
        poses, source = team.start_poses(), team_path
    check_poses(occ_map, team, poses, source)
    check_separation(team, poses, source)

    unknown = [rid for rid in absent if rid not in team.ids]
    if unknown:
        raise click.BadParameter(f"robot id(s) {unknown} not in the team {team.ids}", param_hint="--absent")
    result = detect_targets(occ_map, team, poses, targets_per_robot=per_robot, absent=tuple(absent),
                            informative=informative)
    with all_or_nothing() as outputs:  # targets.json and the picture, both or neither
        outputs.write_json(output, result.to_json())
        if png_path:
            radii = {entry.id: entry.radius for entry in team.robots}
            n = sum(len(result.targets[rid]) for rid in result.ids)
            title = f"{arena_name(map_path)}: {n} safe frontier target(s) for {len(result.ids)} robot(s)"
            outputs.write_bytes(png_path, encode_png(render_targets(occ_map, result, poses, radii, title=title)))

    for rid in result.ids:
        found = result.targets[rid]
        best = (f"; best T centre ({found[0].center[0]:.3f}, {found[0].center[1]:.3f}), "
                f"{found[0].unknown_cells} unknown cells in F") if found else ""
        log(f"symexp targets: {rid}: {len(found)} target(s) from {result.counts[rid]['candidates']} candidates"
            f"{best}", level=1)
    if result.complete:
        log("exploration complete: no safe frontier target")
    total = sum(len(result.targets[rid]) for rid in result.ids)
    where = "stdout" if output == "-" else output
    log(f"wrote {where}{' and ' + str(png_path) if png_path else ''}: {total} target(s) for {len(result.ids)} "
        f"robot(s) in {result.timing_s:.3f} s")
    if as_json:
        emit_json({**result.summary(), "output": str(output)})
