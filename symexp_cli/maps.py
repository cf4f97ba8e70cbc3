"""Occupancy maps: ROS map ingest, the normalized ``map.npz``, and the paper's map merge.

Paper section II-D: the workspace is known through an occupancy map whose cells are free (P_f), occupied (P_o)
or unknown (P_u); Remark 2.3 merges the robots' maps so that an obstacle seen by any robot is an obstacle.
This module turns a ROS map (map_server / nav2 map_io YAML + image) into that ternary grid exactly as ROS
would publish it, writes and reads the normalized ``map.npz`` (README, File formats), writes ROS maps back
(map_saver values) and merges maps.

Conventions (see ``symexp_cli`` for the package-wide ones): ``occ`` is an ``int8`` array of shape
``(rows, cols)`` with -1 unknown, 0 free, 1 occupied; **row 0 is the lowest y** (the image is flipped, as
ROS does); cell ``(r, c)`` covers ``[ox + c*res, ox + (c+1)*res) x [oy + r*res, oy + (r+1)*res)`` and has
its centre at ``(ox + (c + 0.5)*res, oy + (r + 0.5)*res)``, where ``(ox, oy)`` is the map origin.

ROS semantics replicated (the full description with the sources checked is in ``maps/FORMAT.md``):

* A pixel's colour channels are averaged and normalised by the image's maxval ``M`` (PGM maxval honoured,
  8/16-bit); ``p = (M - avg) / M`` is the occupancy probability, ``p = avg / M`` with ``negate``.
* ``threshold_rule="ros1"`` (default) is ROS1 noetic ``map_server`` (``image_loader.cpp``), whose strict
  comparisons nav2 humble/jazzy ``map_io.cpp`` share: ``p > occupied_thresh`` occupied (100),
  ``p < free_thresh`` free (0), else unknown (-1) in trinary mode. Alpha is averaged in as a fourth channel
  in trinary mode; in scale and raw modes it is left out of the average and, in scale mode, an in-between
  pixel whose last channel is 0 is unknown. Scale mode publishes ``int(99 * (p - free)/(occ - free))``
  in between; raw mode publishes the (negated) channel average itself.
* ``threshold_rule="nav2"`` is nav2's rewritten ``loadMapFromFile`` (rolling, 2025): ``p >= occupied_thresh``
  occupied, ``p <= free_thresh`` free, computed in float32 on the 8-bit grey value; any pixel with alpha
  < 255 is unknown (trinary and scale); scale mode publishes ``round(100 * ratio)`` in between; raw mode
  publishes the grey value where it lies in 0..100, else -1, and ignores ``negate``.
* The published OccupancyGrid value ``v`` becomes the ternary class: 0 free, 100 occupied, anything else
  (-1, or an intermediate cost 1..99 from scale/raw mode) unknown. symexp is conservative: unknown counts as
  an obstacle later (README), so an intermediate cost is never treated as free.

Example::

    >>> m = load_map("maps/arena_blocks/arena_blocks.yaml")
    >>> m.shape, m.resolution, m.origin
    ((120, 120), 0.05, (0.0, 0.0))
    >>> int(m.occ[0, 0]), int(m.occ[60, 60])      # wall corner, free centre
    (1, 0)
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .config import check_number_text, short_repr
from .errors import InputError
from .fileio import atomic_path, read_npz, read_yaml, write_npz

UNKNOWN, FREE, OCCUPIED = -1, 0, 1

THRESHOLD_RULES = ("ros1", "nav2")
MODES = ("trinary", "scale", "raw")
# Sanity bounds of a map YAML: beyond them a value is a typo (a 0.1 mm cell, an origin past the Moon).
MIN_RESOLUTION_M = 1e-4
MAX_RESOLUTION_M = 1e3
MAX_ORIGIN_M = 1e7

# map_saver's pixel values and thresholds (ROS1 map_saver.cpp; nav2 map_saver writes the same greys).
SAVER_FREE, SAVER_OCCUPIED, SAVER_UNKNOWN = 254, 0, 205
SAVER_OCCUPIED_THRESH, SAVER_FREE_THRESH = 0.65, 0.196

_DIGEST_TAG = b"symexp-map-v1\0"


# --------------------------------------------------------------------------------------------------------------
# The map
# --------------------------------------------------------------------------------------------------------------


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
        resolution = _finite_float(self.resolution, "resolution")
        if resolution <= 0:
            raise InputError(f"resolution must be > 0, got {resolution!r}")
        try:
            ox, oy = self.origin
        except (TypeError, ValueError):
            raise InputError(f"origin must be (x, y), got {self.origin!r}") from None
        origin = (_finite_float(ox, "origin") + 0.0, _finite_float(oy, "origin") + 0.0)  # -0.0 -> 0.0 for the digest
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


def _finite_float(value, what: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise InputError(f"{what} must be finite, got {value!r}")
    return out


# --------------------------------------------------------------------------------------------------------------
# Images: PNM parsed here (maxval honoured), everything else through OpenCV
# --------------------------------------------------------------------------------------------------------------

_PNM_WS = b" \t\n\r\v\f"
_PNM_KINDS = {b"P2": (1, False), b"P3": (3, False), b"P5": (1, True), b"P6": (3, True)}


def parse_pnm(data: bytes, path=None) -> tuple[np.ndarray, int]:
    """Decode a PGM (P2 plain, P5 raw) or PPM (P3, P6) image held in ``data``.

    Returns ``(pixels, maxval)``: ``pixels`` is ``uint8`` (maxval < 256) or ``uint16`` of shape ``(h, w)``
    (PGM) or ``(h, w, 3)`` (PPM, RGB order), top image row first. Netpbm rules: comments (``#`` to the end
    of the line) anywhere in the header, any whitespace between header fields, exactly one whitespace
    character after maxval, 16-bit samples big-endian. Trailing bytes after the raster are ignored (netpbm
    allows several images per file; ROS reads the first). Every defect is an ``InputError`` naming ``path``:
    a truncated raster, a sample above maxval, maxval outside 1..65535, a malformed header.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise InputError("image data must be bytes", path)
    data = bytes(data)
    kind = data[:2]
    if kind not in _PNM_KINDS:
        raise InputError(f"not a PGM/PPM image (magic {kind!r})", path)
    channels, binary = _PNM_KINDS[kind]
    n = len(data)
    pos = 2
    if pos < n and data[pos] not in _PNM_WS and data[pos] != 0x23:
        raise InputError("bad PNM header: no whitespace after the magic number", path)

    def skip(pos: int) -> int:
        while pos < n:
            ch = data[pos]
            if ch in _PNM_WS:
                pos += 1
            elif ch == 0x23:  # '#': comment to the end of the line
                while pos < n and data[pos] not in b"\n\r":
                    pos += 1
            else:
                break
        return pos

    fields = []
    for name in ("width", "height", "maxval"):
        pos = skip(pos)
        start = pos
        while pos < n and 0x30 <= data[pos] <= 0x39:
            pos += 1
        if pos == start:
            if pos >= n:
                raise InputError(f"truncated image header (no {name})", path)
            raise InputError(f"bad PNM header: {name} is not a number", path)
        if pos - start > 12:
            raise InputError(f"bad PNM header: {name} too large", path)
        fields.append(int(data[start:pos]))
        if pos < n and data[pos] not in _PNM_WS and data[pos] != 0x23:
            raise InputError(f"bad PNM header: unexpected byte after {name}", path)
    width, height, maxval = fields
    if width < 1 or height < 1:
        raise InputError(f"image has no pixels ({width} x {height})", path)
    if not 1 <= maxval <= 65535:
        raise InputError(f"maxval {maxval} outside 1..65535", path)
    # Exactly one whitespace character ends the header; a comment right after maxval ends with its newline.
    if pos >= n:
        raise InputError("truncated image (no pixel data)", path)
    if data[pos] == 0x23:
        while pos < n and data[pos] not in b"\n\r":
            pos += 1
    pos += 1
    count = width * height * channels
    dtype = np.uint8 if maxval < 256 else np.uint16
    if binary:
        sample_bytes = 1 if maxval < 256 else 2
        need = count * sample_bytes
        have = n - pos
        if have < need:
            raise InputError(f"truncated image: {have} bytes of pixel data, {width}x{height} needs {need}", path)
        raw = np.frombuffer(data, dtype=np.uint8 if sample_bytes == 1 else ">u2", count=count, offset=pos)
        pixels = raw.astype(dtype)
    else:
        body = re.sub(rb"#[^\n\r]*", b" ", data[pos:])
        if count > (len(body) + 1) // 2:  # every sample takes a digit and a separator
            tokens = body.split()
        else:
            tokens = body.split(None, count)[:count]
        if len(tokens) < count:
            raise InputError(f"truncated image: {len(tokens)} samples, {width}x{height} needs {count}", path)
        for token in tokens:
            if not token.isdigit():
                raise InputError(f"non-numeric sample {token[:20]!r} in plain PNM raster", path)
            if len(token.lstrip(b"0")) > 5:
                raise InputError(f"sample value {token[:20].decode()} exceeds maxval {maxval}", path)
        pixels = np.array([int(t) for t in tokens], dtype=np.int64)
    top = int(pixels.max())
    if top > maxval:
        raise InputError(f"sample value {top} exceeds maxval {maxval}", path)
    pixels = pixels.astype(dtype)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape), maxval


