"""The merged map over time (paper II-D: the team's map M grows as the robots sense), stored as a change log.

An episode's merged map changes a little at every sampling instant, so storing it whole at every instant
would cost ``steps x cells``. ``map_history.npz`` stores only the changes, exactly::

    format      "symexp-map-history/1"
    shape       int64 (2,)   rows, cols of the grid (row 0 = lowest y, as ``OccupancyMap``)
    resolution  float64      metres per cell
    origin      float64 (2,) world position of the lower-left corner of cell (0, 0)
    tau         float64      seconds per sampling instant (step k is at t = k * tau)
    step        int32 (E,)   the sampling instant of each change, non-decreasing
    cell        int64 (E,)   the changed cell, flat row-major index ``row * cols + col``
    value       int8 (E,)    its value from that instant on (-1 unknown, 0 free, 1 occupied)

The map at step ``k`` is the all-unknown grid with every change of a step ``<= k`` applied in order. Readers
(``symexp export``'s ``/map``, ``symexp animate``) need numpy alone.

>>> h = MapHistory((1, 3), 0.5, (0.0, 0.0), 1.0)
>>> h.record(0, np.array([[0, -1, -1]], dtype=np.int8))
>>> h.record(2, np.array([[0, 1, -1]], dtype=np.int8))
>>> [(k, occ.tolist()) for k, occ in h.maps_at([0, 1, 2])]
[(0, [[0, -1, -1]]), (1, [[0, -1, -1]]), (2, [[0, 1, -1]])]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fileio import read_npz, write_npz
from .occupancy import UNKNOWN, OccupancyMap

FORMAT = "symexp-map-history/1"
FILE_NAME = "map_history.npz"


class MapHistory:
    """A merged map's change log: ``record`` it at every sampling instant, ``maps_at`` replays it."""

    def __init__(self, shape, resolution: float, origin, tau: float):
        self.shape = (int(shape[0]), int(shape[1]))
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.tau = float(tau)
        self._last = np.full(self.shape, UNKNOWN, dtype=np.int8)
        self._steps: list[np.ndarray] = []
        self._cells: list[np.ndarray] = []
        self._values: list[np.ndarray] = []

    @classmethod
    def for_map(cls, m: OccupancyMap, tau: float) -> "MapHistory":
        """An empty history on the grid of ``m``."""
        return cls(m.shape, m.resolution, m.origin, tau)

    def record(self, step: int, occ) -> None:
        """Log the cells of ``occ`` (the merged map at ``step``) that differ from the last recorded map."""
        occ = np.asarray(occ, dtype=np.int8)
        changed = np.flatnonzero(occ != self._last)
        if changed.size:
            self._steps.append(np.full(changed.size, int(step), dtype=np.int32))
            self._cells.append(changed.astype(np.int64))
            self._values.append(occ.reshape(-1)[changed])
            self._last = occ.copy()

    @property
    def changes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(step, cell, value)`` of every change, in order."""
        if not self._steps:
            return np.zeros(0, np.int32), np.zeros(0, np.int64), np.zeros(0, np.int8)
        return np.concatenate(self._steps), np.concatenate(self._cells), np.concatenate(self._values)

    def change_steps(self) -> np.ndarray:
        """The distinct sampling instants at which the map changed, ascending."""
        return np.unique(self.changes[0])

    def maps_at(self, steps):
        """Yield ``(k, occ)`` for each ``k`` of ``steps`` (ascending): the map at step ``k`` (a fresh array)."""
        step, cell, value = self.changes
        occ = np.full(self.shape[0] * self.shape[1], UNKNOWN, dtype=np.int8)
        applied = 0
        for k in steps:
            upto = int(np.searchsorted(step, int(k), side="right"))
            occ[cell[applied:upto]] = value[applied:upto]
            applied = max(applied, upto)
            yield int(k), occ.reshape(self.shape).copy()

    def occupancy_map(self, occ) -> OccupancyMap:
        return OccupancyMap(np.asarray(occ, dtype=np.int8), self.resolution, self.origin)

    def arrays(self) -> dict:
        step, cell, value = self.changes
        return {"format": np.array(FORMAT), "shape": np.array(self.shape, dtype=np.int64),
                "resolution": np.float64(self.resolution), "origin": np.array(self.origin, dtype=np.float64),
                "tau": np.float64(self.tau), "step": step, "cell": cell, "value": value}

    def save(self, path) -> None:
        """Write ``map_history.npz`` (module docstring) atomically."""
        write_npz(path, **self.arrays())


def load_history(path) -> MapHistory:
    """Read a ``map_history.npz`` (``InputError`` naming the file when it is not one)."""
    data = read_npz(path)
    try:
        if str(data["format"]) != FORMAT:
            raise InputError(f"not a map history (format {str(data['format'])!r}, expected {FORMAT})", path)
        h = MapHistory(data["shape"], float(data["resolution"]), data["origin"], float(data["tau"]))
        step = np.asarray(data["step"], dtype=np.int32)
        cell = np.asarray(data["cell"], dtype=np.int64)
        value = np.asarray(data["value"], dtype=np.int8)
    except KeyError as exc:
        raise InputError(f"map history without {exc.args[0]!r}", path) from None
    n = h.shape[0] * h.shape[1]
    if not (len(step) == len(cell) == len(value)) or np.any(np.diff(step) < 0) or (
            len(cell) and (cell.min() < 0 or cell.max() >= n)) or np.any((value < -1) | (value > 1)):
        raise InputError("inconsistent map history (steps, cells or values)", path)
    h._steps, h._cells, h._values = [step], [cell], [value]
    return h


def history_of(folder) -> MapHistory | None:
    """The episode folder's ``map_history.npz``, or None when it has none (episodes written before it)."""
    path = Path(folder) / FILE_NAME
    return load_history(path) if path.is_file() else None
