"""Independent re-check of a joint controller file (DESIGN section 4; paper Lemmas 3.8, 3.11, Theorem 3.13).

Shares no code with ``composition.compose`` or ``robots.models``: it reads the file through the numpy-only loader ``formats.joint_file``
(whose lookup rule is what a robot executes) and recomputes everything else with the verifier's own reach and
sweep boxes (``verify.reach``), the grid cell rule and the map (``verify.controller.obstacle_cells_direct``; the moves
in ``verify.moves``). A joint controller passes iff

* the map digest matches; with a team file, every robot's configuration matches the team's, the file's
  ``d_ij`` (what the loader splits components with, so what runs) is at least the team's for every pair, and
  the team's ``gamma`` is checked (so a file is rejected for a team that asks more);
* every move any table can make (cell, input) is admissible: the input lies in the robot's input bounds, the
  successor box (recomputed cell by cell from the reach box) stays in the grid, and neither the cell nor the
  successor box nor, with the robot's inter-sample flag, the hull of them and the sweep box (every position
  between the samples, the arc included) meets an obstacle; every successor cell is in the robot's universe.
  What a move sweeps (its *hull* below) is the cell, the successor box and the sweep box, whatever the flag
  (the robot drives the arc either way). A ``park`` move is the zero input at a cell of the target, under which the
  model's nominal motion is zero (the robot is assumed to stay put);
* each robot's own table: value 0 exactly on its goal cells, which lie wholly in its target box; a hold
  input keeps every successor in the goal; elsewhere every successor has a smaller value;
* future masks cover the future: for every move used anywhere, the blocks of its hull are in the cell's
  mask and every successor's mask is contained in it (an inductive invariant, so a mask contains every
  position the robot can occupy from that cell on, at and between samples);
* decoupling: robots of different groups have masks at their start cells at least ``d_ij`` apart
  (infinity norm between closed blocks, dilation computed here), and so does every split of a group into
  components that the lookup makes;
* every joint table row: the pair condition of the corrected Definition 3.10 for every pair of its robots,
  checked over every pair of successor cells with the sound margin ``(eta_i + eta_j) / 2``, the hull
  separation between samples (with ``intersample``), and every joint successor, resolved as the loader
  resolves it (components by masks, then their tables), has a smaller value;
* every group's start state resolves to a value.

Then the value is a ranking function of the closed loop, so every run from the start reaches the state
where every robot is in its goal set within that many steps, and all the separation and obstacle claims
hold along the way (Theorem 3.13 with the corrected Lemma 3.8 and Definition 3.10).
"""

from __future__ import annotations

import json
import math
from typing import NamedTuple

import numba as nb
import numpy as np

from ..formats.coupled_groups import component_labels
from ..formats.joint_file import FORMAT, JointController
from .controller import Verdict
from .moves import PAIR_REASONS, RobotMoves, pair_successors

_component_labels = nb.njit(cache=True)(component_labels)


def _same_robot(a: dict, b: dict) -> bool:
    strip = ("eta", "reach")
    return (json.dumps({k: v for k, v in a.items() if k not in strip}, sort_keys=True)
            == json.dumps({k: v for k, v in b.items() if k not in strip}, sort_keys=True))


def _unpack(jc: JointController, q: int) -> np.ndarray:
    masks = np.ascontiguousarray(jc.robots[q].mask.astype("<u8"))
    bits = np.unpackbits(masks.view(np.uint8), axis=1, bitorder="little")
    nbx, nby = jc.block_shape
    return bits.reshape(len(masks), nbx, -1)[:, :, :nby].astype(bool)


def _pack(bits: np.ndarray, words: int) -> np.ndarray:
    n, nbx, nby = bits.shape
    full = np.zeros((n, nbx, words * 64), dtype=bool)
    full[:, :, :nby] = bits
    packed = np.packbits(full, axis=2, bitorder="little")
    return np.ascontiguousarray(packed).view("<u8").reshape(n, nbx * words).astype(np.uint64)