def read_image(path) -> tuple[np.ndarray, int, bool]:
    """Read a map image: ``(pixels, maxval, has_alpha)``.

    ``pixels`` has shape ``(h, w)`` (grey) or ``(h, w, C)`` with colour channels in RGB order and alpha last
    (``C`` = 3 or 4), top image row first. PNM (P2/P3/P5/P6, recognised by its magic number, whatever the
    file name) is parsed here so maxval is honoured; other formats (PNG 1..16-bit grey/RGB/RGBA/palette,
    BMP, ...) are decoded by OpenCV with ``IMREAD_UNCHANGED``: palette images arrive expanded to colour and
    grey+alpha as four channels, as SDL_image hands them to ROS1. ``maxval`` is 255 or 65535 for those.
    """
    head = _read_bytes(path, _IMAGE_HEAD_BYTES)
    declared = _declared_image(head)
    limit = None
    if declared is not None:
        from . import budget

        cols, rows, channels, sample_bytes = declared
        budget.check(budget.estimate_image(rows, cols, channels, sample_bytes),
                     f"decoding a {cols} x {rows} image", path)
        if head[:2] in (b"P5", b"P6"):  # read the raster it declares, never what may trail it
            limit = _IMAGE_HEAD_BYTES + rows * cols * channels * sample_bytes
        elif head[:2] in (b"P2", b"P3"):  # a plain sample takes at most a few bytes (leading zeros aside)
            limit = _IMAGE_HEAD_BYTES + rows * cols * channels * 32
    data = _read_bytes(path, limit)
    if data[:2] in _PNM_KINDS:
        pixels, maxval = parse_pnm(data, path)
        return pixels, maxval, False
    return _decode_with_opencv(data, path)


