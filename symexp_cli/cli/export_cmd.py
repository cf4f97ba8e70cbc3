"""`symexp export`: an episode folder as a ROS bag for Foxglove or rviz (library: ``ros.export``)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log, overwrite_option, refuse_existing


@click.command("export")
@click.argument("episode", metavar="EPISODE", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True, metavar="OUT",
              help="episode.mcap (one MCAP file), episode.bag (ROS1) or DIR/ (a rosbag2 folder).")
@click.option("--storage", type=click.Choice(["mcap", "sqlite3"]), default="mcap", show_default=True,
              help="Storage of a rosbag2 folder.")
@click.option("--world", "world_path", metavar="MAP",
              help="The true map for the re-cast lidar, when the episode's inputs.world.path is not found.")
@click.option("--no-scan", is_flag=True, help="Leave out the re-cast LaserScan topics.")
@click.option("--start-time", metavar="TIME",
              help="Stamp of the first sampling instant: seconds since 1970 or ISO 8601 (2026-01-31T12:00:00Z). "
                   "Default: the episode's wall-clock start.")
@click.option("--map-period", type=click.FloatRange(min=0.0, min_open=True), default=5.0, show_default=True,
              metavar="SECONDS", help="Publish the merged /map at most this often while it changes (and at the end).")
@overwrite_option
@json_option
def export(episode, output, storage, world_path, no_scan, start_time, map_period, overwrite, as_json):
    """Write an episode (simulate or run --rosbridge) as a bag: the merged /map (latched), /planner/map,
    /frontiers, /targets and /tubes (MarkerArray), /clock, /tf_static and /tf (map -> <id>/odom ->
    <id>/base_link), /<id>/odom, /<id>/cmd_vel (the command), /<id>/achieved_vel and /<id>/scan, stamped
    from --start-time (README, "ROS interop").

    \b
      $ symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/duo.yaml --planner frontier -o ep/
      $ symexp export ep/ -o ep.mcap && foxglove-studio ep.mcap
      $ symexp export ep/ -o ep_bag/ --storage sqlite3 --start-time 2026-01-31T12:00:00Z && ros2 bag info ep_bag
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..errors import InputError
    from ..ros.export import export_episode, parse_start_time

    start = parse_start_time(start_time) if start_time is not None else None
    refuse_existing(overwrite, output=output)
    try:
        summary = export_episode(episode, output, storage=storage, world_path=world_path, scans=not no_scan,
                                 start_time=start, map_period=map_period, overwrite=overwrite)
    except OSError as exc:
        raise InputError(f"cannot write the bag: {exc.strerror or exc}", output) from None
    if summary["scan"] != "re-cast on the true map":
        log(f"export: no /<id>/scan topics: {summary['scan']}")
    for note in summary["notes"]:
        log(f"export: {note}")
    topics = summary["topics"]
    log(f"wrote {output}: {sum(topics.values())} messages on {len(topics)} topics, {summary['duration_s']:g} s "
        f"from {summary['start_time']:.3f} (seconds since 1970)")
    log("export: " + ", ".join(f"{t} {n}" for t, n in topics.items()), 1)
    if as_json:
        emit_json({"episode": episode, "output": output, **summary})