def _grow(bits: np.ndarray, axis: int, r: int) -> np.ndarray:
    """OR of the 2r+1 shifts of a bool array along ``axis`` (blocks beyond the raster are empty)."""
    if r <= 0:
        return bits
    out = bits.copy()
    n = bits.shape[axis]
    for s in range(1, min(r, n - 1) + 1):
        lo = [slice(None)] * bits.ndim
        hi = [slice(None)] * bits.ndim
        lo[axis], hi[axis] = slice(s, None), slice(None, n - s)
        out[tuple(lo)] |= bits[tuple(hi)]
        out[tuple(hi)] |= bits[tuple(lo)]
    return out


@nb.njit(cache=True)
def _check_masks(loc, sp, succ, blocks, masks, words):
    """Index of the first pair whose hull blocks or successor masks escape its cell's mask (-1: none)."""
    for p in range(loc.shape[0]):
        row = masks[loc[p]]
        for bx in range(blocks[p, 0], blocks[p, 1] + 1):
            for by in range(blocks[p, 2], blocks[p, 3] + 1):
                if not (row[bx * words + (by >> 6)] >> np.uint64(by & 63)) & np.uint64(1):
                    return p
        for t in range(sp[p], sp[p + 1]):
            other = masks[succ[t]]
            for w in range(row.shape[0]):
                if other[w] & ~row[w]:
                    return p
    return -1


class _Lookup(NamedTuple):
    """What the loader's lookup rule reads, rebuilt by the verifier. Robot q's universe cells are the global
    cells ``off[q]:off[q] + n_loc[q]``."""

    off: np.ndarray
    """int64 ``(n,)``: global cell of each robot's universe cell 0."""
    n_loc: np.ndarray
    """int64 ``(n,)``: universe sizes."""
    stride: np.ndarray
    """int64 ``(n,)``: key strides (digit ``n_loc[q]`` for a robot not in the state)."""
    masks: np.ndarray
    """uint64 ``(cells, words)``: the file's future mask per global cell."""
    dil: np.ndarray
    """uint64: masks dilated here by d_ij; robot a's rows for robot b are ``dil_off[a, b] + local``."""
    dil_off: np.ndarray
    """int64 ``(n, n)``."""
    single: np.ndarray
    """int64 per global cell: the robot's own table's value."""
    table_of: np.ndarray
    """int64 ``(2 ** n,)``: joint table of each set of robots (bit q: robot q), -1 none."""
    t_start: np.ndarray
    """int64 per table: its first row in ``t_keys``."""
    t_end: np.ndarray
    """int64 per table: one past its last row."""
    t_keys: np.ndarray
    """int64: every table's sorted keys, concatenated."""
    t_value: np.ndarray
    """int64: the value of each row."""


@nb.njit(cache=True)
def _coupled(lk, a, la, b, lb):
    ra = lk.dil_off[a, b] + la
    rb = lk.off[b] + lb
    for w in range(lk.masks.shape[1]):
        if lk.dil[ra, w] & lk.masks[rb, w]:
            return True
    return False


@nb.njit(cache=True)
def _resolve(lk, loc):
    """The value the loader's rule gives a joint state (local cell per robot, -1 absent), -1 if none."""
    n = loc.shape[0]
    coupled = np.zeros((n, n), dtype=np.bool_)
    for a in range(n):
        if loc[a] < 0:
            continue
        for b in range(a + 1, n):
            if loc[b] >= 0:
                coupled[a, b] = _coupled(lk, a, loc[a], b, loc[b])
    labels = np.empty(n, dtype=np.int64)
    worst = 0
    for c in range(_component_labels(coupled, loc >= 0, labels)):
        members = 0
        only = -1
        subset = 0
        key = 0
        for b in range(n):
            if labels[b] == c:
                members += 1
                only = b
                subset |= 1 << b
                key += loc[b] * lk.stride[b]
            else:
                key += lk.n_loc[b] * lk.stride[b]
        if members == 1:
            v = lk.single[lk.off[only] + loc[only]]
        else:
            t = lk.table_of[subset]
            if t < 0:
                return -1
            lo = lk.t_start[t]
            hi = lk.t_end[t]
            while lo < hi:
                mid = (lo + hi) // 2
                if lk.t_keys[mid] < key:
                    lo = mid + 1
                else:
                    hi = mid
            if lo >= lk.t_end[t] or lk.t_keys[lo] != key:
                return -1
            v = lk.t_value[lo]
        if v < 0:
            return -1
        if v > worst:
            worst = v
    return worst