_IMAGE_HEAD_BYTES = 1 << 16
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}


def _declared_image(head: bytes):
    """``(width, height, channels, bytes per sample)`` an image header declares (PNM or PNG), else None."""
    if head[:2] in _PNM_KINDS:
        tokens = re.sub(rb"#[^\n\r]*", b" ", head[2:4096]).split()[:3]
        if len(tokens) == 3 and all(t.isdigit() and len(t) <= 12 for t in tokens):
            w, h, maxval = (int(t) for t in tokens)
            return w, h, _PNM_KINDS[head[:2]][0], 1 if maxval < 256 else 2
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and len(head) >= 26:
        w, h = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        return w, h, _PNG_CHANNELS.get(head[25], 4), 2 if head[24] == 16 else 1
    return None


def _read_bytes(path, limit: int | None = None) -> bytes:
    """The file's bytes, at most ``limit`` of them."""
    path = Path(path)
    try:
        if limit is not None:
            with open(path, "rb") as fh:
                return fh.read(limit)
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError("image file not found", path) from None
    except IsADirectoryError:
        raise InputError("image path is a directory", path) from None
    except OSError as exc:
        raise InputError(f"cannot read image: {exc.strerror or exc}", path) from None
    except ValueError:  # e.g. an embedded NUL byte in the name
        raise InputError("invalid image file name", path) from None


