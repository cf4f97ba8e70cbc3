"""Joint controller files of the reservation coordination, format ``symexp-joint/2`` (numpy only).

A ROS node can copy this module with ``controller_file`` (both import only numpy and the standard library; the robot
grid fields are read by ``formats.controller_file.read_robot_fields``) and run::

    from symexp_cli.formats.plan_file import load_plans
    jp = load_plans("joint.npz")
    u = jp.input("R1", k, [x, y, theta])   # input to apply at step k (k = 0 when the file was made), or None
    v = jp.value("R1", k, [x, y, theta])   # steps until R1 is parked in its target; -1 outside its tube

Team keys: ``format``, ``version``, ``reservations.coordination`` ("reservations"), ``ids``, ``order`` (the planning
order, informative: the guarantees do not depend on it), ``d`` (``(n, n)`` d_ij, metres), ``intersample``,
``map_digest``, ``stats`` (JSON). Per robot ``q`` (keys ``r{q}_...``, robots in ``ids`` order): ``model``
(robot configuration JSON), grid ``lower``, ``eta``, ``shape``, ``periodic``; ``target``
(``[xmin, xmax, ymin, ymax]``), ``inputs`` (one row per input), ``intersample``, ``reach``, ``start`` (the
state it was planned from), ``mode`` (static | delay | full | park), ``first_speed`` (largest speed component
allowed at step 0, NaN when unrestricted), and the rows of its plan, sorted by ``(k, cell)``: ``k`` (int32
step), ``cell`` (int64 flat cell ``(i * ny + j) * nk + h``, C order over ``shape``), ``value`` (int32 steps to
parked in the target), ``action`` (int32 row of ``inputs``; -1 = the zero input, parked or waiting in place)
and ``hull`` (float ``(R, 4)`` ``xmin, xmax, ymin, ymax``: where the robot may be during that step). After its
last step every row is parked for ever. ``symexp verify`` re-checks every row and every pair.
"""

from __future__ import annotations

import math

import numpy as np

from .controller_file import find_sorted, flat_index, npz_arrays, read_robot_fields, read_team_fields

FORMAT = "symexp-joint/2"
PARK = -1
ROW_KEYS = ("k", "cell", "value", "action", "hull")


class PlanTable:
    """One robot's rows of a joint file, with lookup by step and concrete state."""

    def __init__(self, data: dict, q: int):
        p = f"r{q}_"
        read_robot_fields(self, data, p)
        self.start = np.asarray(data[p + "start"], dtype=float)
        self.mode = str(data[p + "mode"])
        fs = float(data[p + "first_speed"])
        self.first_speed = None if math.isnan(fs) else fs
        self.k = np.asarray(data[p + "k"], dtype=np.int32)
        self.cell = np.asarray(data[p + "cell"], dtype=np.int64)
        self.value = np.asarray(data[p + "value"], dtype=np.int32)
        self.action = np.asarray(data[p + "action"], dtype=np.int32)
        self.hull = np.asarray(data[p + "hull"], dtype=float).reshape(-1, 4)
        self.ncells = int(np.prod(self.shape))
        self.keys = self.k.astype(np.int64) * self.ncells + self.cell

    @property
    def horizon(self) -> int:
        return int(self.k.max()) if len(self.k) else 0

    def flat_cell(self, state) -> int:
        """Flat cell of a concrete state (half-open cells, heading wrapped), -1 outside the grid."""
        return flat_index(self, state)

    def row(self, k: int, state) -> int:
        """Row of the state at step ``k`` (the last step when beyond it), -1 outside the tube."""
        cell = self.flat_cell(state)
        if cell < 0:
            return -1
        key = min(int(k), self.horizon) * self.ncells + cell
        return find_sorted(self.keys, key)


class JointPlans:
    """A loaded ``symexp-joint/2`` file."""

    def __init__(self, data: dict):
        read_team_fields(self, data)
        n = len(self.ids)
        self.order = [str(i) for i in data["order"]]
        self.tables = [PlanTable(data, q) for q in range(n)]

    def table(self, rid: str) -> PlanTable:
        return self.tables[self.ids.index(rid)]

    def input(self, rid: str, k: int, state):
        """The input (array) robot ``rid`` applies at step ``k`` in ``state``; None outside its tube."""
        t = self.table(rid)
        r = t.row(k, state)
        if r < 0:
            return None
        a = int(t.action[r])
        return np.zeros(t.inputs.shape[1]) if a == PARK else t.inputs[a].copy()

    def value(self, rid: str, k: int, state) -> int:
        t = self.table(rid)
        r = t.row(k, state)
        return -1 if r < 0 else int(t.value[r])


def load_plans(path) -> JointPlans:
    """Load a ``symexp-joint/2`` file (written by ``symexp compose`` or ``symexp simulate``)."""
    return JointPlans(npz_arrays(path, FORMAT, "symexp reservation joint controller"))