@nb.njit(cache=True)
def _check_rows(lk, rows_loc, rows_pair, rows_value, centers, pair_sp, pair_succ, pair_hull, pair_ok, d, marg,
                gamma, intersample):
    """First failing joint-table row and its reason code (-1, 0 if none): 1 value < 1, 2 inadmissible move,
    3 too close now, 4 a successor pair breaks the corrected safety condition, 5 hulls too close,
    6 a joint successor is not resolved, 7 a joint successor without a smaller value."""
    nrow, n = rows_loc.shape
    loc = np.empty(n, np.int64)
    idx = np.zeros(n, np.int64)
    # memo of resolved joint successors (a state is the successor of many rows)
    cap = 1
    while cap < 8 * nrow + 1024:
        cap *= 2
    memo_key = np.full(cap, -1, np.int64)
    memo_val = np.zeros(cap, np.int64)
    used = 0
    for row in range(nrow):
        v = rows_value[row]
        if v < 1:
            return row, 1
        for a in range(n):
            if rows_loc[row, a] >= 0 and not pair_ok[rows_pair[row, a]]:
                return row, 2
        for a in range(n):
            if rows_loc[row, a] < 0:
                continue
            pa = rows_pair[row, a]
            ga = lk.off[a] + rows_loc[row, a]
            for b in range(a + 1, n):
                if rows_loc[row, b] < 0:
                    continue
                pb = rows_pair[row, b]
                gb = lk.off[b] + rows_loc[row, b]
                h_now = max(abs(centers[ga, 0] - centers[gb, 0]), abs(centers[ga, 1] - centers[gb, 1])) \
                    - marg[a, b] - d[a, b]
                if h_now < 0:
                    return row, 3
                h_min = 1e300
                for s in range(pair_sp[pa], pair_sp[pa + 1]):
                    sa = lk.off[a] + pair_succ[s]
                    for t in range(pair_sp[pb], pair_sp[pb + 1]):
                        sb = lk.off[b] + pair_succ[t]
                        h = max(abs(centers[sa, 0] - centers[sb, 0]), abs(centers[sa, 1] - centers[sb, 1])) \
                            - marg[a, b] - d[a, b]
                        if h < h_min:
                            h_min = h
                if h_min < 0 or h_min < (1.0 - gamma) * h_now:
                    return row, 4
                if intersample:
                    gx = max(0.0, max(pair_hull[pb, 0] - pair_hull[pa, 1], pair_hull[pa, 0] - pair_hull[pb, 1]))
                    gy = max(0.0, max(pair_hull[pb, 2] - pair_hull[pa, 3], pair_hull[pa, 2] - pair_hull[pb, 3]))
                    if max(gx, gy) < d[a, b]:
                        return row, 5
        for a in range(n):
            idx[a] = 0
        while True:
            for a in range(n):
                if rows_loc[row, a] < 0:
                    loc[a] = -1
                else:
                    loc[a] = pair_succ[pair_sp[rows_pair[row, a]] + idx[a]]
            key = 0
            for a in range(n):
                key += (loc[a] if loc[a] >= 0 else lk.n_loc[a]) * lk.stride[a]
            h = (key * 0x9E3779B1) & (cap - 1)
            while memo_key[h] != -1 and memo_key[h] != key:
                h = (h + 1) & (cap - 1)
            if memo_key[h] == key:
                w = memo_val[h]
            else:
                w = _resolve(lk, loc)
                if used < cap // 2:
                    memo_key[h] = key
                    memo_val[h] = w
                    used += 1
            if w < 0:
                return row, 6
            if w >= v:
                return row, 7
            a = n - 1
            while a >= 0:
                if rows_loc[row, a] >= 0:
                    idx[a] += 1
                    if idx[a] < pair_sp[rows_pair[row, a] + 1] - pair_sp[rows_pair[row, a]]:
                        break
                    idx[a] = 0
                a -= 1
            if a < 0:
                break
    return -1, 0


_ROW_REASONS = {1: "a joint state outside the target has a value below 1",
                2: "a robot's stored input is not admissible there",
                3: "two robots are already closer than d_ij + (eta_i + eta_j)/2 (Lemma 3.8, corrected)",
                4: "a pair of successor cells breaks min dist_hat(x') >= (1 - gamma) dist_hat(x) "
                   "(Definition 3.10, corrected: every successor)",
                5: "the hulls of two robots' motion during the step are closer than d_ij",
                6: "a joint successor has no entry in the controller",
                7: "a joint successor does not have a smaller value"}


