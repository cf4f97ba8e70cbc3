"""The occupancy map: the paper's map P of section II-D, as one ``int8`` grid with a resolution and an origin.

The workspace is known through an occupancy map whose cells are free (P_f), occupied (P_o) or unknown (P_u).
Conventions (see ``symexp_cli`` for the package-wide ones): ``occ`` is an ``int8`` array of shape
``(rows, cols)`` with -1 unknown, 0 free, 1 occupied; **row 0 is the lowest y** (images are flipped on the
way in, as ROS does); cell ``(r, c)`` covers ``[ox + c*res, ox + (c+1)*res) x [oy + r*res, oy + (r+1)*res)``
and has its centre at ``(ox + (c + 0.5)*res, oy + (r + 0.5)*res)``, where ``(ox, oy)`` is the map origin.
The ``digest`` (sha256 of the grid, resolution and origin) lets a controller name the map it was made for.

Reading and writing maps: ``ros_yaml`` (ROS maps), ``map_files`` (``map.npz``, ``load_map``).

Example::

    >>> from symexp_cli.maps.map_files import load_map
    >>> m = load_map("maps/arena_blocks/arena_blocks.yaml")
    >>> m.shape, m.resolution, m.origin
    ((120, 120), 0.05, (0.0, 0.0))
    >>> int(m.occ[0, 0]), int(m.occ[60, 60])      # wall corner, free centre
    (1, 0)"""

from __future__ import annotations

import functools
import hashlib
import struct
from dataclasses import dataclass

import numpy as np

from ..config import finite_float
from ..errors import InputError

UNKNOWN, FREE, OCCUPIED = -1, 0, 1
_DIGEST_TAG = b"symexp-map-v1\0"







