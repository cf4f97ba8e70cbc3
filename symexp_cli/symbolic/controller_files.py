"""Controller files as symexp writes and reads them (format ``formats.controller_file``).

``controller_arrays`` fills the file's arrays from a ``synthesis.ReachController``; ``read_controller`` is the
numpy-only reader plus the stored robot configuration validated (``robots.robot``), every problem an
``InputError`` naming the file; ``controller_from_file`` gives a file back as a ``ReachController``."""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..errors import InputError
from ..fileio import read_npz
from ..formats.controller_file import FORMAT, Controller
from ..robots.robot import robot_config_from_dict
from .grid import Grid
from .synthesis import ReachController


def read_controller(path, data: dict | None = None):
    """``(Controller, RobotConfig)``: symexp's own reader of a controller file (``data``: its arrays when
    already read). The file is read within the memory budget (``fileio.read_npz``), checked by ``validate``
    and its stored robot configuration validated; every problem is an ``InputError`` naming the file.
    (It imports symexp's modules; ``load`` is the numpy-only reader.)"""

    data = read_npz(path) if data is None else data
    try:
        ctrl = Controller(data)
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"bad controller file: {exc}", path) from None
    return ctrl, robot_config_from_dict(ctrl.model, path)


def controller_arrays(ctrl) -> dict:
    """The arrays of the file for a solved ``symbolic.synthesis.ReachController``."""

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


def controller_from_file(path) -> ReachController:
    """A ``symexp synth`` controller file as a ``symbolic.synthesis.ReachController`` (errors name the file)."""

    c, robot = read_controller(path)
    grid = Grid(lower=c.lower, eta=c.eta, shape=c.shape, periodic=c.periodic)
    return ReachController(robot=robot, grid=grid, target=c.target, value=c.values.reshape(grid.shape),
                           best_input=c.best_input.reshape(grid.shape), inputs=c.inputs, intersample=c.intersample,
                           method=c.reach, map_digest=c.map_digest, stats={"source": str(path)})