def _decode_with_opencv(data: bytes, path) -> tuple[np.ndarray, int, bool]:
    import cv2

    if not data:
        raise InputError("empty image file", path)
    previous = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # our one-line error is enough
    try:
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        img = None
    finally:
        cv2.utils.logging.setLogLevel(previous)
    if img is None or img.size == 0:
        raise InputError("cannot decode image (unsupported format, truncated or corrupt file)", path)
    if img.dtype == np.uint8:
        maxval = 255
    elif img.dtype == np.uint16:
        maxval = 65535
    else:
        raise InputError(f"unsupported pixel type {img.dtype} (expected 8 or 16 bit)", path)
    if img.ndim == 2:
        return img, maxval, False
    channels = img.shape[2]
    if channels == 1:
        return img[:, :, 0], maxval, False
    if channels == 2:  # grey + alpha (TIFF and friends): expand like SDL_image does
        g, a = img[:, :, 0], img[:, :, 1]
        return np.stack([g, g, g, a], axis=-1), maxval, True
    if channels == 3:
        return np.ascontiguousarray(img[:, :, ::-1]), maxval, False
    if channels == 4:
        return np.ascontiguousarray(img[:, :, [2, 1, 0, 3]]), maxval, True
    raise InputError(f"unsupported image with {channels} channels", path)


# --------------------------------------------------------------------------------------------------------------
# The ROS rules: pixels -> the OccupancyGrid data ROS publishes -> our ternary grid
# --------------------------------------------------------------------------------------------------------------


def ros_occupancy_values(
    pixels: np.ndarray,
    maxval: int,
    *,
    has_alpha: bool = False,
    mode: str = "trinary",
    negate: bool = False,
    occupied_thresh: float = SAVER_OCCUPIED_THRESH,
    free_thresh: float = SAVER_FREE_THRESH,
    threshold_rule: str = "ros1",
) -> np.ndarray:
    """The ``nav_msgs/OccupancyGrid`` data ROS would publish for an image, as ``int8`` ``(h, w)``.

    ``pixels`` as ``read_image`` returns them (top row first). The result is flipped: **row 0 is the bottom
    image row**, exactly the ``data`` array of the message (100 occupied, 0 free, -1 unknown, 1..99
    intermediate costs in scale/raw mode). See the module docstring and ``maps/FORMAT.md`` for the rules.
    """
    if threshold_rule not in THRESHOLD_RULES:
        raise InputError(f"threshold rule {threshold_rule!r} is not one of {', '.join(THRESHOLD_RULES)}")
    if mode not in MODES:
        raise InputError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
        has_alpha = False
    if threshold_rule == "ros1":
        values = _ros1_values(pixels, maxval, has_alpha, mode, negate, occupied_thresh, free_thresh)
    else:
        values = _nav2_values(pixels, maxval, has_alpha, mode, negate, occupied_thresh, free_thresh)
    return np.ascontiguousarray(values[::-1])


def _ros1_values(pixels, maxval, has_alpha, mode, negate, occ_th, free_th):
    """ROS1 noetic map_server ``loadMapFromFile``, replayed in float64 in the same order of operations."""
    n_channels = pixels.shape[2]
    avg_channels = n_channels if (mode == "trinary" or not has_alpha) else n_channels - 1
    color_sum = pixels[:, :, :avg_channels].sum(axis=2, dtype=np.int64)
    color_avg = color_sum / float(avg_channels)
    top = float(maxval)
    if negate:
        color_avg = top - color_avg
    if mode == "raw":
        # ROS1 stores the (negated) 8-bit average, truncated, into the int8 message field.
        if maxval != 255:
            color_avg = np.floor(color_avg * 255.0 / top)
        byte = np.trunc(color_avg).astype(np.int64)
        return byte.astype(np.uint8).view(np.int8)
    occ = (top - color_avg) / top
    out = np.full(occ.shape, -1, dtype=np.int8)
    if mode == "trinary":
        out[occ < free_th] = 0
        out[occ > occ_th] = 100
        return out
    # scale: the last channel plays "alpha" (for a grey image SDL gives one channel and alpha is 1).
    transparent = np.zeros(occ.shape, bool) if n_channels == 1 else pixels[:, :, -1] == 0
    ratio = (occ - free_th) / (occ_th - free_th)
    between = np.trunc(99.0 * ratio)
    between = np.where(np.isfinite(between), between, 0.0).clip(0, 99).astype(np.int8)
    out = np.where(transparent, np.int8(-1), between).astype(np.int8)
    out[occ < free_th] = 0
    out[occ > occ_th] = 100
    return out