@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A ternary occupancy grid in an axis-aligned world frame.

    ``occ``: ``int8`` ``(rows, cols)``, -1 unknown, 0 free, 1 occupied, row 0 = lowest y. The array is copied
    on construction and made read-only, so a map (and its digest) never changes. ``resolution``: metres per
    cell (> 0). ``origin``: world ``(x, y)`` of the lower-left corner of cell (0, 0).

    ``digest`` names the map's contents (a controller records the digest of the map it was made for). Recipe,
    for re-implementation elsewhere: sha256 over, in order, the 14 bytes ``b"symexp-map-v1\\0"``; the
    ``occ`` bytes (int8, C order); ``rows`` and ``cols`` as little-endian int64; ``resolution``,
    ``origin_x``, ``origin_y`` as little-endian IEEE float64. Hex-encoded (64 characters).

    Two maps compare equal when shape, resolution, origin and every cell are equal.
    """

    occ: np.ndarray
    resolution: float
    origin: tuple[float, float]

    def __post_init__(self):
        occ = np.array(self.occ, copy=True)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise InputError(f"occupancy grid must be a non-empty 2-D array, got shape {occ.shape}")
        if occ.dtype == np.bool_ or not (np.issubdtype(occ.dtype, np.integer) or np.issubdtype(occ.dtype, np.floating)):
            raise InputError(f"occupancy grid must hold numbers -1, 0, 1, got dtype {occ.dtype}")
        if occ.dtype != np.int8:
            if not np.all((occ == -1) | (occ == 0) | (occ == 1)):
                raise InputError("occupancy grid values must be -1, 0 or 1")
            occ = occ.astype(np.int8)
        elif occ.min() < -1 or occ.max() > 1:
            raise InputError("occupancy grid values must be -1, 0 or 1")
        occ = np.ascontiguousarray(occ)
        occ.flags.writeable = False
        resolution = finite_float(self.resolution, "resolution")
        if resolution <= 0:
            raise InputError(f"resolution must be > 0, got {resolution!r}")
        try:
            ox, oy = self.origin
        except (TypeError, ValueError):
            raise InputError(f"origin must be (x, y), got {self.origin!r}") from None
        origin = (finite_float(ox, "origin") + 0.0, finite_float(oy, "origin") + 0.0)  # -0.0 -> 0.0 for the digest
        object.__setattr__(self, "occ", occ)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "origin", origin)

    @functools.cached_property
    def digest(self) -> str:
        """sha256 hex of the grid, its shape, resolution and origin (recipe in the class docstring)."""
        h = hashlib.sha256(_DIGEST_TAG)
        h.update(self.occ.tobytes(order="C"))
        h.update(struct.pack("<qq", *self.occ.shape))
        h.update(struct.pack("<ddd", self.resolution, self.origin[0], self.origin[1]))
        return h.hexdigest()

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.occ.shape

    @property
    def width_m(self) -> float:
        """Extent along x in metres (``cols * resolution``)."""
        return self.occ.shape[1] * self.resolution

    @property
    def height_m(self) -> float:
        """Extent along y in metres (``rows * resolution``)."""
        return self.occ.shape[0] * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the whole grid in world coordinates."""
        ox, oy = self.origin
        return (ox, ox + self.width_m, oy, oy + self.height_m)

    def cell_of(self, x, y):
        """``(row, col)`` of the cell containing world point(s) ``(x, y)``: floor, cells half-open.

        Works on scalars and arrays (numpy broadcasting); the result may lie outside the grid, check with
        ``in_bounds``. Example: on a map with origin (0, 0) and resolution 0.05, ``cell_of(0.07, 0.01)`` is
        ``(0, 1)``.
        """
        ox, oy = self.origin
        col = np.floor((np.asarray(x, dtype=float) - ox) / self.resolution).astype(np.int64)
        row = np.floor((np.asarray(y, dtype=float) - oy) / self.resolution).astype(np.int64)
        return row, col

    def cell_center(self, row, col):
        """World ``(x, y)`` of the centre of cell(s) ``(row, col)`` (scalars or arrays)."""
        ox, oy = self.origin
        x = ox + (np.asarray(col, dtype=float) + 0.5) * self.resolution
        y = oy + (np.asarray(row, dtype=float) + 0.5) * self.resolution
        return x, y

    def cell_centers(self):
        """``(X, Y)``: two ``(rows, cols)`` float arrays holding every cell centre's world coordinates."""
        rows, cols = self.occ.shape
        x, y = self.cell_center(np.arange(rows)[:, None], np.arange(cols)[None, :])
        return np.broadcast_to(x, (rows, cols)), np.broadcast_to(y, (rows, cols))

    def in_bounds(self, row, col):
        """Boolean (array) telling which ``(row, col)`` index pairs lie inside the grid."""
        rows, cols = self.occ.shape
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < rows) & (col >= 0) & (col < cols)

    def value_at(self, x, y, outside: int = UNKNOWN):
        """Class (-1/0/1) of the cell containing world point(s) ``(x, y)``; ``outside`` beyond the grid."""
        row, col = self.cell_of(x, y)
        inside = self.in_bounds(row, col)
        rows, cols = self.occ.shape
        values = self.occ[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)]
        return np.where(inside, values, np.int8(outside)).astype(np.int8)

    def fractions(self) -> dict:
        """``{"free": f, "occupied": f, "unknown": f}``: fraction of cells in each class."""
        n = self.occ.size
        return {
            "free": int(np.count_nonzero(self.occ == FREE)) / n,
            "occupied": int(np.count_nonzero(self.occ == OCCUPIED)) / n,
            "unknown": int(np.count_nonzero(self.occ == UNKNOWN)) / n,
        }

    def __eq__(self, other):
        if not isinstance(other, OccupancyMap):
            return NotImplemented
        return (
            self.occ.shape == other.occ.shape
            and self.resolution == other.resolution
            and self.origin == other.origin
            and bool(np.array_equal(self.occ, other.occ))
        )

    def __hash__(self):
        return hash(self.digest)

    def __repr__(self):
        return (
            f"OccupancyMap(shape={self.shape}, resolution={self.resolution!r}, origin={self.origin!r}, "
            f"digest={self.digest[:12]}...)"
        )
