"""Controller files: the reach controller as a ``.npz`` lookup table (DESIGN section 2).

The file needs nothing but numpy to use, so a ROS node can copy this one module (it imports only numpy and
the standard library) and run::

    from symexp_cli.controller import load
    ctrl = load("R1.npz")
    u = ctrl.input([x, y, theta])     # best input (v, omega), or None in the target / outside the domain
    k = ctrl.value([x, y, theta])     # worst-case steps to the target, 0 in it, -1 outside the domain

Keys: ``format`` ("symexp-controller/2"; version 1 files, without ``window``, load too), ``model`` (JSON of the robot configuration), ``lower``, ``eta``,
``shape``, ``periodic`` (the grid), ``map_digest``, ``target`` ([xmin, xmax, ymin, ymax] in metres),
``value`` (int32 over the grid), ``inputs`` (one row per input), ``best_input`` (int32 index into ``inputs``
per cell, -1 where none), ``intersample`` and ``reach`` (how the abstraction was built), ``version``,
``window`` ([xmin, xmax, ymin, ymax], the synthesis window the grid covers: everything outside it counted as
an obstacle; ``windows``).
A state is in cell ``floor((state - lower) / eta)``, heading wrapped (cells are half-open).
"""

from __future__ import annotations

import json
import math

import numpy as np

FORMAT = "symexp-controller/2"
FORMATS = ("symexp-controller/1", FORMAT)


class Controller:
    """A loaded reach controller: lookups by concrete state."""

    def __init__(self, data: dict):
        self.format = str(data["format"])
        self.model = json.loads(str(data["model"]))
        self.lower = np.asarray(data["lower"], dtype=float)
        self.eta = np.asarray(data["eta"], dtype=float)
        self.shape = tuple(int(s) for s in data["shape"])
        self.periodic = tuple(bool(p) for p in data["periodic"])
        self.map_digest = str(data["map_digest"])
        self.target = tuple(float(t) for t in data["target"])
        self.values = np.asarray(data["value"], dtype=np.int32)
        self.inputs = np.asarray(data["inputs"], dtype=float)
        self.best_input = np.asarray(data["best_input"], dtype=np.int32)
        self.intersample = bool(data["intersample"])
        self.reach = str(data["reach"])
        upper = self.lower + self.eta * np.asarray(self.shape)
        default = [self.lower[0], upper[0], self.lower[1], upper[1]]
        self.window = tuple(float(w) for w in data.get("window", default))

    def cell(self, state):
        """Cell index tuple of a concrete state, or None outside the grid."""
        state = np.asarray(state, dtype=float)[: len(self.shape)]
        idx = []
        for q, (x, lo, eta, n, wrap) in enumerate(zip(state, self.lower, self.eta, self.shape, self.periodic)):
            if wrap:
                period = eta * n
                x = (x - lo) % period + lo
            i = math.floor((x - lo) / eta)
            if wrap:
                i %= n
            elif i < 0 or i >= n:
                return None
            idx.append(i)
        return tuple(idx)

    def value(self, state) -> int:
        """Worst-case number of steps to the target from ``state``; 0 in the target, -1 outside the domain."""
        cell = self.cell(state)
        return -1 if cell is None else int(self.values[cell])

    def input(self, state):
        """The stored best input at ``state`` as an array, or None in the target or outside the domain."""
        cell = self.cell(state)
        if cell is None:
            return None
        index = int(self.best_input[cell])
        return None if index < 0 else self.inputs[index].copy()


def load(path) -> Controller:
    """Load a controller file written by ``symexp synth``."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    if str(arrays.get("format", "")) not in FORMATS:
        raise ValueError(f"{path}: not a symexp reach controller (format {arrays.get('format')!r})")
    return Controller(arrays)


def controller_arrays(ctrl) -> dict:
    """The arrays of the file for a solved ``synthesis.ReachController``."""
    from . import __version__

    grid = ctrl.grid
    return {
        "format": np.array(FORMAT),
        "version": np.array(__version__),
        "model": np.array(ctrl.robot.to_json()),
        **grid.to_npz(),
        "map_digest": np.array(ctrl.map_digest),
        "target": np.asarray(ctrl.target, dtype=float),
        "value": ctrl.value.astype(np.int32),
        "inputs": np.asarray(ctrl.inputs, dtype=float),
        "best_input": ctrl.best_input.astype(np.int32),
        "intersample": np.array(bool(ctrl.intersample)),
        "reach": np.array(ctrl.method),
        "window": np.asarray([grid.lower[0], grid.upper[0], grid.lower[1], grid.upper[1]], dtype=float),
    }