def _nav2_values(pixels, maxval, has_alpha, mode, negate, occ_th, free_th):
    """nav2 (rolling) ``loadMapFromFile``: 8-bit grey, float32 thresholds, alpha < 255 unknown."""
    colour = pixels[:, :, :3] if pixels.shape[2] >= 3 else pixels[:, :, :1]
    mean = colour.sum(axis=2, dtype=np.int64) / float(colour.shape[2])
    if maxval == 255:
        gray8 = np.floor(mean + 0.5)
    else:
        gray8 = np.floor(mean * 255.0 / maxval + 0.5)
    gray8 = gray8.clip(0, 255).astype(np.uint8)
    if mode == "raw":
        raw = gray8.view(np.int8)
        return np.where((raw >= 0) & (raw <= 100), raw, np.int8(-1)).astype(np.int8)
    f32 = np.float32
    normalized = gray8.astype(f32) / f32(255.0)
    if not negate:
        normalized = f32(1.0) - normalized
    occ_f, free_f = f32(occ_th), f32(free_th)
    out = np.full(normalized.shape, -1, dtype=np.int8)
    out[normalized >= occ_f] = 100
    out[normalized <= free_f] = 0
    if mode == "scale":
        between = (normalized > free_f) & (normalized < occ_f)
        scaled = ((normalized - free_f) / f32(occ_th - free_th)) * f32(100.0)
        lower = np.floor(scaled)
        rounded = lower + ((scaled - lower) >= f32(0.5))  # std::round: half away from zero (scaled >= 0 here)
        rounded = np.where(np.isfinite(rounded), rounded, 0).clip(-128, 127).astype(np.int8)
        out = np.where(between, rounded, out).astype(np.int8)
    if has_alpha and pixels.shape[2] in (2, 4):
        alpha = pixels[:, :, -1].astype(np.int64)
        alpha8 = alpha if maxval == 255 else np.floor(alpha * 255.0 / maxval + 0.5)
        out[alpha8 < 255] = -1
    return out


def ternary_from_ros(values: np.ndarray) -> np.ndarray:
    """Our ``int8`` classes from OccupancyGrid data: 0 -> free (0), 100 -> occupied (1), else unknown (-1).

    Intermediate costs (1..99, from scale or raw mode) become unknown: symexp never calls a cell free unless
    ROS says it is, and unknown is treated as an obstacle downstream.
    """
    values = np.asarray(values)
    out = np.full(values.shape, UNKNOWN, dtype=np.int8)
    out[values == 0] = FREE
    out[values == 100] = OCCUPIED
    return out


# --------------------------------------------------------------------------------------------------------------
# ROS map YAML
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RosMapMetadata:
    """The validated contents of a ROS map YAML (``image`` resolved against the YAML's folder)."""

    yaml_path: Path
    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str


