"""Arena names: what episodes, sweeps and reports call a map."""

from __future__ import annotations

from pathlib import Path

# map_saver (ROS1 map_server and nav2) writes map.yaml + map.pgm unless told otherwise, so held-out maps are
# often all called "map": their folder is the better name.
DEFAULT_MAP_STEMS = ("map",)


def arena_name(map_path) -> str:
    """The arena's name for ``map_path``: the file's stem (``maps/arena_rooms/arena_rooms.yaml`` ->
    ``arena_rooms``), or its folder's name when the stem is map_saver's default ``map``
    (``held_out/office_3/map.yaml`` -> ``office_3``); ``"map"`` when there is no path or no folder."""
    if map_path is None:
        return "map"
    p = Path(map_path)
    if p.stem.lower() in DEFAULT_MAP_STEMS:
        parent = p.resolve().parent.name if not p.parent.name else p.parent.name
        return parent or p.stem
    return p.stem
