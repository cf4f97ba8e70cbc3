"""Joint controller files: the composed controller C_B of ``composition.compose`` as a ``.npz`` lookup table
(paper section III-D; DESIGN section 2, "Joint controller").

Like ``controller_file``, this module needs nothing but numpy, so a ROS node can copy it (with ``formats.coupled_groups``,
the one coupling-components rule, and ``controller_file``, whose ``read_robot_fields`` reads each robot's grid)
and run::

    from symexp_cli.formats.joint_file import load_joint
    jc = load_joint("joint.npz")
    us = jc.inputs({"R1": [x1, y1, th1], "R2": [x2, y2], "R3": [x3, y3]})   # id -> input array, or None
    k = jc.value({...})             # worst-case steps until every robot is in its goal set, -1 outside

Format ``symexp-joint/1``. Robots are columns ``q = 0 .. n_robots-1`` in the order of ``ids``.

* Team: ``ids``, ``d`` (``(n, n)`` d_ij in metres), ``gamma``, ``intersample`` (robot-robot separation also
  checked between samples), ``map_digest``, ``version``, ``stats`` (JSON).
* Per robot ``q`` (keys ``r{q}_...``): ``model`` (robot configuration JSON), the grid ``lower``, ``eta``,
  ``shape``, ``periodic``; ``target`` (``[xmin, xmax, ymin, ymax]``), ``inputs`` (one row per input),
  ``intersample`` and ``reach`` (how its abstraction was built), ``source`` (the controller it came from),
  ``start`` (the state composed from), ``goal_kind`` (``hold``: the goal set is the target's controlled
  invariant subset; ``park``: the whole target, where the robot stops with input ``park_input``).
  Its *universe* (every cell it can visit): ``cells`` (sorted flat cell indices, C order over ``shape``),
  and per universe cell ``value`` (int32, its own worst-case steps to its goal set; 0 in it, -1 losing),
  ``input`` (int32 index into ``inputs``, the move it makes when it is on its own; hold or park input in the
  goal), ``goal`` (bool) and ``mask`` (uint64 ``(n, block_shape[0] * words)``: the blocks it may sweep
  from that cell on; bit ``by % 64`` of word ``bx * words + by // 64``, ``words = ceil(block_shape[1]/64)``).
* Blocks: ``block_lower``, ``block_size`` (metres per axis), ``block_shape``.
* Decoupling: ``groups`` (int per robot: robots with different labels never come within d_ij of each other,
  whatever they do), ``decoupled`` (bool: alone in its group, so it just follows its own table).
* Joint tables ``t{t}_...`` for ``t < n_tables``, one per group of robots that interact: ``robots`` (their
  columns), ``states`` (int64 ``(m, n_robots)``: flat cell index per robot, -1 for robots not in the group),
  ``value`` (int32 joint worst-case steps), ``input`` (int32 ``(m, n_robots)``, -1 for absent robots) and
  ``keys`` (sorted int64: ``sum_q digit_q * key_strides[q]``, digit = the robot's index in its ``cells``, or
  ``len(cells)`` for a robot not in the group), for lookup by ``np.searchsorted``.

Lookup (``JointController.resolve``): within a group, robots whose masks at their current cells are at least
d_ij apart split the group into components; a component of one robot uses its own table, a larger one its
joint table. Masks only shrink along a run, so once split a component never needs the others again.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .controller_file import find_sorted, flat_index, npz_arrays, read_robot_fields, read_team_fields
from .coupled_groups import components as coupling_components

FORMAT = "symexp-joint/1"


class RobotPart:
    """One robot's arrays of a joint controller file."""

    def __init__(self, data: dict, q: int):
        p = f"r{q}_"
        read_robot_fields(self, data, p)
        self.goal_kind = str(data[p + "goal_kind"])
        self.park_input = int(data[p + "park_input"])
        self.cells = np.asarray(data[p + "cells"], dtype=np.int64)
        self.value = np.asarray(data[p + "value"], dtype=np.int32)
        self.input = np.asarray(data[p + "input"], dtype=np.int32)
        self.goal = np.asarray(data[p + "goal"], dtype=bool)
        self.mask = np.asarray(data[p + "mask"], dtype=np.uint64)
        self.start = np.asarray(data[p + "start"], dtype=float)
        self.source = str(data.get(p + "source", ""))

    @property
    def size(self) -> int:
        return int(len(self.cells))

    def flat_cell(self, state) -> int:
        """Flat cell index of a concrete state (half-open cells, heading wrapped), -1 outside the grid."""
        return flat_index(self, state)

    def local(self, flat: int) -> int:
        """Index of a flat cell in the universe, -1 if the robot can never be there."""
        if flat < 0:
            return -1
        return find_sorted(self.cells, flat)