def read_ros_map_yaml(yaml_path) -> RosMapMetadata:
    """Read and validate a ROS map YAML; every problem is one ``InputError`` naming the file and the key.

    Keys as ROS map_server / nav2 map_io: ``image`` (required; relative to the YAML's folder, or absolute),
    ``resolution`` (> 0), ``origin`` ``[x, y, yaw]``, ``negate`` (0/1 or a boolean), ``occupied_thresh`` and
    ``free_thresh`` (each in [0, 1], ``free_thresh < occupied_thresh``; ROS itself does not check this on
    load, but a map that breaks it cannot mean what its author intended), optional ``mode``
    (``trinary`` default, ``scale``, ``raw``; case-sensitive like ROS). Other keys are ignored.
    """
    yaml_path = Path(yaml_path)
    try:
        doc = read_yaml(yaml_path)
    except InputError:
        raise
    except Exception as exc:  # PyYAML raises ValueError & co. for some malformed scalars (e.g. bad dates)
        raise InputError(f"invalid YAML ({type(exc).__name__})", yaml_path) from None

    def require(key):
        if key not in doc:
            raise InputError("missing key", yaml_path, key)
        return doc[key]

    image = require("image")
    if not isinstance(image, str) or not image.strip():
        raise InputError(f"expected an image file name, got {short_repr(image)}", yaml_path, "image")
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path

    resolution = check_number_text(require("resolution"), "resolution", yaml_path, positive=True)
    if not MIN_RESOLUTION_M <= resolution <= MAX_RESOLUTION_M:
        raise InputError(f"must lie in [{MIN_RESOLUTION_M:g}, {MAX_RESOLUTION_M:g}] m per cell, got {resolution!r}",
                         yaml_path, "resolution")

    origin = require("origin")
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise InputError(f"expected [x, y, yaw], got {short_repr(origin)}", yaml_path, "origin")
    origin = tuple(check_number_text(v, "origin", yaml_path) for v in origin)
    if max(abs(origin[0]), abs(origin[1])) > MAX_ORIGIN_M:
        raise InputError(f"must lie within {MAX_ORIGIN_M:g} m of 0, got {short_repr(list(origin))}", yaml_path, "origin")

    negate = require("negate")
    if isinstance(negate, bool):
        negate = bool(negate)
    elif isinstance(negate, int) and negate in (0, 1):
        negate = bool(negate)
    else:
        raise InputError(f"expected 0, 1, true or false, got {short_repr(negate)}", yaml_path, "negate")

    thresholds = {}
    for key in ("occupied_thresh", "free_thresh"):
        value = check_number_text(require(key), key, yaml_path)
        if not 0.0 <= value <= 1.0:
            raise InputError(f"must lie in [0, 1], got {value!r}", yaml_path, key)
        thresholds[key] = value
    if not thresholds["free_thresh"] < thresholds["occupied_thresh"]:
        raise InputError(
            f"{thresholds['free_thresh']!r} must be smaller than occupied_thresh {thresholds['occupied_thresh']!r}",
            yaml_path,
            "free_thresh",
        )

    mode = doc.get("mode", "trinary")
    if mode is None and "mode" in doc:
        raise InputError("empty value (expected trinary, scale or raw)", yaml_path, "mode")
    if not isinstance(mode, str) or mode not in MODES:
        raise InputError(f"unknown mode {short_repr(mode)} (expected trinary, scale or raw)", yaml_path, "mode")

    return RosMapMetadata(
        yaml_path=yaml_path,
        image=image_path,
        resolution=resolution,
        origin=origin,
        negate=negate,
        occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"],
        mode=mode,
    )


def load_ros_grid(yaml_path, threshold_rule: str = "ros1") -> tuple[np.ndarray, RosMapMetadata]:
    """``(data, meta)``: the exact OccupancyGrid data ROS publishes for a map (row 0 = bottom) and its YAML.

    The origin yaw is reported in ``meta.origin[2]`` and not applied (ROS does not rotate the data either).
    """
    if threshold_rule not in THRESHOLD_RULES:
        raise InputError(f"threshold rule {threshold_rule!r} is not one of {', '.join(THRESHOLD_RULES)}")
    meta = read_ros_map_yaml(yaml_path)
    try:
        found = meta.image.is_file()
    except (OSError, ValueError):
        raise InputError(f"invalid image file name {short_repr(str(meta.image))}", meta.yaml_path, "image") from None
    if not found:
        what = "is not a file" if meta.image.exists() else "not found"
        raise InputError(f"image file {meta.image} {what}", meta.yaml_path, "image")
    pixels, maxval, has_alpha = read_image(meta.image)
    values = ros_occupancy_values(
        pixels,
        maxval,
        has_alpha=has_alpha,
        mode=meta.mode,
        negate=meta.negate,
        occupied_thresh=meta.occupied_thresh,
        free_thresh=meta.free_thresh,
        threshold_rule=threshold_rule,
    )
    return values, meta


