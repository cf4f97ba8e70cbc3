"""ROS maps: map_server / nav2 map_io YAML in, map_saver YAML + PGM out (paper section II-D; ``maps/FORMAT.md``).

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

A non-zero origin yaw is refused unless the caller asks to ignore it (symexp works in an axis-aligned frame).
``save_ros_map`` writes map_saver's values (254 free, 0 occupied, 205 unknown) and thresholds."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import check_number_text, short_repr
from ..errors import InputError
from ..fileio import atomic_path, read_yaml
from .images import read_image
from .occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap

THRESHOLD_RULES = ("ros1", "nav2")
MODES = ("trinary", "scale", "raw")
# Sanity bounds of a map YAML: beyond them a value is a typo (a 0.1 mm cell, an origin past the Moon).
MIN_RESOLUTION_M = 1e-4
MAX_RESOLUTION_M = 1e3
MAX_ORIGIN_M = 1e7

# map_saver's pixel values and thresholds (ROS1 map_saver.cpp; nav2 map_saver writes the same greys).
SAVER_FREE, SAVER_OCCUPIED, SAVER_UNKNOWN = 254, 0, 205
SAVER_OCCUPIED_THRESH, SAVER_FREE_THRESH = 0.65, 0.196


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
