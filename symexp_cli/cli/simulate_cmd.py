"""`symexp simulate`: one closed-loop exploration episode (library: ``sim.episode``)."""

from __future__ import annotations

import errno
import shutil
import signal
from pathlib import Path

import click

from ..errors import InputError, SymexpFailure
from ..experiments.planners import PLANNERS
from .common import emit_json, json_option, log, overwrite_option, refuse_existing

PLANNER_CHOICES = tuple(PLANNERS)
# Why a robot got no plan (the planner's no_plan and stuck events), in words for the progress lines.
NO_PLAN_WHY = {"no_safe_target": "no safe frontier target in its submap",
               "no_winning_controller": "no target has a controller that reaches it from here",
               "no_joint_strategy": "no plan keeps d_ij from the others' reservations"}


@click.command("simulate")
@click.argument("world_path", metavar="WORLD", type=click.Path(dir_okay=False))
@click.option("--team", "team_path", required=True, type=click.Path(dir_okay=False), help="Team YAML.")
@click.option("--planner", required=True, type=click.Choice(PLANNER_CHOICES), help="Who chooses the inputs.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of every random draw.")
@click.option("--max-time", default=1800.0, show_default=True, type=float,
              help="Simulated seconds at most, rounded up to a whole number of sampling periods.")
@click.option("--stall-limit", default=300.0, show_default=True, type=float,
              help="End as 'stalled' after this many simulated seconds without motion or map growth.")
@click.option("--max-wall", type=float, default=None,
              help="Wall-clock seconds at most; then the episode ends cleanly as 'wall_budget' (partial).")
@click.option("--starts", "starts_path", metavar="POSES|auto", type=click.Path(dir_okay=False),
              help="Poses file (YAML/JSON: id -> [x, y(, theta)]) overriding the team's starts, or 'auto': free, "
                   "separated (>= d_ij), mutually reachable starts drawn with --seed (written to episode.json).")
@click.option("--name", "arena", metavar="NAME",
              help="The arena's name in episode.json and reports (default: the map file's stem, or its folder "
                   "for map_saver's default map.yaml).")
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="Episode folder to write.")
@click.option("--disturbance", type=click.Choice(["uniform", "extreme"]), default="uniform", show_default=True,
              help="Draw the model error uniformly within its bound, or always at the bound (worst case).")
@click.option("--localization", type=click.Choice(["uniform", "extreme", "drift"]), default="uniform",
              show_default=True,
              help="How pose estimates err within the robots' localization bounds: a random walk over the error "
                   "box, at the bound with persisting signs (worst case), or a drift to a corner with "
                   "re-localization jumps. The planner sees only the estimates.")
@click.option("--people", "people_path", metavar="PEOPLE.yaml", type=click.Path(dir_okay=False),
              help="People who walk the true map (README, \"People\"): looped waypoint paths or wanderers in a "
                   "region; their contacts with robots are counted, the robots detect them.")
@overwrite_option
@click.option("--coordination", type=click.Choice(["reservations", "paper"]), default="reservations",
              show_default=True,
              help="symbolic planner: reservations (a robot gets its next target as soon as it reaches one, planned "
                   "against the others' time-indexed tubes) or paper (rounds with the paper's composition).")