class _Failure(Exception):
    """A failed check: the verdict's message and, for a joint-table row, its counterexample."""

    def __init__(self, message: str, info: dict | None = None):
        super().__init__(message)
        self.info = info


def verify_joint(jc: JointController, occ_map, team=None, check_digest: bool = True) -> Verdict:
    """Re-check every guarantee of a loaded joint controller on ``occ_map`` from scratch (see the module)."""
    if jc.format != FORMAT:
        return Verdict(False, 0, f"not a joint controller (format {jc.format!r})")
    inexact = [rid for rid, part in zip(jc.ids, jc.robots) if any(float(v) for v in part.model.get("localization", [0]))]
    if inexact:
        return Verdict(False, 0, f"robot(s) {inexact} act on estimates with a localization error, which the paper's "
                                 "composition (symexp-joint/1) does not model")
    try:
        d, gamma = _team_parameters(jc, occ_map, team, check_digest)
        robots = [RobotMoves(part, occ_map) for part in jc.robots]
        pairs = _used_pairs(jc, robots)
        _check_own_tables(jc, robots, pairs)
        _check_moves(jc, robots, pairs)
        bits = _check_future_masks(jc, robots, pairs)
        start = _start_cells(jc, robots)
        lk = _lookup(jc, robots, bits, d, start)
        checked = int(lk.single.size) + _check_joint_tables(jc, robots, pairs, lk, d, gamma)
        _check_starts(jc, lk, d, start)
    except _Failure as failure:
        return Verdict(False, 0, str(failure), failure.info)
    groups = sorted(set(jc.groups.tolist()))
    n = len(jc.ids)
    return Verdict(True, checked, f"ok: {checked} states checked ({len(jc.tables)} joint tables, "
                                  f"{sum(len(t.keys) for t in jc.tables)} joint states, groups "
                                  f"{[[jc.ids[q] for q in range(n) if jc.groups[q] == g] for g in groups]})")


def _team_parameters(jc: JointController, occ_map, team, check_digest: bool):
    """``(d, gamma)`` to check: the file's d (what the loader splits components with, so what runs), which
    must be at least the team's, and the team's gamma when a team is given."""
    if check_digest and jc.map_digest != occ_map.digest:
        raise _Failure(f"map digest mismatch: controller made for {jc.map_digest[:12]}, map is "
                       f"{occ_map.digest[:12]}")
    d = jc.d.copy()
    gamma = jc.gamma
    if team is not None:
        for q, rid in enumerate(jc.ids):
            if rid not in team.ids:
                raise _Failure(f"robot {rid} is not in the team {team.ids}")
            if not _same_robot(jc.robots[q].model, team.entry(rid).robot.source):
                raise _Failure(f"robot {rid}: the controller was made for another robot configuration")
        for a, ra in enumerate(jc.ids):
            for b, rb_id in enumerate(jc.ids):
                if a < b and d[a, b] < float(team.d_ij(ra, rb_id)) - 1e-12:
                    raise _Failure(f"d_ij of {ra}-{rb_id} in the file is {d[a, b]:g} m, below the team's "
                                   f"{float(team.d_ij(ra, rb_id)):g} m")
        gamma = float(team.gamma)
    if not 0.0 < gamma <= 1.0:
        raise _Failure(f"gamma must be in (0, 1], got {gamma}")
    return d, gamma


