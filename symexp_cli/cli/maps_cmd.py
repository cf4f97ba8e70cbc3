"""`symexp ingest`, `symexp info` and `symexp merge`: the map stage (library: ``maps.occupancy``)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import InputError
from .common import emit_json, json_option, log, overwrite_option, refuse_existing

_threshold_rule_option = click.option(
    "--threshold-rule",
    type=click.Choice(["ros1", "nav2"]),
    default="ros1",
    show_default=True,
    help="ros1: ROS1 map_server / nav2 humble rule (p > occupied_thresh, p < free_thresh); "
    "nav2: nav2 rolling rule (p >= occupied_thresh, p <= free_thresh).",
)
_ignore_yaw_option = click.option(
    "--ignore-yaw",
    is_flag=True,
    help="Accept a ROS map whose origin has a non-zero yaw and use it in its own (unrotated) frame.",
)


def _load(path: str, threshold_rule: str, ignore_yaw: bool):
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..maps.map_files import load_map

    return load_map(path, threshold_rule=threshold_rule, ignore_yaw=ignore_yaw)


def _write(what, path, writer) -> None:
    """Run ``writer()``; an OS error (a folder in the way, no permission) is bad input naming ``path``."""
    try:
        writer()
    except OSError as exc:
        raise InputError(f"cannot write {what}: {exc.strerror or exc}", path) from None


def _save(m, path: str) -> str:
    """Write ``m`` to ``path``: a ROS map for .yaml/.yml, else a map.npz. Returns what was written."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..maps.map_files import save_npz
    from ..maps.ros_yaml import save_ros_map

    if path == "-":
        raise InputError("a map is a binary file and cannot go to stdout; give a file name", "-")
    if Path(path).suffix.lower() in (".yaml", ".yml"):
        _write("ROS map", path, lambda: save_ros_map(m, path))
        return "ros"
    _write("map", path, lambda: save_npz(m, path))
    return "npz"


def _summary_lines(path: str, s: dict) -> list[str]:
    ox, oy = s["origin"]
    return [
        f"map:        {path}",
        f"size:       {s['cols']} x {s['rows']} cells (cols x rows), {s['width_m']:g} m x {s['height_m']:g} m",
        f"resolution: {s['resolution']:g} m/cell",
        f"origin:     ({ox:g}, {oy:g}) m (lower-left corner of cell 0, 0)",
        f"free:       {100 * s['free_fraction']:.1f} % ({s['free_cells']} cells)",
        f"occupied:   {100 * s['occupied_fraction']:.1f} % ({s['occupied_cells']} cells)",
        f"unknown:    {100 * s['unknown_fraction']:.1f} % ({s['unknown_cells']} cells)",
        "free box:   " + ("none (no free cell)" if s.get("free_bbox_m") is None else
                           "x [{:g}, {:g}] m, y [{:g}, {:g}] m (bounding box of the free cells)".format(
                               *s["free_bbox_m"])),
        f"digest:     {s['digest']}",
    ]


@click.command("ingest")
@click.argument("map_path", metavar="MAP")
@click.option("-o", "--output", metavar="MAP.npz", help="Write the normalized map (map.npz) here.")
@click.option(
    "--ros", "ros_output", metavar="OUT.yaml", help="Also write a ROS map (OUT.yaml + OUT.pgm, map_saver values)."
)
@_threshold_rule_option
@_ignore_yaw_option
@click.option("--topic", default="/map", show_default=True, help="Bags: the nav_msgs/OccupancyGrid topic.")
@click.option("--time", "time_s", type=float, metavar="T",
              help="Bags: the last message at or before T seconds after the bag's first message.")
@click.option("--last", is_flag=True, help="Bags: the last message of the topic.")
@click.option("--list", "list_topics", is_flag=True, help="Bags: print the OccupancyGrid topics and counts.")
@click.option("--free", "free_value", type=click.IntRange(0, 100), default=25, show_default=True,
              help="Bags: values 0..FREE are free (map_saver's --free).")
@click.option("--occ", "occ_value", type=click.IntRange(0, 100), default=65, show_default=True,
              help="Bags: values OCC..100 are occupied (map_saver's --occ).")
