"""`symexp run --rosbridge`: the planner as a live ROS controller (library: ``ros.rosbridge``)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log, overwrite_option, refuse_existing
from .simulate_cmd import PLANNER_CHOICES


@click.command("run")
@click.option("--rosbridge", "url", required=True, metavar="ws://HOST:PORT", help="The rosbridge v2 server.")
@click.option("--team", "team_path", required=True, type=click.Path(dir_okay=False), help="Team YAML.")
@click.option("--planner", default="symbolic", show_default=True, type=click.Choice(PLANNER_CHOICES))
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="Episode folder to write.")
@click.option("--map-topic", default="/map", show_default=True, help="The nav_msgs/OccupancyGrid topic.")
@click.option("--max-time", default=1800.0, show_default=True, type=float, help="Sampling instants x tau at most.")
@click.option("--period", type=float, help="Wall seconds per sampling instant (default: the sampling time). "
              "Shorter only against a simulator that steps on each command.")
@click.option("--stale", "stale_s", default=2.0, show_default=True, type=float,
              help="Stop when a robot's odometry is older than this many seconds when an input is due.")
@click.option("--connect-timeout", default=10.0, show_default=True, type=float,
              help="Seconds to wait for the server, the first map and every robot's odometry.")
@click.option("--reconnect", "reconnect_s", default=5.0, show_default=True, type=float,
              help="After a dropped connection, seconds to wait for a reconnect to deliver the zero Twist.")
@click.option("--hold-slack", "hold_slack_s", default=0.02, show_default=True, type=float,
              help="Send the zero Twist this many seconds after a command's period ends if no new command is out.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the planner's random draws.")
@overwrite_option
@json_option
def run(url, team_path, planner, output, map_topic, max_time, period, stale_s, connect_timeout, reconnect_s,
        hold_slack_s, seed, overwrite, as_json):
    """Drive robots through rosbridge: subscribe MAP_TOPIC and /<id>/odom, publish /<id>/cmd_vel (Twist)
    every sampling period from the planner; stop every robot (zero Twist) on a planner failure, stale
    odometry, a changed map frame or a dropped connection (exit 1). Writes an episode folder like simulate.

    \b
      $ ros2 launch rosbridge_server rosbridge_websocket_launch.xml &
      $ symexp run --rosbridge ws://localhost:9090 --team configs/teams/duo.yaml -o live/ --max-time 600
      $ symexp export live/ -o live.mcap
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..experiments.planners import get_planner
    from ..robots.team import load_team
    from ..ros.rosbridge import run_live

    refuse_existing(overwrite, output=output)
    team = load_team(team_path)
    episode = run_live(url, team, get_planner(planner), output, planner_name=planner, team_path=team_path,
                       period=period, max_time=max_time, overwrite=overwrite, stale_s=stale_s, connect_timeout=connect_timeout, reconnect_s=reconnect_s,
                       hold_slack_s=hold_slack_s, seed=seed,
                       map_topic=map_topic, log=log)
    m = episode["metrics"]
    log(f"{planner}: {m['termination']} after {m['exploration_time_s']:g} s; wrote {output}")
    if as_json:
        emit_json({"episode": str(output), "planner": planner, **m})