def _used_pairs(jc: JointController, robots) -> list:
    """Per robot, every (cell, input) pair any table uses, recomputed: ``(pairs, ok, reason, sp, succ, hull)``
    with ``pairs`` sorted ``(m, 2)`` (local cell, input), the rest from ``verify.moves.pair_successors``."""
    used = [[] for _ in robots]
    for q, rb in enumerate(robots):
        part = rb.part
        if len(part.value) != part.size or len(part.input) != part.size or len(part.goal) != part.size:
            raise _Failure(f"robot {jc.ids[q]}: per-cell arrays do not match its universe")
        if np.any(np.diff(part.cells) <= 0):
            raise _Failure(f"robot {jc.ids[q]}: universe cells are not sorted and unique")
        dom = np.nonzero(part.value >= 0)[0]
        used[q].append(np.stack([dom, part.input[dom]], axis=1))
    for tab in jc.tables:
        for q in tab.robots:
            loc = np.array([robots[q].local_of[c] if c >= 0 else -1 for c in tab.states[:, q]], dtype=np.int64)
            if np.any(loc < 0):
                raise _Failure(f"table {tab.robots}: a state of robot {jc.ids[q]} is not in its universe")
            used[q].append(np.stack([loc, tab.input[:, q].astype(np.int64)], axis=1))
    pairs = []
    for q, rb in enumerate(robots):
        allp = np.unique(np.concatenate(used[q]), axis=0)
        pairs.append((allp,) + pair_successors(rb, allp[:, 0], allp[:, 1]))
    return pairs


def _pair_index(pairs, robots, q: int, loc, inp) -> np.ndarray:
    """Row of each (local cell, input) in robot q's sorted pairs."""
    allp = pairs[q][0]
    width = len(robots[q].part.inputs) + 1
    return np.searchsorted(allp[:, 0] * width + allp[:, 1], np.asarray(loc) * width + np.asarray(inp))


def _check_own_tables(jc: JointController, robots, pairs) -> None:
    """Each robot's own table: goal cells are value 0 and inside the target, holds stay in the goal, and
    elsewhere every successor has a smaller value."""
    for q, rb in enumerate(robots):
        part = rb.part
        allp, ok, reason, sp, succ, hull = pairs[q]
        dom = np.nonzero(part.value >= 0)[0]
        if np.any(part.goal != (part.value == 0)):
            bad = np.nonzero(part.goal != (part.value == 0))[0][0]
            raise _Failure(f"robot {jc.ids[q]}: goal cells and value-0 cells differ at cell {int(part.cells[bad])}")
        pid = _pair_index(pairs, robots, q, dom, part.input[dom])
        if np.any(~ok[pid]):
            bad = int(np.argmax(~ok[pid]))
            raise _Failure(f"robot {jc.ids[q]}, cell {int(part.cells[dom[bad]])} (own table): "
                           f"{PAIR_REASONS.get(int(reason[pid[bad]]), 'inadmissible')}")
        zero = dom[part.value[dom] == 0]
        lo = np.stack([rb.center[zero, 0] - part.eta[0] / 2, rb.center[zero, 1] - part.eta[1] / 2], axis=1)
        hi = lo + part.eta[:2]
        xmin, xmax, ymin, ymax = part.target
        inside = ((lo[:, 0] >= xmin - 1e-9) & (hi[:, 0] <= xmax + 1e-9) & (lo[:, 1] >= ymin - 1e-9)
                  & (hi[:, 1] <= ymax + 1e-9))
        if not inside.all():
            raise _Failure(f"robot {jc.ids[q]}: a goal cell is not inside its target box {part.target}")
        for l, p in zip(dom, pid):
            s = succ[sp[p]:sp[p + 1]]
            v = part.value[l]
            if v == 0:
                if part.value[s].min() != 0 or part.value[s].max() != 0:
                    raise _Failure(f"robot {jc.ids[q]}, cell {int(part.cells[l])}: its hold input lets it leave "
                                   f"its goal set")
            elif part.value[s].min() < 0 or part.value[s].max() >= v:
                raise _Failure(f"robot {jc.ids[q]}, cell {int(part.cells[l])}: a successor is outside its own "
                               f"table's domain or has no smaller value")


def _check_moves(jc: JointController, robots, pairs) -> None:
    """Every move any table makes is admissible."""
    for q in range(len(robots)):
        allp, ok, reason, sp, succ, hull = pairs[q]
        if not ok.all():
            bad = int(np.argmax(~ok))
            raise _Failure(f"robot {jc.ids[q]}, cell {int(robots[q].part.cells[allp[bad, 0]])}, input "
                           f"{int(allp[bad, 1])}: {PAIR_REASONS.get(int(reason[bad]), 'inadmissible')}")


