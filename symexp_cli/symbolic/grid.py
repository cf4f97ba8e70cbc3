"""Uniform state grids of the symbolic models (paper Definition 3.3).

Cells are half-open boxes ``[lower + i * eta, lower + (i + 1) * eta)`` per dimension, so every concrete state
lies in exactly one cell, ``floor((x - lower) / eta)``; periodic dimensions (the heading) wrap modulo their
cell count. A box of states maps to the cells that contain one of its points. Reach boxes computed from a
half-open cell under the models of ``robots.models`` have upper bounds that are suprema, never attained, so a box
``[a, b]`` covers cells ``floor((a - lower)/eta)`` to ``ceil((b - lower)/eta) - 1``: a box that touches a
neighbour only on its upper boundary does not count it (README, "Robots and symbolic models").

Position grids are aligned to multiples of ``eta`` in world coordinates, so the grids of robots that share a
quantization share cell boundaries (which the composition stage relies on).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """A uniform grid: ``lower``, ``eta`` (floats) and ``shape`` (ints) per dimension, and which dims wrap."""

    lower: np.ndarray
    eta: np.ndarray
    shape: tuple[int, ...]
    periodic: tuple[bool, ...]

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def upper(self) -> np.ndarray:
        return self.lower + self.eta * np.asarray(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def shape3(self) -> tuple[int, int, int]:
        """The shape as (nx, ny, nk): a planar grid is one with a single non-position cell."""
        return (self.shape[0], self.shape[1], self.shape[2] if self.ndim > 2 else 1)

    def cell_of(self, x: np.ndarray) -> np.ndarray:
        """Cell indices ``(N, ndim)`` of states ``(N, ndim)``; periodic dims wrapped, others not clipped."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        idx = np.floor((x - self.lower) / self.eta).astype(np.int64)
        for q, wrap in enumerate(self.periodic):
            if wrap:
                idx[:, q] %= self.shape[q]
        return idx

    def contains(self, idx: np.ndarray) -> np.ndarray:
        """Which cell indices ``(N, ndim)`` lie inside the grid (periodic dims always do)."""
        idx = np.atleast_2d(idx)
        ok = np.ones(len(idx), dtype=bool)
        for q, wrap in enumerate(self.periodic):
            if not wrap:
                ok &= (idx[:, q] >= 0) & (idx[:, q] < self.shape[q])
        return ok

    def cell_box(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners ``(N, ndim)`` of the cells ``idx``."""
        idx = np.atleast_2d(np.asarray(idx, dtype=float))
        lo = self.lower + idx * self.eta
        return lo, lo + self.eta

    def cell_center(self, idx: np.ndarray) -> np.ndarray:
        lo, hi = self.cell_box(idx)
        return 0.5 * (lo + hi)

    def box_to_cells(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First and last (inclusive) cell index per dimension covered by boxes ``[lo, hi]`` (half-open rule).

        Indices are not wrapped or clipped: the caller decides what leaving the grid means (overflow).
        """
        lo = np.atleast_2d(lo)
        hi = np.atleast_2d(hi)
        first = np.floor((lo - self.lower) / self.eta).astype(np.int64)
        last = np.ceil((hi - self.lower) / self.eta).astype(np.int64) - 1
        return first, np.maximum(last, first)

    def to_npz(self) -> dict:
        return {"lower": self.lower, "eta": self.eta, "shape": np.asarray(self.shape, dtype=np.int64),
                "periodic": np.asarray(self.periodic, dtype=bool)}

    @staticmethod
    def from_npz(data: dict) -> "Grid":
        return Grid(lower=np.asarray(data["lower"], dtype=float), eta=np.asarray(data["eta"], dtype=float),
                    shape=tuple(int(s) for s in data["shape"]), periodic=tuple(bool(p) for p in data["periodic"]))


def position_grid_bounds(free_lo, free_hi, eta_xy, margin) -> tuple[np.ndarray, tuple[int, int]]:
    """Aligned lower corner and cell counts covering the box ``[free_lo - margin, free_hi + margin]``."""
    eta_xy = np.asarray(eta_xy, dtype=float)
    lo = np.floor((np.asarray(free_lo) - margin) / eta_xy) * eta_xy
    hi = np.ceil((np.asarray(free_hi) + margin) / eta_xy) * eta_xy
    counts = tuple(int(max(1, round(c))) for c in (hi - lo) / eta_xy)
    return lo, counts


def grid_for_robot(robot, free_lo, free_hi, margin: float | None = None) -> Grid:
    """The robot's state grid over the known free space ``[free_lo, free_hi]`` (world metres) plus a margin.

    The margin defaults to one cell; cells beyond the free space are obstacles anyway (unknown counts as
    obstacle), so a larger grid only costs memory.
    """
    eta = np.asarray(robot.eta, dtype=float)
    if margin is None:
        margin = float(eta[:2].max())
    lo_xy, counts = position_grid_bounds(free_lo, free_hi, eta[:2], margin)
    lower = [lo_xy[0], lo_xy[1]]
    shape = [counts[0], counts[1]]
    for q in range(2, len(eta)):
        lower.append(robot.lower[q])
        shape.append(int(round((robot.upper[q] - robot.lower[q]) / eta[q])))
    return Grid(lower=np.asarray(lower, dtype=float), eta=eta, shape=tuple(shape), periodic=tuple(robot.periodic))
