"""`symexp compose`: the joint controller of a team with distance guarantees (paper III-C, III-D)."""

from __future__ import annotations

import time

import click

from .common import emit_json, json_option, log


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
              help="Budget of explored joint states per group and move set.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Joint controller .npz.")
@json_option
def compose(controllers, team_path, poses_path, targets_path, map_path, max_combinations, intersample, wait,
            strategy, max_states, output, as_json):
    """Compose per-robot controllers into one joint controller.

    Every robot reaches its target, touches no obstacle, and every pair keeps ||p_i - p_j||_inf >= d_ij at
    every sampling instant and between them. CTRL is a controller from `symexp synth`, one per robot: give
    ID=path, or name it ctrl/<id>.npz, or let its robot configuration (and the pose in its winning domain)
    pick the robot. Robots that can never come within d_ij of each other keep their own controllers; the
    others play a joint game built on the fly. If the targets admit no joint strategy, lower-ranked ones
    from --targets are tried; exit 1 when none works.

    \b
      $ symexp compose ctrl/R1.npz ctrl/R2.npz ctrl/R3.npz --team configs/teams/paper3.yaml \\
          --poses poses.json --map map.npz --targets targets.json -o joint.npz --json
      $ symexp verify joint.npz --map map.npz --team configs/teams/paper3.yaml
    """
    from ..composition import compose as compose_team
    from ..composition import match_controllers
    from ..fileio import read_json, write_npz
    from ..maps import load_map
    from ..team import load_poses, load_team

    team = load_team(team_path)
    poses = load_poses(poses_path, team)
    occ_map = load_map(map_path) if map_path else None
    targets = read_json(targets_path) if targets_path else None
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
    stats = comp.stats
    summary = {"output": str(output), "ids": comp.ids, "groups": stats["decoupling"],
               "ranks": stats["ranks"], "wait": stats["moves"]["wait"], "start_value": stats["start_value"],
               "explored_states": stats["explored_states"], "stored_states": stats["stored_states"],
               "compose_s": stats["compose_s"], "peak_rss_mb": stats["peak_rss_mb"],
               "joint": [{k: g[k] for k in ("robots", "explored_states", "stored_states", "value", "order")}
                         for g in stats["groups"]]}
    if as_json:
        emit_json(summary)
    else:
        log(f"wrote {output}: groups {stats['decoupling']}, every robot in its goal within "
            f"{stats['start_value']} steps ({stats['explored_states']} joint states explored)")


COMMANDS = [compose]