def _check_future_masks(jc: JointController, robots, pairs) -> list:
    """Masks cover the future (an inductive invariant); returns every robot's masks as bool blocks."""
    nbx, nby = jc.block_shape
    words = (nby + 63) // 64
    bits = []
    for q, rb in enumerate(robots):
        part = rb.part
        if part.mask.shape != (part.size, nbx * words):
            raise _Failure(f"robot {jc.ids[q]}: mask array has shape {part.mask.shape}, expected "
                           f"{(part.size, nbx * words)}")
        allp, ok, reason, sp, succ, hull = pairs[q]
        bl = jc.block_lower
        bs = jc.block_size
        # blocks covering each hull; a hull edge on a block edge does not reach into the next block
        blocks = np.stack([np.floor((hull[:, 0] - bl[0]) / bs[0] + 1e-9),
                           np.ceil((hull[:, 1] - bl[0]) / bs[0] - 1e-9) - 1,
                           np.floor((hull[:, 2] - bl[1]) / bs[1] + 1e-9),
                           np.ceil((hull[:, 3] - bl[1]) / bs[1] - 1e-9) - 1], axis=1).astype(np.int64)
        if (blocks[:, 0].min() < 0 or blocks[:, 2].min() < 0 or blocks[:, 1].max() >= nbx
                or blocks[:, 3].max() >= nby):
            raise _Failure(f"robot {jc.ids[q]}: a move's hull lies outside the block raster")
        p = _check_masks(allp[:, 0], sp, succ, blocks, part.mask, words)
        if p >= 0:
            raise _Failure(f"robot {jc.ids[q]}, cell {int(part.cells[allp[p, 0]])}: its future mask misses part "
                           f"of what it can sweep from there")
        bits.append(_unpack(jc, q))
    return bits


def _start_cells(jc: JointController, robots) -> np.ndarray:
    start = np.full(len(robots), -1, dtype=np.int64)
    for q, rb in enumerate(robots):
        start[q] = rb.part.local(rb.part.flat_cell(rb.part.start))
        if start[q] < 0:
            raise _Failure(f"robot {jc.ids[q]}: its start state is outside its universe")
    return start


def _lookup(jc: JointController, robots, bits, d, start) -> _Lookup:
    """The loader's lookup data, with the masks dilated here: blocks closer than d_ij to each mask (closed
    blocks); a robot alone in its group needs that only at its start cell (the decoupling check)."""
    n = len(robots)
    words = (jc.block_shape[1] + 63) // 64
    dil_rows, dil_off, row, cache = [], np.zeros((n, n), dtype=np.int64), 0, {}
    for a in range(n):
        alone = int(np.sum(jc.groups == jc.groups[a])) == 1
        for b in range(n):
            if a == b:
                continue
            rx, ry = (int(math.ceil(d[a, b] / float(s) + 1e-9)) for s in jc.block_size)
            if (a, rx, ry) not in cache:
                if alone:
                    grown = np.zeros_like(bits[a])
                    grown[start[a]] = _grow(_grow(bits[a][start[a]: start[a] + 1], 1, rx), 2, ry)[0]
                else:
                    grown = _grow(_grow(bits[a], 1, rx), 2, ry)
                dil_rows.append(_pack(grown, words))
                cache[(a, rx, ry)] = row
                row += robots[a].part.size
            dil_off[a, b] = cache[(a, rx, ry)]
    n_loc = np.array([r.part.size for r in robots], dtype=np.int64)
    stride = np.ones(n, dtype=np.int64)
    for q in range(1, n):
        stride[q] = stride[q - 1] * (n_loc[q - 1] + 1)
    if not np.array_equal(stride, jc.key_strides):
        raise _Failure("key_strides do not match the universes")
    table_of = np.full(1 << n, -1, dtype=np.int64)
    t_start, t_end, t_keys, t_value = [], [], [], []
    pos = 0
    for t, tab in enumerate(jc.tables):
        members = sum(1 << q for q in tab.robots)
        if len(tab.robots) < 2 or table_of[members] >= 0:
            raise _Failure(f"table {t}: a joint table needs two or more robots and one table per group")
        table_of[members] = t
        loc = np.full(tab.states.shape, -1, dtype=np.int64)
        for q in tab.robots:
            loc[:, q] = robots[q].local_of[tab.states[:, q]]
        keys = (np.where(loc >= 0, loc, n_loc[None, :]) * stride[None, :]).sum(axis=1)
        if not np.array_equal(keys, tab.keys) or np.any(np.diff(keys) <= 0):
            raise _Failure(f"table {tab.robots}: keys do not match its states or are not sorted")
        t_start.append(pos)
        pos += len(keys)
        t_end.append(pos)
        t_keys.append(keys)
        t_value.append(tab.value.astype(np.int64))
    return _Lookup(
        off=np.concatenate([[0], np.cumsum(n_loc)[:-1]]).astype(np.int64), n_loc=n_loc, stride=stride,
        masks=np.concatenate([r.part.mask for r in robots]).astype(np.uint64),
        dil=np.concatenate(dil_rows) if dil_rows else np.zeros((0, jc.block_shape[0] * words), np.uint64),
        dil_off=dil_off, single=np.concatenate([r.part.value for r in robots]).astype(np.int64),
        table_of=table_of, t_start=np.asarray(t_start, dtype=np.int64), t_end=np.asarray(t_end, dtype=np.int64),
        t_keys=np.concatenate(t_keys) if t_keys else np.zeros(0, np.int64),
        t_value=np.concatenate(t_value) if t_value else np.zeros(0, np.int64))


