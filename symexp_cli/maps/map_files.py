"""The normalized map file ``map.npz`` (README, File formats), and ``load_map`` for either map form.

``map.npz`` holds ``occ``, ``resolution``, ``origin`` and ``digest``; it is checked against its arrays'
headers before anything is loaded (memory budget) and its digest is re-computed on load. Every command that
reads a map takes a ROS map YAML or a ``map.npz`` (``load_map``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import budget
from ..errors import InputError
from ..fileio import npz_headers, read_npz, write_npz
from .occupancy import OccupancyMap
from .ros_yaml import load_ros_map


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
