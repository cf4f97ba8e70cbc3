"""`symexp export`: an episode folder as a ROS bag for Foxglove or rviz (library: ``ros.export``)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log


@click.command("export")
@click.argument("episode", metavar="EPISODE", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True, metavar="OUT",
              help="episode.mcap (one MCAP file), episode.bag (ROS1) or DIR/ (a rosbag2 folder); must be new.")
@click.option("--storage", type=click.Choice(["mcap", "sqlite3"]), default="mcap", show_default=True,
              help="Storage of a rosbag2 folder.")
@click.option("--world", "world_path", metavar="MAP",
              help="The true map for the re-cast lidar, when the episode's inputs.world.path is not found.")
@click.option("--no-scan", is_flag=True, help="Leave out the re-cast LaserScan topics.")
@json_option
def export(episode, output, storage, world_path, no_scan, as_json):
    """Write an episode (simulate or run --rosbridge) as a bag: /map, /tf, /<id>/odom, /<id>/cmd_vel,
    /targets (MarkerArray) and /<id>/scan, stamped with simulated time (README, "ROS interop").

    \b
      $ symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/duo.yaml --planner frontier -o ep/
      $ symexp export ep/ -o ep.mcap && foxglove-studio ep.mcap
      $ symexp export ep/ -o ep_bag/ --storage sqlite3 && ros2 bag info ep_bag
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..errors import InputError
    from ..ros.export import export_episode

    try:
        summary = export_episode(episode, output, storage=storage, world_path=world_path, scans=not no_scan)
    except OSError as exc:
        raise InputError(f"cannot write the bag: {exc.strerror or exc}", output) from None
    if summary["scan"] != "re-cast on the true map":
        log(f"no /<id>/scan topics: {summary['scan']}")
    log(f"wrote {output}: " + ", ".join(f"{t} {n}" for t, n in summary["topics"].items()), 1)
    if as_json:
        emit_json({"episode": episode, "output": output, **summary})
