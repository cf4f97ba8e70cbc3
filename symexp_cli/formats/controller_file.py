"""Controller files: the reach controller as a ``.npz`` lookup table (DESIGN section 2).

The file needs nothing but numpy to use, so a ROS node can copy this one module (it imports only numpy and
the standard library) and run::

    from symexp_cli.formats.controller_file import load
    ctrl = load("R1.npz")
    u = ctrl.input([x, y, theta])     # best input (v, omega), or None in the target / outside the domain
    k = ctrl.value([x, y, theta])     # worst-case steps to the target, 0 in it, -1 outside the domain

Keys: ``format`` ("symexp-controller/2"; version 1 files, without ``window``, load too), ``model`` (JSON of the robot configuration), ``lower``, ``eta``,
``shape``, ``periodic`` (the grid), ``map_digest``, ``target`` ([xmin, xmax, ymin, ymax] in metres),
``value`` (int32 over the grid), ``inputs`` (one row per input), ``best_input`` (int32 index into ``inputs``
per cell, -1 where none), ``intersample`` and ``reach`` (how the abstraction was built), ``version``,
``window`` ([xmin, xmax, ymin, ymax], the synthesis window the grid covers: everything outside it counted as
an obstacle; ``symbolic.domains``).
A state is in cell ``floor((state - lower) / eta)``, heading wrapped (cells are half-open).
"""

from __future__ import annotations

import json

import numpy as np

FORMAT = "symexp-controller/2"
FORMATS = ("symexp-controller/1", FORMAT)  # /2 adds ``window``: [xmin, xmax, ymin, ymax]
_KEYS = ("format", "model", "lower", "eta", "shape", "periodic", "map_digest", "target", "value", "inputs",
         "best_input", "intersample", "reach")


def validate(arrays: dict, path=None) -> None:
    """Check a controller file's arrays before use: format, keys, dtypes, shapes and their consistency.

    Raises ``ValueError`` with one line naming ``path`` and the key. Checked: ``format`` is one of
    ``FORMATS``; ``model`` is a JSON object; ``shape`` holds 2 or 3 positive integers and ``lower``, ``eta``,
    ``periodic`` one entry each (finite, ``eta > 0``); ``target`` (and ``window`` in format 2) are 4 finite
    numbers with ``min < max``; ``value`` and ``best_input`` are integer arrays of exactly ``shape``;
    ``value >= -1``; ``inputs`` is a non-empty 2-D array of finite numbers; ``best_input`` indexes it (or is
    -1) and is set wherever ``value > 0``.
    """
    where = f"{path}: " if path is not None else ""

    def fail(key, message):
        raise ValueError(f"{where}{key}: {message}")

    def scalar(key, kinds):
        a = np.asarray(arrays[key])
        if a.ndim != 0 or a.dtype.kind not in kinds:
            fail(key, f"expected a single {'string' if 'U' in kinds else 'value'}, got {a.dtype} {a.shape}")
        return a.item()

    missing = [k for k in _KEYS if k not in arrays]
    if "format" in arrays and str(np.asarray(arrays["format"])) not in FORMATS:
        fail("format", f"not a symexp reach controller (format {str(np.asarray(arrays['format']))!r})")
    if missing:
        fail(missing[0], "missing array")
    fmt = scalar("format", "US")
    for key in ("map_digest", "reach", "model"):
        scalar(key, "US")
    try:
        model = json.loads(str(np.asarray(arrays["model"])))
    except ValueError:
        model = None
    if not isinstance(model, dict):
        fail("model", "expected the JSON object of a robot configuration")
    if np.asarray(arrays["intersample"]).dtype.kind != "b" or np.asarray(arrays["intersample"]).ndim != 0:
        fail("intersample", "expected one boolean")
    shape = validate_grid(arrays, path)
    boxes = ("target", "window") if fmt.endswith("/2") else ("target",)
    if "window" in boxes and "window" not in arrays:
        fail("window", "missing array (format 2 records its synthesis window)")
    for key in boxes:
        box = np.asarray(arrays[key])
        if box.shape != (4,) or box.dtype.kind not in "fiu" or not np.isfinite(box).all() \
                or not (box[0] < box[1] and box[2] < box[3]):
            fail(key, f"expected [xmin, xmax, ymin, ymax] with min < max, got {box.tolist()!r}")
    inputs = np.asarray(arrays["inputs"])
    if inputs.ndim != 2 or inputs.shape[0] < 1 or inputs.dtype.kind not in "fiu" or not np.isfinite(inputs).all():
        fail("inputs", f"expected a non-empty 2-D array of finite numbers, got {inputs.dtype} {inputs.shape}")
    dims = tuple(int(v) for v in shape)
    for key in ("value", "best_input"):
        a = np.asarray(arrays[key])
        if a.dtype.kind not in "iu" or a.shape != dims:
            fail(key, f"expected integers of shape {dims}, got {a.dtype} {a.shape}")
    value = np.asarray(arrays["value"])
    best = np.asarray(arrays["best_input"])
    if value.size and value.min() < -1:
        fail("value", f"values must be >= -1, got {int(value.min())}")
    if best.size and (best.min() < -1 or best.max() >= inputs.shape[0]):
        fail("best_input", f"indices must lie in -1 .. {inputs.shape[0] - 1}")
    if ((value > 0) & (best < 0)).any():
        fail("best_input", "no input stored for a cell of the winning domain outside the target")