class JointTable:
    def __init__(self, data: dict, t: int):
        p = f"t{t}_"
        self.robots = tuple(int(r) for r in data[p + "robots"])
        self.keys = np.asarray(data[p + "keys"], dtype=np.int64)
        self.states = np.asarray(data[p + "states"], dtype=np.int64)
        self.value = np.asarray(data[p + "value"], dtype=np.int32)
        self.input = np.asarray(data[p + "input"], dtype=np.int32)

    def find(self, key: int) -> int:
        return find_sorted(self.keys, key)


class JointController:
    """A loaded joint controller: per-robot inputs and the joint value for concrete states."""

    def __init__(self, data: dict):
        read_team_fields(self, data)
        n = len(self.ids)
        self.gamma = float(data["gamma"])
        self.block_lower = np.asarray(data["block_lower"], dtype=float)
        self.block_size = np.asarray(data["block_size"], dtype=float)
        self.block_shape = tuple(int(s) for s in data["block_shape"])
        self.groups = np.asarray(data["groups"], dtype=np.int64)
        self.decoupled = np.asarray(data["decoupled"], dtype=bool)
        self.key_strides = np.asarray(data["key_strides"], dtype=np.int64)
        self.robots = [RobotPart(data, q) for q in range(n)]
        self.tables = [JointTable(data, t) for t in range(int(data["n_tables"]))]
        self.table_of = {tab.robots: tab for tab in self.tables}

    # ------------------------------------------------------------------------------------------ geometry
    @property
    def words(self) -> int:
        return (self.block_shape[1] + 63) // 64

    def mask_bits(self, q: int, local: int) -> np.ndarray:
        """Robot q's future mask at a universe cell as a bool array ``block_shape`` (x blocks, y blocks)."""
        words = np.ascontiguousarray(self.robots[q].mask[local].astype("<u8"))
        bits = np.unpackbits(words.view(np.uint8), bitorder="little")
        return bits.reshape(self.block_shape[0], self.words * 64)[:, : self.block_shape[1]].astype(bool)

    def _radius(self, dist: float) -> tuple[int, int]:
        return tuple(int(math.ceil(dist / float(s) + 1e-9)) for s in self.block_size)

    def coupled(self, qa: int, la: int, qb: int, lb: int) -> bool:
        """Can robots qa and qb, from these universe cells, ever come closer than d_ab? (mask test)"""
        a = self.mask_bits(qa, la)
        b = self.mask_bits(qb, lb)
        rx, ry = self._radius(self.d[qa, qb])
        nx, ny = a.shape
        grown = np.zeros((nx + 2 * rx, ny + 2 * ry), dtype=bool)
        for sx in range(2 * rx + 1):
            for sy in range(2 * ry + 1):
                grown[sx: sx + nx, sy: sy + ny] |= a
        return bool(np.any(grown[rx: rx + nx, ry: ry + ny] & b))

    def components(self, robots, locals_) -> list[tuple[int, ...]]:
        """Coupling components of ``robots`` (columns) at universe cells ``locals_`` (indexed by column)."""
        robots = list(robots)
        coupled = np.zeros((len(robots), len(robots)), dtype=bool)
        for x, qa in enumerate(robots):
            for y in range(x + 1, len(robots)):
                coupled[x, y] = self.coupled(qa, locals_[qa], robots[y], locals_[robots[y]])
        comps = coupling_components(coupled, np.ones(len(robots), dtype=bool))
        return sorted(tuple(sorted(robots[x] for x in comp)) for comp in comps)

    def key(self, robots, locals_) -> int:
        key = 0
        for q, part in enumerate(self.robots):
            key += int(self.key_strides[q]) * (int(locals_[q]) if q in robots else part.size)
        return key

    # --------------------------------------------------------------------------------------------- lookup
    def locals_of(self, states) -> list[int]:
        """Universe index of each robot's cell (-1 where it is outside its universe)."""
        if isinstance(states, dict):
            states = [states[i] for i in self.ids]
        return [part.local(part.flat_cell(s)) for part, s in zip(self.robots, states)]

    def resolve(self, robots, locals_, out: list) -> int:
        """Write the input index of every robot of ``robots`` to ``out``; return the value (-1: none)."""
        robots = tuple(sorted(robots))
        if any(locals_[q] < 0 for q in robots):
            return -1
        if len(robots) == 1:
            q = robots[0]
            part = self.robots[q]
            v = int(part.value[locals_[q]])
            if v < 0:
                return -1
            out[q] = int(part.input[locals_[q]])
            return v
        comps = self.components(robots, locals_)
        if len(comps) > 1:
            worst = 0
            for comp in comps:
                v = self.resolve(comp, locals_, out)
                if v < 0:
                    return -1
                worst = max(worst, v)
            return worst
        table = self.table_of.get(robots)
        if table is None:
            return -1
        row = table.find(self.key(robots, locals_))
        if row < 0:
            return -1
        for q in robots:
            out[q] = int(table.input[row, q])
        return int(table.value[row])

    def input_indices(self, states) -> tuple[list[int], list[int]]:
        """Per-robot input index (-1: none) and per-robot value of its group (-1: outside the domain)."""
        locals_ = self.locals_of(states)
        out = [-1] * len(self.ids)
        values = [-1] * len(self.ids)
        for g in sorted(set(self.groups.tolist())):
            members = [q for q in range(len(self.ids)) if self.groups[q] == g]
            got = [-1] * len(self.ids)
            v = self.resolve(members, locals_, got)
            for q in members:
                values[q] = v
                out[q] = got[q] if v >= 0 else -1
        return out, values

    def inputs(self, states) -> dict:
        """``{id: input array}`` for concrete states (dict by id, or a sequence in ``ids`` order); None for a
        robot whose group has left the joint controller's domain."""
        index, _ = self.input_indices(states)
        return {rid: (None if u < 0 else self.robots[q].inputs[u].copy())
                for q, (rid, u) in enumerate(zip(self.ids, index))}

    def value(self, states) -> int:
        """Worst-case steps until every robot is in its goal set (max over groups), -1 outside the domain."""
        _, values = self.input_indices(states)
        return -1 if min(values) < 0 else max(values)

    def in_goal(self, states) -> dict:
        """``{id: bool}``: is the robot in its goal set (holding, or parked)?"""
        locals_ = self.locals_of(states)
        return {rid: bool(l >= 0 and part.goal[l]) for rid, part, l in zip(self.ids, self.robots, locals_)}