@overwrite_option
@json_option
def ingest(map_path, output, ros_output, threshold_rule, ignore_yaw, topic, time_s, last, list_topics,
           free_value, occ_value, overwrite, as_json):
    """Read a ROS map (YAML + PGM/PNG), a map.npz or a bag's OccupancyGrid and write the normalized map.

    The grid is exactly what ROS map_server publishes for the YAML (see maps/FORMAT.md); --ros writes a ROS
    map back that loads to the identical grid. Give -o, --ros or both. A bag (ROS1 .bag, rosbag2 folder,
    .mcap or .db3; needs the 'ros' extra) gives the map that map_saver would save from the message.

    \b
      $ symexp ingest maps/aws_bookstore/map.yaml -o map.npz --json
      $ symexp ingest map.npz --ros for_nav2.yaml
      $ symexp ingest slam_run/ --list
      $ symexp ingest slam_run/ --topic /map --last -o slam_map.npz

    for_nav2.yaml loads in nav2 as it is: ros2 run nav2_map_server map_server --ros-args -p
    yaml_filename:=for_nav2.yaml
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..ros.bags import is_bag

    bag = is_bag(map_path)
    if list_topics:
        if not bag:
            raise InputError("--list needs a bag (.bag, .mcap, .db3 or a rosbag2 folder)", map_path)
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..ros.bags import list_grid_topics

        topics = list_grid_topics(map_path)
        if as_json:
            emit_json({"bag": map_path, "topics": topics})
        else:
            for t in topics:
                click.echo(f"{t['topic']}\t{t['count']}")
            if not topics:
                log(f"{map_path}: no nav_msgs/OccupancyGrid topic")
        return
    if not bag and (time_s is not None or last):
        raise InputError("--time and --last apply to bags only", map_path)
    if not output and not ros_output:
        raise click.UsageError("nothing to write: give -o MAP.npz and/or --ros OUT.yaml")
    if output == "-":
        raise InputError("a map.npz is binary and cannot go to stdout; give a file name", "-")
    if ros_output is not None and Path(ros_output).suffix.lower() not in (".yaml", ".yml"):
        raise InputError("--ros needs a file name ending in .yaml or .yml", ros_output)
    refuse_existing(overwrite, output=output,
                    ros=None if ros_output is None else [ros_output, Path(ros_output).with_suffix(".pgm")])
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..maps.map_files import save_npz
    from ..maps.merge import map_summary
    from ..maps.ros_yaml import save_ros_map

    if bag:
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..ros.bags import read_grid_map

        m = read_grid_map(map_path, topic, time_s=time_s, last=last, free=free_value, occupied=occ_value,
                          ignore_yaw=ignore_yaw)
    else:
        m = _load(map_path, threshold_rule, ignore_yaw)
    if output:
        _write("map", output, lambda: save_npz(m, output))
        log(f"wrote {output}")
    if ros_output:
        _write("ROS map", ros_output, lambda: save_ros_map(m, ros_output))
        log(f"wrote {ros_output} and {Path(ros_output).with_suffix('.pgm').name}")
    summary = map_summary(m)
    if as_json:
        emit_json({"map": map_path, "output": output, "ros": ros_output, **summary})
    else:
        log(
            f"{map_path}: {summary['cols']} x {summary['rows']} cells at {summary['resolution']:g} m, "
            f"free {100 * summary['free_fraction']:.1f} %, occupied {100 * summary['occupied_fraction']:.1f} %, "
            f"unknown {100 * summary['unknown_fraction']:.1f} %"
        )


@click.command("info")
@click.argument("map_path", metavar="MAP")
@_threshold_rule_option
@_ignore_yaw_option
@json_option
def info(map_path, threshold_rule, ignore_yaw, as_json):
    """Print a map's size, resolution, origin, free/occupied/unknown fractions, the bounding box of its free
    cells (where start poses can go) and its digest.

    \b
      $ symexp info maps/arena_blocks/arena_blocks.yaml
      $ symexp info maps/arena_rooms/partial.yaml --json
      $ for m in maps/*/*.yaml; do symexp info "$m" --json; done > maps.jsonl
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..maps.merge import free_bounding_box, map_summary

    m = _load(map_path, threshold_rule, ignore_yaw)
    summary = {**map_summary(m), "free_bbox_m": free_bounding_box(m)}
    if as_json:
        emit_json({"map": map_path, **summary})
    else:
        click.echo("\n".join(_summary_lines(map_path, summary)))


@click.command("merge")
@click.argument("map_paths", metavar="MAP...", nargs=-1, required=True)
@click.option("-o", "--output", required=True, metavar="MERGED.npz", help="Merged map: .npz, or .yaml for a ROS map.")
@_threshold_rule_option
@_ignore_yaw_option
@overwrite_option
@json_option
def merge(map_paths, output, threshold_rule, ignore_yaw, overwrite, as_json):
    """Merge maps of the same grid (paper II-D, Remark 2.3): occupied if any map says occupied, else free if
    any says free, else unknown.

    \b
      $ symexp merge maps/arena_rooms/partial.yaml maps/arena_rooms/arena_rooms.yaml -o merged.npz --json
      $ symexp merge maps/arena_rooms/partial.yaml merged.npz -o merged.yaml   # a ROS map again
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..maps.merge import map_summary, merge_maps

    ros = Path(output).suffix.lower() in (".yaml", ".yml")
    refuse_existing(overwrite, output=[output, Path(output).with_suffix(".pgm") if ros else None])
    maps = [_load(p, threshold_rule, ignore_yaw) for p in map_paths]
    merged = merge_maps(maps, names=list(map_paths))
    _save(merged, output)
    log(f"wrote {output} (merged {len(maps)} maps)")
    if as_json:
        emit_json({"maps": list(map_paths), "output": output, **map_summary(merged)})