def validate_grid(arrays: dict, path=None, prefix: str = "") -> np.ndarray:
    """Check the grid arrays ``{prefix}shape``, ``lower``, ``eta``, ``periodic`` (2 or 3 positive integer
    counts; finite lower corner, positive finite eta, one flag per dimension); returns the shape. Shared
    with the joint controller files, whose robots store their grids under ``r{q}_``. ``ValueError`` naming
    ``path`` and the key."""
    where = f"{path}: " if path is not None else ""

    def fail(key, message):
        raise ValueError(f"{where}{prefix}{key}: {message}")

    for key in ("shape", "lower", "eta", "periodic"):
        if prefix + key not in arrays:
            fail(key, "missing array")
    shape = np.asarray(arrays[prefix + "shape"])
    if shape.ndim != 1 or shape.dtype.kind not in "iu" or len(shape) not in (2, 3) or (shape < 1).any():
        fail("shape", f"expected 2 or 3 positive integers, got {shape.tolist()!r}")
    n = len(shape)
    for key in ("lower", "eta"):
        a = np.asarray(arrays[prefix + key])
        if a.shape != (n,) or a.dtype.kind not in "fiu" or not np.isfinite(a).all():
            fail(key, f"expected {n} finite numbers, got {a.dtype} {a.shape}")
    if not (np.asarray(arrays[prefix + "eta"]) > 0).all():
        fail("eta", f"must be > 0, got {np.asarray(arrays[prefix + 'eta']).tolist()!r}")
    periodic = np.asarray(arrays[prefix + "periodic"])
    if periodic.shape != (n,) or periodic.dtype.kind not in "biu":
        fail("periodic", f"expected {n} booleans, got {periodic.dtype} {periodic.shape}")
    return shape


def cell_index(grid, state) -> tuple | None:
    """The cell index tuple of a concrete ``state`` (its first ``len(grid.shape)`` components) on ``grid``,
    or None outside it. ``grid`` is anything with ``lower``, ``eta``, ``shape`` and ``periodic`` (a
    ``Controller``, a ``symbolic.grid.Grid``): cell ``floor((state - lower) / eta)``, periodic dimensions wrapped."""
    shape = tuple(int(n) for n in grid.shape)
    state = np.asarray(state, dtype=float)[: len(shape)]
    idx = np.floor((state - np.asarray(grid.lower, dtype=float)) / np.asarray(grid.eta, dtype=float))
    out = []
    for i, n, wrap in zip(idx.astype(np.int64).tolist(), shape, grid.periodic):
        if wrap:
            i %= n
        elif i < 0 or i >= n:
            return None
        out.append(i)
    return tuple(out)


def flat_index(grid, state) -> int:
    """The C-order flat index of ``cell_index(grid, state)`` over ``grid.shape``, -1 outside the grid (how
    plan and joint files number their cells)."""
    cell = cell_index(grid, state)
    return -1 if cell is None else int(np.ravel_multi_index(cell, tuple(int(n) for n in grid.shape)))