def load_ros_map(yaml_path, threshold_rule: str = "ros1", ignore_yaw: bool = False) -> OccupancyMap:
    """Load a ROS map (YAML + PGM/PNG/...) as an ``OccupancyMap``, with ROS's exact semantics.

    ``threshold_rule``: ``"ros1"`` (ROS1 map_server, nav2 humble/jazzy: strict ``>``/``<``) or ``"nav2"``
    (nav2 rolling: ``>=``/``<=``). A non-zero origin yaw is refused: symexp works in an axis-aligned map
    frame. With ``ignore_yaw=True`` the grid is exactly what ROS publishes and the yaw is dropped, i.e. the
    map is used in its own frame.
    """
    values, meta = load_ros_grid(yaml_path, threshold_rule=threshold_rule)
    yaw = meta.origin[2]
    if yaw != 0.0 and not ignore_yaw:
        raise InputError(
            f"origin yaw {yaw:g} rad is not supported: symexp works in an axis-aligned map frame; "
            "pass --ignore-yaw to use the map in its own frame",
            meta.yaml_path,
            "origin",
        )
    return OccupancyMap(ternary_from_ros(values), meta.resolution, (meta.origin[0], meta.origin[1]))


def _yaml_float(x: float) -> str:
    """Shortest text that reads back to the same float in PyYAML (YAML 1.1 floats need a dot) and yaml-cpp."""
    text = repr(float(x))
    if "e" in text and "." not in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def save_ros_map(m: OccupancyMap, yaml_path) -> None:
    """Write ``m`` as a ROS map: ``yaml_path`` plus ``<yaml stem>.pgm`` beside it, both atomically.

    The image is 8-bit P5 with map_saver's values (254 free, 0 occupied, 205 unknown), top row = highest y;
    the YAML has map_saver's thresholds (occupied 0.65, free 0.196), ``negate: 0``, ``mode: trinary``, and
    resolution and origin written so they read back bit-for-bit, so loading the pair (with either threshold
    rule) gives the identical grid and digest.
    """
    from . import __version__

    yaml_path = Path(yaml_path)
    if yaml_path.suffix.lower() not in (".yaml", ".yml"):
        raise InputError("a ROS map file name must end with .yaml or .yml", yaml_path)
    image_path = yaml_path.with_name(yaml_path.stem + ".pgm")
    image = np.full(m.occ.shape, SAVER_UNKNOWN, dtype=np.uint8)
    image[m.occ == FREE] = SAVER_FREE
    image[m.occ == OCCUPIED] = SAVER_OCCUPIED
    rows, cols = m.occ.shape
    header = f"P5\n# CREATOR: symexp {__version__} {m.resolution:.3f} m/pix\n{cols} {rows}\n255\n".encode("ascii")
    pgm = header + np.ascontiguousarray(image[::-1]).tobytes()
    name = image_path.name
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*", name):
        import json

        name = json.dumps(name)
    text = (
        f"image: {name}\n"
        "mode: trinary\n"
        f"resolution: {_yaml_float(m.resolution)}\n"
        f"origin: [{_yaml_float(m.origin[0])}, {_yaml_float(m.origin[1])}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {SAVER_OCCUPIED_THRESH}\n"
        f"free_thresh: {SAVER_FREE_THRESH}\n"
    )
    with atomic_path(image_path, suffix=".pgm.tmp") as tmp_image, atomic_path(yaml_path) as tmp_yaml:
        tmp_image.write_bytes(pgm)
        tmp_yaml.write_text(text, encoding="utf-8")


# --------------------------------------------------------------------------------------------------------------
# map.npz
# --------------------------------------------------------------------------------------------------------------


def save_npz(m: OccupancyMap, path) -> None:
    """Write the normalized map (README, File formats): ``occ`` int8, ``resolution`` float64 scalar, ``origin``
    float64 ``(2,)``, ``digest`` (str scalar). Atomic. Loadable with numpy alone (``allow_pickle=False``)."""
    write_npz(
        path,
        occ=np.ascontiguousarray(m.occ, dtype=np.int8),
        resolution=np.float64(m.resolution),
        origin=np.array(m.origin, dtype=np.float64),
        digest=np.array(m.digest),
    )