def _check_joint_tables(jc: JointController, robots, pairs, lk: _Lookup, d, gamma: float) -> int:
    """Every joint table row (``_check_rows``); returns how many rows were checked."""
    marg = np.array([[max(np.asarray(a.part.eta[:2]) + np.asarray(b.part.eta[:2])) / 2.0 for b in robots]
                     for a in robots])
    pair_off = np.concatenate([[0], np.cumsum([len(p[0]) for p in pairs])[:-1]]).astype(np.int64)
    succ_off = np.concatenate([[0], np.cumsum([len(p[4]) for p in pairs])[:-1]]).astype(np.int64)
    pair_sp = np.concatenate([p[3][:-1] + succ_off[q] for q, p in enumerate(pairs)]
                             + [[sum(len(p[4]) for p in pairs)]]).astype(np.int64)
    pair_succ = np.concatenate([p[4] for p in pairs]).astype(np.int64)
    pair_hull = np.concatenate([p[5] for p in pairs])
    pair_ok = np.concatenate([p[1] for p in pairs])
    centers = np.concatenate([r.center for r in robots])
    checked = 0
    for tab in jc.tables:
        loc = np.full(tab.states.shape, -1, dtype=np.int64)
        pid = np.full(tab.states.shape, -1, dtype=np.int64)
        for q in tab.robots:
            loc[:, q] = robots[q].local_of[tab.states[:, q]]
            pid[:, q] = pair_off[q] + _pair_index(pairs, robots, q, loc[:, q], tab.input[:, q].astype(np.int64))
        bad, code = _check_rows(lk, loc, pid, tab.value.astype(np.int64), centers, pair_sp, pair_succ, pair_hull,
                                pair_ok, d, marg, float(gamma), bool(jc.intersample))
        if bad >= 0:
            state = {jc.ids[q]: int(tab.states[bad, q]) for q in tab.robots}
            raise _Failure(f"joint table {[jc.ids[q] for q in tab.robots]}, state {state} (value "
                           f"{int(tab.value[bad])}): {_ROW_REASONS[int(code)]}",
                           {"table": [jc.ids[q] for q in tab.robots], "cells": state, "value": int(tab.value[bad]),
                            "reason": int(code)})
        checked += len(tab.keys)
    return checked


def _check_starts(jc: JointController, lk: _Lookup, d, start) -> None:
    """Every group's start state resolves, and robots of different groups are decoupled at their starts."""
    n = len(jc.ids)
    for g in sorted(set(jc.groups.tolist())):
        members = [q for q in range(n) if jc.groups[q] == g]
        if _resolve(lk, np.where(np.isin(np.arange(n), members), start, -1)) < 0:
            raise _Failure(f"group {[jc.ids[q] for q in members]}: its start state has no entry in the controller")
        for a in members:
            for b in range(n):
                if jc.groups[b] != g and _coupled(lk, a, start[a], b, start[b]):
                    raise _Failure(f"robots {jc.ids[a]} and {jc.ids[b]} are in different groups but their "
                                   f"futures come within d_ij = {d[a, b]:.3f} m")