def value_at(grid, value: np.ndarray, state) -> int:
    """The value (worst-case steps to the target; 0 in it) at a concrete ``state`` of a value function
    ``value`` over ``grid`` (see ``cell_index``); -1 outside the grid or the winning domain."""
    cell = cell_index(grid, state)
    return -1 if cell is None else int(np.asarray(value).reshape(tuple(int(n) for n in grid.shape))[cell])


def read_robot_fields(obj, data: dict, prefix: str = "") -> None:
    """Set on ``obj`` what every symexp lookup table stores about a robot, under ``prefix`` (``""`` in a
    controller file, ``"r{q}_"`` per robot of a joint file): ``model`` (JSON), the grid ``lower``, ``eta``,
    ``shape``, ``periodic``, the ``target`` box, ``inputs``, ``intersample`` and ``reach``."""
    obj.model = json.loads(str(data[prefix + "model"]))
    obj.lower = np.asarray(data[prefix + "lower"], dtype=float)
    obj.eta = np.asarray(data[prefix + "eta"], dtype=float)
    obj.shape = tuple(int(s) for s in data[prefix + "shape"])
    obj.periodic = tuple(bool(v) for v in data[prefix + "periodic"])
    obj.target = tuple(float(t) for t in data[prefix + "target"])
    obj.inputs = np.asarray(data[prefix + "inputs"], dtype=float)
    obj.intersample = bool(data[prefix + "intersample"])
    obj.reach = str(data[prefix + "reach"])


def read_team_fields(obj, data: dict) -> None:
    """Set on ``obj`` what both joint formats store about the team: ``format``, ``ids``, the ``(n, n)``
    separations ``d``, ``intersample``, ``map_digest`` and ``stats`` (JSON, ``{}`` when absent)."""
    obj.format = str(data["format"])
    obj.ids = [str(i) for i in data["ids"]]
    n = len(obj.ids)
    obj.d = np.asarray(data["d"], dtype=float).reshape(n, n)
    obj.intersample = bool(data["intersample"])
    obj.map_digest = str(data["map_digest"])
    obj.stats = json.loads(str(data["stats"])) if "stats" in data else {}


def find_sorted(keys: np.ndarray, key: int) -> int:
    """Index of ``key`` in the sorted array ``keys``, -1 when absent (how joint and plan files look rows up)."""
    i = int(np.searchsorted(keys, key))
    return i if i < len(keys) and keys[i] == key else -1


class Controller:
    """A loaded reach controller: lookups by concrete state. ``ValueError`` naming ``path`` and the key
    when ``data`` is not a valid controller file (``validate``)."""

    def __init__(self, data: dict, path=None):
        validate(data, path)
        self.format = str(data["format"])
        read_robot_fields(self, data)
        self.map_digest = str(data["map_digest"])
        self.values = np.asarray(data["value"], dtype=np.int32)
        self.best_input = np.asarray(data["best_input"], dtype=np.int32)
        upper = self.lower + self.eta * np.asarray(self.shape)
        default = [self.lower[0], upper[0], self.lower[1], upper[1]]
        self.window = tuple(float(w) for w in data.get("window", default))

    def cell(self, state):
        """Cell index tuple of a concrete state, or None outside the grid."""
        return cell_index(self, state)

    def value(self, state) -> int:
        """Worst-case number of steps to the target from ``state``; 0 in the target, -1 outside the domain."""
        return value_at(self, self.values, state)

    def input(self, state):
        """The stored best input at ``state`` as an array, or None in the target or outside the domain."""
        cell = self.cell(state)
        if cell is None:
            return None
        index = int(self.best_input[cell])
        return None if index < 0 else self.inputs[index].copy()


def npz_arrays(path, fmt: str | None = None, what: str = "symexp file") -> dict:
    """The arrays of a ``.npz`` file (numpy only, no pickles); with ``fmt``, ``ValueError`` unless its
    ``format`` is ``fmt``."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    if fmt is not None and str(arrays.get("format", "")) != fmt:
        raise ValueError(f"{path}: not a {what} (format {arrays.get('format')!r})")
    return arrays


def load(path) -> Controller:
    """Load a controller file written by ``symexp synth`` (numpy only; ``ValueError`` on a bad file)."""
    return Controller(npz_arrays(path), path)