def load_npz(path) -> OccupancyMap:
    """Read a ``map.npz`` written by ``save_npz``; the stored digest must match the contents (else InputError)."""
    from . import budget
    from .fileio import npz_headers

    occ_header = npz_headers(path).get("occ")
    if occ_header is not None and len(occ_header[0]) == 2:
        rows, cols = occ_header[0]
        budget.check(budget.estimate_grid(rows, cols), f"a {rows} x {cols} grid", path, "occ")
    data = read_npz(path)
    for key in ("occ", "resolution", "origin", "digest"):
        if key not in data:
            raise InputError("missing array in map file", path, key)
    occ = data["occ"]
    if occ.ndim != 2 or occ.size == 0 or not np.issubdtype(occ.dtype, np.integer):
        raise InputError(f"expected a non-empty 2-D integer grid, got {occ.dtype} {occ.shape}", path, "occ")
    if occ.min() < -1 or occ.max() > 1:
        raise InputError("grid values must be -1, 0 or 1", path, "occ")
    resolution, origin, digest = data["resolution"], data["origin"], data["digest"]
    if resolution.size != 1 or not np.issubdtype(resolution.dtype, np.number):
        raise InputError("expected one number", path, "resolution")
    if origin.shape != (2,) or not np.issubdtype(origin.dtype, np.number):
        raise InputError(f"expected two numbers (x, y), got shape {origin.shape}", path, "origin")
    if digest.size != 1 or digest.dtype.kind not in "US":
        raise InputError("expected a hex string", path, "digest")
    try:
        m = OccupancyMap(occ, float(resolution.reshape(())), (float(origin[0]), float(origin[1])))
    except InputError as exc:
        raise InputError(str(exc), path) from None
    stored = digest.reshape(()).item()
    stored = stored.decode("ascii", "replace") if isinstance(stored, bytes) else str(stored)
    if stored != m.digest:
        raise InputError(
            f"digest mismatch: stored {stored[:16]}..., contents give {m.digest[:16]}... (file edited or corrupt)",
            path,
            "digest",
        )
    return m


def load_map(path, **kw) -> OccupancyMap:
    """Load any map symexp accepts: a ROS map YAML (``.yaml``/``.yml``) or a normalized ``.npz``.

    ``kw`` (``threshold_rule``, ``ignore_yaw``) apply to ROS maps; a ``map.npz`` is already normalized.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_ros_map(path, **kw)
    if suffix == ".npz":
        unknown = set(kw) - {"threshold_rule", "ignore_yaw"}
        if unknown:
            raise TypeError(f"load_map() got unexpected keyword arguments {sorted(unknown)}")
        return load_npz(path)
    if not path.exists():
        raise InputError("file not found", path)
    raise InputError("unknown map format (expected a ROS map .yaml/.yml or a map .npz)", path)


# --------------------------------------------------------------------------------------------------------------
# Merge and summary
# --------------------------------------------------------------------------------------------------------------


def merge_maps(maps: Sequence[OccupancyMap], names: Sequence[str] | None = None) -> OccupancyMap:
    """The paper's merged map (section II-D, Remark 2.3), cell by cell.

    Occupied where any map says occupied; else free where any map says free; else unknown. All maps must
    share shape, resolution and origin (resolution equal to 1e-9 relative, origin to 1e-6 cells); the result
    takes the first map's. ``names`` (e.g. file names) only label the maps in error messages.

    >>> a = OccupancyMap(np.array([[0, -1, 1]]), 1.0, (0.0, 0.0))
    >>> b = OccupancyMap(np.array([[1, 0, -1]]), 1.0, (0.0, 0.0))
    >>> merge_maps([a, b]).occ.tolist()
    [[1, 0, 1]]
    """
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
    out[(stack == FREE).any(axis=0)] = FREE
    out[(stack == OCCUPIED).any(axis=0)] = OCCUPIED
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