@json_option
def simulate(world_path, team_path, planner, seed, max_time, stall_limit, max_wall, starts_path, arena, disturbance,
             localization, people_path, output, overwrite, coordination, as_json):
    """Explore WORLD (a ROS map or map.npz taken as ground truth; unknown cells are obstacles) with a team and
    write an episode folder: episode.json (inputs, versions, metrics), trajectory.csv, events.jsonl,
    decisions/NNNN/, final_map.yaml/.pgm, episode.png (with --people also people.csv and detections.csv).
    Same seed, same episode.

    SIGINT (Ctrl-C) or SIGTERM ends the episode at the next step as 'interrupted' (exit 130 or 143), and
    --max-wall as 'wall_budget' (exit 0); either way the folder is complete, with "partial": true in
    episode.json. A second signal stops at once.

    \b
      $ symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/paper3.yaml \\
            --planner frontier --seed 3 --max-time 60 -o out/frontier_s3 --json
      $ symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/demo3.yaml \\
            --planner frontier --people configs/people/arena_rooms.yaml --max-time 20 -o out/people
      $ for p in frontier rrt; do symexp simulate maps/arena_blocks/arena_blocks.yaml \\
            --team configs/teams/duo.yaml --starts auto --planner $p --max-time 30 -o out/ep_$p; done
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..config import check_number
    from ..experiments.planners import get_planner
    from ..maps.map_files import load_map
    from ..robots.team import load_poses, load_team
    from ..sim.episode import run_episode, step_count, stop_on_signals
    from ..sim.episode_files import prepare_episode_dir
    from ..sim.people import check_people, load_people
    from ..sim.starts import AUTO, auto_starts, validate_starts

    check_number(max_time, "--max-time", positive=True)
    check_number(stall_limit, "--stall-limit", positive=True)
    if max_wall is not None:
        check_number(max_wall, "--max-wall", positive=True)
    refuse_existing(overwrite, output=output)

    # from here on SIGINT/SIGTERM end the episode cleanly; the handlers are restored when the command ends
    stop = click.get_current_context().with_resource(stop_on_signals())
    world = load_map(world_path)
    team = load_team(team_path)
    if starts_path == AUTO:
        starts = auto_starts(world, team, seed, path=world_path)
        log(f"{planner}: starts (auto, seed {seed}): " + ", ".join(
            f"{rid} ({p[0]:g}, {p[1]:g}, {p[2]:g})" for rid, p in starts.items()), 1)
    else:
        starts = load_poses(starts_path, team) if starts_path else team.start_poses()
    validate_starts(world, team, starts, starts_path or team_path)
    people = load_people(people_path) if people_path else []
    check_people(world, people, people_path)
    tau = team.robots[0].robot.sampling_time
    steps = step_count(max_time, tau)
    if abs(steps * tau - max_time) > 1e-9:
        log(f"{planner}: --max-time {max_time:g} s is not a multiple of the sampling time {tau:g} s: the episode "
            f"runs at most {steps} step(s), {steps * tau:g} s")
    planner_obj = get_planner(planner, **({"coordination": coordination} if planner == "symbolic" else {}))
    created = not Path(output).exists()
    episode_dir = prepare_episode_dir(output, overwrite=overwrite)

    state = {"next_t": 60.0, "round": None, "round_t": -1e9, "status": None, "no_plan": {}}
    # the reservations planner counts decisions where the paper's rounds would be
    decisions = planner == "symbolic" and coordination == "reservations"

    def report(status):
        for ev in status.get("events") or ():
            if ev.get("type") == "decision":  # a plan: its next no_plan is news again
                state["no_plan"].pop(ev.get("robot"), None)
            elif ev.get("type") == "no_plan" and state["no_plan"].get(ev.get("robot")) != ev.get("reason"):
                state["no_plan"][ev.get("robot")] = ev.get("reason")  # said once until it gets a plan
                tried = ", ".join(str(a.get("target")) for a in ev.get("attempts") or [])
                log(f"{planner}: t = {status['t']:g} s: {ev.get('robot')}: no plan, "
                    f"{NO_PLAN_WHY.get(ev.get('reason'), ev.get('reason'))}"
                    f"{' (tried ' + tried + ')' if tried else ''}; it stays parked and tries again later")
                state["status"] = None  # its next attempt is news again
            elif ev.get("type") == "stuck":
                log(f"{planner}: t = {status['t']:g} s: stuck, {NO_PLAN_WHY.get(ev.get('reason'), ev.get('reason'))}"
                    f" ({ev.get('reachable_frontier_m2')} m2 of reachable frontier left)")
        said = status.get("status")
        if said and said != state["status"]:  # the planner's current decision, e.g. "R1: synthesizing target 2/5"
            log(f"{planner}: t = {status['t']:g} s: {said}")
            state["status"] = said
        t, rnd = status["t"], status["round"]
        new_round = rnd is not None and rnd != state["round"] and t - state["round_t"] >= 10.0
        if t >= state["next_t"] or new_round:
            where = "" if rnd is None else (f"{rnd} decision(s), " if decisions else f"round {rnd}, ")
            log(f"{planner}: {where}t = {t:g} s, explored {100 * status['explored_fraction']:.1f} %")
            state["next_t"] = (t // 60.0 + 1) * 60.0
            if new_round:
                state["round"], state["round_t"] = rnd, t

    try:
        episode = run_episode(world, team, planner_obj, episode_dir, seed=seed, max_time=max_time, starts=starts,
                              world_path=world_path, starts_path=starts_path, stall_limit=stall_limit,
                              planner_name=planner, progress=report, disturbance=disturbance, max_wall=max_wall,
                              stop=stop, name=arena, localization=localization, people=people,
                              people_path=people_path)
    except BaseException as exc:  # nothing partial: remove the folder this run created (a full disk, a bug)
        if created:
            shutil.rmtree(output, ignore_errors=True)
        if isinstance(exc, OSError):
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO):  # the disk, not the input: exit 1
                raise SymexpFailure(f"{output}: cannot write the episode: {exc.strerror or exc}") from None
            raise InputError(f"cannot write the episode: {exc.strerror or exc}", output) from None
        raise
    m = episode["metrics"]
    log(f"{planner}: {m['termination']} after {m['exploration_time_s']:g} s, explored "
        f"{100 * m['explored_fraction']:.1f} %, collisions {m['robot_obstacle_collisions']} robot-obstacle / "
        f"{m['robot_robot_collisions']} robot-robot"
        + (f", person contacts {m['robot_person_contacts']} ({m['robot_caused_person_contacts']} robot-caused)"
           if people else "") + f"; wrote {output} ({episode['timing']['wall_s']:.1f} s wall)")
    if as_json:
        keys = ("termination", "exploration_time_s", "explored_fraction", "explored_area_m2",
                "robot_obstacle_collisions", "robot_robot_collisions", "min_clearance_m", "min_separation_m",
                "min_separation_inf_m", "rounds", "T90_s", "T99_s", "path_length_total_m", "overlap_rate",
                "robot_person_contacts", "robot_caused_person_contacts", "min_person_clearance_m")
        emit_json({"episode": str(output), "name": episode["inputs"]["name"], "planner": planner, "seed": seed,
                   "partial": episode["partial"], "starts": episode["inputs"]["starts"],
                   **{k: m.get(k) for k in keys}})
    if m["termination"] == "interrupted":
        log(f"symexp: interrupted; the episode in {output} is partial")
        raise SystemExit(128 + int(stop.signum or signal.SIGINT))
