"""Generate symexp's own arenas (TurtleBot3 scale, like the paper's): ``python maps/make_arenas.py``.

Deterministic: the same code always writes byte-identical files. Each arena is drawn on a grid with
resolution 0.05 m by marking boxes given in metres; **a cell belongs to a box when its centre lies in the
closed box** (``lo <= centre <= hi`` per axis), so a box whose edges sit on cell edges covers exactly the cells
inside it. The maps are written with ``symexp_cli.maps.save_ros_map`` (P5, map_saver values 254 free /
0 occupied / 205 unknown, thresholds 0.65 / 0.196), followed by a SOURCE.txt describing them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from symexp_cli.maps.occupancy import FREE, OCCUPIED, OccupancyMap, UNKNOWN  # noqa: E402
from symexp_cli.maps.ros_yaml import load_ros_map, save_ros_map  # noqa: E402

RES = 0.05


class Canvas:
    """A grid of ``rows x cols`` cells at ``RES`` with lower-left corner ``origin``, filled with ``fill``."""

    def __init__(self, width_m: float, height_m: float, origin=(0.0, 0.0), fill=FREE):
        self.cols = int(round(width_m / RES))
        self.rows = int(round(height_m / RES))
        self.origin = origin
        self.occ = np.full((self.rows, self.cols), fill, dtype=np.int8)
        self.xc = origin[0] + (np.arange(self.cols) + 0.5) * RES  # cell-centre x per column
        self.yc = origin[1] + (np.arange(self.rows) + 0.5) * RES  # cell-centre y per row

    def box(self, x0, x1, y0, y1, value=OCCUPIED):
        """Set every cell whose centre lies in the closed box [x0, x1] x [y0, y1] (metres)."""
        cols = (self.xc >= x0) & (self.xc <= x1)
        rows = (self.yc >= y0) & (self.yc <= y1)
        self.occ[np.ix_(rows, cols)] = value

    def walls(self, x0, x1, y0, y1, thickness=0.1):
        """Outer walls: the cells within ``thickness`` of the border of [x0, x1] x [y0, y1]."""
        t = thickness
        self.box(x0, x0 + t, y0, y1)
        self.box(x1 - t, x1, y0, y1)
        self.box(x0, x1, y0, y0 + t)
        self.box(x0, x1, y1 - t, y1)

    def map(self) -> OccupancyMap:
        return OccupancyMap(self.occ, RES, self.origin)


def arena_blocks() -> tuple[OccupancyMap, str]:
    """The synthesis benchmark problem: 6 m x 6 m, walls 0.1 m, blocks [1.5,2]x[0,4] and [3.5,4]x[2,6]."""
    c = Canvas(6.0, 6.0)
    c.walls(0.0, 6.0, 0.0, 6.0)
    for box in ((1.5, 2.0, 0.0, 4.0), (3.5, 4.0, 2.0, 6.0)):
        c.box(*box)
    return c.map(), " ".join("""
        geometry: 6 m x 6 m arena, origin (0, 0), resolution 0.05 m (120 x 120 cells); outer walls 0.1 m thick
        (cells whose centre is within 0.1 m of the border); two occupied blocks [1.5, 2.0] x [0, 4] and
        [3.5, 4.0] x [2, 6] (metres); everything else free, no unknown cells. This is exactly the synthesis
        benchmark problem.""".split())


def arena_rooms() -> tuple[OccupancyMap, str]:
    """About 5 m x 4 m: three rooms joined by 0.8 m doorways, two boxes, a one-cell ring of unknown outside."""
    c = Canvas(5.1, 4.1, origin=(-0.05, -0.05), fill=FREE)
    c.box(-0.05, 5.05, -0.05, 4.05, UNKNOWN)  # everything unknown first; the arena is carved out below
    c.box(0.0, 5.0, 0.0, 4.0, FREE)
    c.walls(0.0, 5.0, 0.0, 4.0)
    walls = [(1.95, 2.05, 0.0, 1.4), (1.95, 2.05, 2.2, 4.0),   # west room | east part, doorway y in [1.4, 2.2]
             (2.05, 3.3, 1.95, 2.05), (4.1, 5.0, 1.95, 2.05)]  # south-east | north-east, doorway x in [3.3, 4.1]
    boxes = [(0.6, 1.1, 2.6, 3.1), (3.8, 4.3, 0.5, 0.9)]
    for box in walls + boxes:
        c.box(*box)
    return c.map(), " ".join("""
        geometry: 5 m x 4 m arena [0, 5] x [0, 4] inside a one-cell ring of unknown (205) cells, so the grid is
        5.1 m x 4.1 m with origin (-0.05, -0.05), resolution 0.05 m (102 x 82 cells). Outer walls 0.1 m thick.
        Three rooms: west [0, 2] x [0, 4], south-east [2, 5] x [0, 2], north-east [2, 5] x [2, 4]; partition
        walls 0.1 m thick (x in [1.95, 2.05]; y in [1.95, 2.05] for x >= 2.05) with doorways 0.8 m wide
        (west wall y in [1.4, 2.2]; east wall x in [3.3, 4.1]). Box obstacles [0.6, 1.1] x [2.6, 3.1] and
        [3.8, 4.3] x [0.5, 0.9].""".split())


def arena_corridor() -> tuple[OccupancyMap, str]:
    """6 m x 4 m: an east-west corridor with three side bays to the south and a pillar hall to the north.

    Every space is at least 1.2 m across, so a TurtleBot3-size robot has room for a safe frontier target
    (T, its one-step safety window S and the radius need about a 1 m square; paper section III-A).
    """
    c = Canvas(6.0, 4.0)
    c.walls(0.0, 6.0, 0.0, 4.0)
    # Corridor y in [1.4, 2.6] between two walls 0.1 m thick: south wall y in [1.3, 1.4], north y in [2.6, 2.7].
    south_doors = [(0.6, 1.4), (2.6, 3.4), (4.6, 5.4)]
    north_doors = [(1.5, 2.3), (3.9, 4.7)]
    for y0, y1, doors in ((1.3, 1.4, south_doors), (2.6, 2.7, north_doors)):
        edges = [0.0] + [e for d in doors for e in d] + [6.0]
        for x0, x1 in zip(edges[0::2], edges[1::2]):
            c.box(x0, x1, y0, y1)
    # Bays to the south, separated by walls 0.1 m thick at x in [1.95, 2.05] and [3.95, 4.05].
    c.box(1.95, 2.05, 0.0, 1.4)
    c.box(3.95, 4.05, 0.0, 1.4)
    # Pillars 0.2 m x 0.2 m in the northern hall y in [2.7, 3.9].
    for x in (1.0, 3.0, 5.0):
        c.box(x - 0.1, x + 0.1, 3.2, 3.4)
    return c.map(), " ".join("""
        geometry: 6 m x 4 m arena, origin (0, 0), resolution 0.05 m (120 x 80 cells), outer walls 0.1 m thick.
        An east-west corridor y in [1.4, 2.6] between walls y in [1.3, 1.4] and [2.6, 2.7]. South of it three
        bays (x in [0.1, 1.95], [2.05, 3.95], [4.05, 5.9], y in [0.1, 1.3]) entered through 0.8 m doorways at
        x in [0.6, 1.4], [2.6, 3.4], [4.6, 5.4]; north of it a hall y in [2.7, 3.9] entered through 0.8 m
        doorways at x in [1.5, 2.3] and [3.9, 4.7], with pillars 0.2 m x 0.2 m centred at (1, 3.3), (3, 3.3),
        (5, 3.3). No unknown cells.""".split())


ARENAS = {"arena_blocks": arena_blocks, "arena_rooms": arena_rooms, "arena_corridor": arena_corridor}


def source_text(name: str, m: OccupancyMap, description: str) -> str:
    f = m.fractions()
    return (
        f"name: {name}\n"
        "source: made for symexp (not copied from elsewhere)\n"
        "licence: Apache-2.0\n"
        "generated_by: maps/make_arenas.py (deterministic; run `python maps/make_arenas.py` from the repository root)\n"
        "rule: a cell belongs to a box when its centre lies in the closed box\n"
        f"{description}\n"
        f"image: {name}.pgm P5 {m.shape[1]}x{m.shape[0]} px, maxval 255, map_saver values 254 free / 0 occupied / "
        "205 unknown\n"
        f"yaml: resolution={m.resolution} origin=[{m.origin[0]}, {m.origin[1]}, 0.0] mode=trinary negate=0 "
        "occupied_thresh=0.65 free_thresh=0.196\n"
        f"extent_m: {m.width_m:g} x {m.height_m:g}\n"
        "trinary classification with this yaml (ROS1 / nav2 rule), fractions occupied/free/unknown: "
        f"{f['occupied']:.3f} / {f['free']:.3f} / {f['unknown']:.3f}\n"
        f"digest: {m.digest}\n"
    )


def main() -> None:
    for name, make in ARENAS.items():
        m, description = make()
        folder = HERE / name
        folder.mkdir(exist_ok=True)
        save_ros_map(m, folder / f"{name}.yaml")
        if load_ros_map(folder / f"{name}.yaml") != m:
            raise SystemExit(f"{name}: the written map does not read back identically")
        (folder / "SOURCE.txt").write_text(source_text(name, m, description), encoding="utf-8")
        print(f"wrote {folder.relative_to(HERE.parent)}: {m.shape[1]} x {m.shape[0]} cells")


if __name__ == "__main__":
    main()