def joint_arrays(ids, d, gamma: float, intersample: bool, map_digest: str, version: str, groups, key_strides,
                 blocks: dict, robots: list[dict], tables: list[dict], stats: dict) -> dict:
    """The arrays of a ``symexp-joint/1`` file (write them with ``fileio.write_npz``; see the module).

    ``groups``: group label per robot; ``blocks``: ``block_lower``, ``block_size``, ``block_shape``;
    ``robots[q]``: robot q's arrays by their names without the ``r{q}_`` prefix; ``tables[t]``: table t's
    ``robots``, ``keys``, ``states``, ``value`` and ``input``.
    """
    groups = np.asarray(groups, dtype=np.int64)
    out = {"format": np.array(FORMAT), "version": np.array(version), "ids": np.array(list(ids)),
           "d": np.asarray(d, float), "gamma": np.array(float(gamma)), "intersample": np.array(bool(intersample)),
           "map_digest": np.array(map_digest), "groups": groups,
           "decoupled": np.array([int(np.sum(groups == g)) == 1 for g in groups], dtype=bool),
           "key_strides": np.asarray(key_strides, np.int64).copy(), "n_tables": np.array(len(tables)),
           "stats": np.array(json.dumps(stats)), **blocks}
    for q, part in enumerate(robots):
        out.update({f"r{q}_{name}": value for name, value in part.items()})
    for t, table in enumerate(tables):
        out.update({f"t{t}_{name}": value for name, value in table.items()})
    return out


def load_joint(path) -> JointController:
    """Load a joint controller file written by ``symexp compose``."""
    return JointController(npz_arrays(path, FORMAT, "symexp joint controller"))
