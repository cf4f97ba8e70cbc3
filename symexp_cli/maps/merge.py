"""Operations on whole maps: the paper's merged map (section II-D, Remark 2.3) and the simulator's merge of
certified maps, conservative coarsening, and the summary ``symexp info`` prints."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import InputError
from .occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap


def merge_maps(maps: Sequence[OccupancyMap], names: Sequence[str] | None = None) -> OccupancyMap:
    """The paper's merged map (section II-D, Remark 2.3), cell by cell: ``symexp merge`` of users' SLAM maps.

    Occupied where any map says occupied; else free where any map says free; else unknown. All maps must
    share shape, resolution and origin (resolution equal to 1e-9 relative, origin to 1e-6 cells); the result
    takes the first map's. ``names`` (e.g. file names) only label the maps in error messages. A SLAM map's
    free and occupied marks carry no guarantee, so an obstacle seen by any robot wins (safety first).

    >>> a = OccupancyMap(np.array([[0, -1, 1]]), 1.0, (0.0, 0.0))
    >>> b = OccupancyMap(np.array([[1, 0, -1]]), 1.0, (0.0, 0.0))
    >>> merge_maps([a, b]).occ.tolist()
    [[1, 0, 1]]
    """
    return _merge(maps, names, FREE, OCCUPIED)


def merge_certified(maps: Sequence[OccupancyMap], names: Sequence[str] | None = None) -> OccupancyMap:
    """The merge of maps whose free marks are certificates (the simulator's robots, ``sim.sensing``): free
    where any map says free; else occupied where any map says occupied; else unknown ("free wins, then
    occupied, then unknown"). Grids are checked as in ``merge_maps``.

    A robot frees a cell only when a true ray certainly crossed it, while an occupied mark may be a noisy or
    mislocalized reading; under the max rule such a mark of one robot could turn a cell another robot had
    certified free occupied, under a plan made on it (issue 22). Here a known-free cell stays free. With exact
    ranges and poses no cell is both free and occupied, and the two merges agree.

    >>> seen = [OccupancyMap(np.array([[0, 1, -1, -1]]), 1.0, (0.0, 0.0)),
    ...         OccupancyMap(np.array([[1, 1, 0, -1]]), 1.0, (0.0, 0.0))]
    >>> merge_certified(seen).occ.tolist(), merge_maps(seen).occ.tolist()
    ([[0, 1, 0, -1]], [[1, 1, 0, -1]])
    """
    return _merge(maps, names, OCCUPIED, FREE)


def _merge(maps: Sequence[OccupancyMap], names: Sequence[str] | None, weaker: int, stronger: int) -> OccupancyMap:
    """Cell by cell: ``stronger`` where any map says it, else ``weaker`` where any map says it, else unknown,
    after checking that the maps share one grid (``merge_maps``; ``InputError`` naming the map otherwise)."""
    maps = list(maps)
    if not maps:
        raise InputError("no maps to merge")
    if names is not None and len(names) != len(maps):
        raise ValueError("names must have one entry per map")

    def label(i):
        return f"map {i + 1}" + (f" ({names[i]})" if names is not None else "")

    def fail(i, message):
        if names is None:
            raise InputError(f"{label(i)}: {message}")
        raise InputError(message, names[i])

    first = maps[0]
    for i, m in enumerate(maps[1:], start=1):
        if m.shape != first.shape:
            fail(i, f"shape {m.shape} differs from {label(0)} shape {first.shape}")
        if not math.isclose(m.resolution, first.resolution, rel_tol=1e-9, abs_tol=0.0):
            fail(i, f"resolution {m.resolution!r} differs from {label(0)} resolution {first.resolution!r}")
        tol = 1e-6 * first.resolution
        if abs(m.origin[0] - first.origin[0]) > tol or abs(m.origin[1] - first.origin[1]) > tol:
            fail(i, f"origin {m.origin!r} differs from {label(0)} origin {first.origin!r}")
    stack = np.stack([m.occ for m in maps])
    out = np.full(first.shape, UNKNOWN, dtype=np.int8)
    out[(stack == weaker).any(axis=0)] = weaker
    out[(stack == stronger).any(axis=0)] = stronger
    return OccupancyMap(out, first.resolution, first.origin)


def coarsen(m: OccupancyMap, factor: int) -> OccupancyMap:
    """The map at ``factor`` times its cell size, conservatively: a coarse cell is free only if every cell it
    covers is free, occupied if any is occupied, unknown otherwise (so it holds an unknown cell). The last
    rows and columns that do not fill a coarse cell are dropped (outside the map: an obstacle to planners);
    the factor is at most the map's smaller side.
    Whatever is clear of non-free coarse cells is clear of non-free fine cells, so plans made on the coarse
    map are safe on the fine one; the origin is kept.

    >>> fine = OccupancyMap(np.array([[0, 0, 0], [0, -1, 0], [1, 0, 0]], np.int8), 0.05, (0.0, 0.0))
    >>> coarsen(fine, 2).occ.tolist(), coarsen(fine, 2).resolution
    ([[-1]], 0.1)
    """
    occ = np.asarray(m.occ)
    f = min(int(factor), *occ.shape)
    if f <= 1:
        return m
    rows, cols = occ.shape[0] // f, occ.shape[1] // f
    blocks = occ[: rows * f, : cols * f].reshape(rows, f, cols, f)
    coarse = np.where((blocks == 1).any(axis=(1, 3)), 1, np.where((blocks == 0).all(axis=(1, 3)), 0, -1))
    return OccupancyMap(occ=coarse.astype(np.int8), resolution=m.resolution * f, origin=m.origin)


def map_summary(m: OccupancyMap) -> dict:
    """What ``symexp info`` prints: size in cells and metres, resolution, origin, class fractions, digest."""
    rows, cols = m.shape
    fractions = m.fractions()
    return {
        "rows": rows,
        "cols": cols,
        "width_m": m.width_m,
        "height_m": m.height_m,
        "resolution": m.resolution,
        "origin": [m.origin[0], m.origin[1]],
        "free_fraction": fractions["free"],
        "occupied_fraction": fractions["occupied"],
        "unknown_fraction": fractions["unknown"],
        "free_cells": int(np.count_nonzero(m.occ == FREE)),
        "occupied_cells": int(np.count_nonzero(m.occ == OCCUPIED)),
        "unknown_cells": int(np.count_nonzero(m.occ == UNKNOWN)),
        "digest": m.digest,
    }


def free_bounding_box(m: OccupancyMap):
    """``[xmin, xmax, ymin, ymax]`` (m) of the union of the map's free cells (closed cell boxes), or ``None``
    when no cell is free."""
    rows, cols = np.nonzero(np.asarray(m.occ) == FREE)
    if rows.size == 0:
        return None
    ox, oy = (float(v) for v in m.origin)
    res = float(m.resolution)
    return [round(ox + res * int(cols.min()), 9), round(ox + res * (int(cols.max()) + 1), 9),
            round(oy + res * int(rows.min()), 9), round(oy + res * (int(rows.max()) + 1), 9)]
