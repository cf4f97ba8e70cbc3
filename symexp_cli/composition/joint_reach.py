"""The joint search: the reach game of a group of coupled robots, built on the fly (paper section III-D,
the controller C_B of Theorem 3.13 restricted by the corrected safety controller C_S).

From the current joint cell, a depth-first AND-OR search over joint cells keyed by int64 (``_joint_search``)
tries the joint moves of the per-robot allowed moves (``composition.controlled_robot``) that satisfy the corrected safety
condition for every pair of the group and the hull separation between samples (``composition.distance``). The joint
graph is acyclic: every joint move makes at least one robot progress and none regress, so the sum of the
robots' potentials strictly decreases, and the backward fixed point of the reach game is one post-order pass
(a state's value is final when its successors' are). Joint cells whose robots' masks split into mutually
separated components (``composition.decoupling``) are leaves: their value is the max of the components' values, each
component solved on its own (recursively; a single robot by its own game), so the search stops exploring the
product as soon as the robots can no longer interact. The joint target is every robot in its goal set with
all masks mutually separated (then holding and parking are safe forever).

The search takes the first joint move that wins, so the order in which it tries moves decides how large the
closed loop (and the search) gets: in a *priority* order (``prio``) the leading robot progresses first and
the others try waiting first; with every ``prio`` equal, every robot tries progress first (*concurrent*).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .controlled_robot import KIND_PROGRESS, push_unseen
from .decoupling import components_of
from .distance import pair_step_safe
from .team_arrays import TeamArrays

# The memo of the joint search is an open-addressing table ``tab`` of int64 pairs (key, meta), so a lookup
# touches one cache line: meta = status | kind << 8 | (value + 1) << 16; kind 0 searched, 1 split into
# components. An empty slot has key -1.
OPEN, WON, LOST = 1, 2, 3
SEARCHED, SPLIT = 0, 1
# phases of a searched frame: choose the next safe joint move, descend into its successors, finished (lost)
CHOOSE, DESCEND, EXHAUSTED = 0, 2, 3


@nb.njit(cache=True)
def table_slot(tab, key, hmask):
    """Slot of ``key`` in the table, or the empty slot where it would go."""
    x = np.uint64(key)
    x ^= x >> np.uint64(33)
    x *= np.uint64(0xFF51AFD7ED558CCD)
    x ^= x >> np.uint64(33)
    i = np.int64(x & np.uint64(hmask))
    while tab[i, 0] != -1 and tab[i, 0] != key:
        i = (i + 1) & hmask
    return i


@nb.njit(cache=True)
def _meta(status, kind, value):
    return status | (kind << 8) | ((value + 1) << 16)


@nb.njit(cache=True)
def status_of(meta):
    return meta & 255


@nb.njit(cache=True)
def kind_of(meta):
    return (meta >> 8) & 255


@nb.njit(cache=True)
def value_of(meta):
    return (meta >> 16) - 1


class Frames(NamedTuple):
    """The explicit stack of the post-order search: frame ``f`` (depth ``f``) visits one joint state."""

    slot: np.ndarray
    """int64 ``(D,)``: the state's slot in the table."""
    kind: np.ndarray
    """int8 ``(D,)``: ``SEARCHED`` (try joint moves) or ``SPLIT`` (solve its components)."""
    loc: np.ndarray
    """int64 ``(D, n)``: local cell of each robot of the state, -1 for robots not in it."""
    rank: np.ndarray
    """int64 ``(D, n)``: rank of each robot's current move (the joint-move odometer, last robot fastest)."""
    n_moves: np.ndarray
    """int64 ``(D, n)``: how many moves each robot has at its cell."""
    succ_idx: np.ndarray
    """int64 ``(D, n)``: each robot's current successor of its move (the successor odometer)."""
    phase: np.ndarray
    """int8 ``(D,)``: ``CHOOSE``, ``DESCEND`` or ``EXHAUSTED``."""
    worst: np.ndarray
    """int64 ``(D,)``: largest value among the successors (components) resolved so far."""
    comp: np.ndarray
    """int64 ``(D, n)``: coupling component of each robot (-1 absent)."""
    n_comp: np.ndarray
    """int64 ``(D,)``: number of components."""
    next_comp: np.ndarray
    """int64 ``(D,)``: the component to resolve next (split frames)."""
    absent_key: np.ndarray
    """int64 ``(D,)``: the key digits of the robots not in the state."""
    wait_first: np.ndarray
    """bool ``(D, n)``: the robot tries its wait moves before its progress moves (it yields)."""
    scan: np.ndarray
    """bool ``(D,)``: a move of the state has failed, so scan a move's successors for a known loser first."""


def _frames(depth: int, n: int) -> Frames:
    return Frames(slot=np.zeros(depth, np.int64), kind=np.zeros(depth, np.int8),
                  loc=np.full((depth, n), -1, np.int64), rank=np.zeros((depth, n), np.int64),
                  n_moves=np.zeros((depth, n), np.int64), succ_idx=np.zeros((depth, n), np.int64),
                  phase=np.zeros(depth, np.int8), worst=np.zeros(depth, np.int64),
                  comp=np.zeros((depth, n), np.int64), n_comp=np.zeros(depth, np.int64),
                  next_comp=np.zeros(depth, np.int64), absent_key=np.zeros(depth, np.int64),
                  wait_first=np.zeros((depth, n), np.bool_), scan=np.zeros(depth, np.bool_))


@nb.njit(cache=True)
def _move(ta, g, rank, wait_first):
    """Move of rank ``rank`` at global cell g: progress moves first, or wait moves first (a robot that yields)."""
    if wait_first:
        if rank < ta.c_nw[g]:
            return ta.c_mvs[g] + ta.c_np[g] + rank
        if rank < ta.c_nw[g] + ta.c_np[g]:
            return ta.c_mvs[g] + rank - ta.c_nw[g]
    return ta.c_mvs[g] + rank


@nb.njit(cache=True)
def _robot_move(ta, fr, f, r):
    """The current move of robot r in frame f (global move index)."""
    return _move(ta, ta.off[r] + fr.loc[f, r], fr.rank[f, r], fr.wait_first[f, r])


@nb.njit(cache=True)
def _init_frame(ta, fr, f, key, slot, prio):
    """Start the post-order visit of joint state ``key``: decode it, split it or set up its joint moves."""
    n = ta.n_loc.shape[0]
    fr.slot[f] = slot
    absent = 0
    all_goal = True
    for r in range(n):
        digit = (key // ta.stride[r]) % (ta.n_loc[r] + 1)
        if digit == ta.n_loc[r]:
            fr.loc[f, r] = -1
            absent += ta.n_loc[r] * ta.stride[r]
        else:
            fr.loc[f, r] = digit
            if ta.c_phi[ta.off[r] + digit] != 0:
                all_goal = False
    fr.absent_key[f] = absent
    fr.worst[f] = 0
    fr.scan[f] = False
    ncomp = components_of(fr.loc[f], ta.off, ta.dil, ta.dil_off, ta.masks, fr.comp[f])
    fr.n_comp[f] = ncomp
    fr.next_comp[f] = 0
    if ncomp > 1:
        fr.kind[f] = SPLIT
        return
    fr.kind[f] = SEARCHED
    fr.phase[f] = EXHAUSTED if all_goal else CHOOSE
    # priority: the present robot of smallest prio progresses first, the others try waiting first
    # (all progress first when every prio is equal: the concurrent order)
    lead = -1
    for r in range(n):
        if fr.loc[f, r] >= 0 and (lead < 0 or prio[r] < prio[lead]):
            lead = r
    for r in range(n):
        fr.wait_first[f, r] = fr.loc[f, r] >= 0 and prio[r] > prio[lead]
        fr.rank[f, r] = 0
        fr.succ_idx[f, r] = 0
        if fr.loc[f, r] >= 0:
            g = ta.off[r] + fr.loc[f, r]
            fr.n_moves[f, r] = ta.c_mve[g] - ta.c_mvs[g]
            if fr.n_moves[f, r] == 0:
                fr.phase[f] = EXHAUSTED


@nb.njit(cache=True)
def _check_joint_move(ta, fr, f, gamma, hull_check):
    """-1 if the joint move of frame f is allowed, else the robot after which the odometer may skip."""
    n = fr.loc.shape[1]
    progress = False
    last = -1
    for b in range(n):
        if fr.loc[f, b] < 0:
            continue
        last = b
        gb = ta.off[b] + fr.loc[f, b]
        mb = _robot_move(ta, fr, f, b)
        if ta.m_kind[mb] == KIND_PROGRESS:
            progress = True
        for a in range(b):
            if fr.loc[f, a] < 0:
                continue
            ga = ta.off[a] + fr.loc[f, a]
            ma = _robot_move(ta, fr, f, a)
            if not pair_step_safe(ta.c_cen[ga], ta.c_cen[gb], ta.m_cr[ma], ta.m_cr[mb], ta.m_hull[ma],
                                  ta.m_hull[mb], ta.d[a, b], ta.marg[a, b], gamma, hull_check):
                return b
    if not progress:
        return last
    return -1


@nb.njit(cache=True)
def _next_joint_move(fr, f, skip):
    """Advance the joint-move odometer of frame f (last robot fastest); robots after ``skip`` are exhausted.
    False when every joint move has been tried."""
    n = fr.loc.shape[1]
    for r in range(skip + 1, n):
        if fr.loc[f, r] >= 0:
            fr.rank[f, r] = fr.n_moves[f, r] - 1
    for r in range(n - 1, -1, -1):
        if fr.loc[f, r] < 0:
            continue
        fr.rank[f, r] += 1
        if fr.rank[f, r] < fr.n_moves[f, r]:
            return True
        fr.rank[f, r] = 0
    return False


@nb.njit(cache=True)
def _successor_key(ta, fr, f):
    """Key of the current joint successor of frame f's current joint move."""
    key = fr.absent_key[f]
    for r in range(fr.loc.shape[1]):
        if fr.loc[f, r] < 0:
            continue
        m = _robot_move(ta, fr, f, r)
        key += ta.m_succ[ta.m_sp0[m] + fr.succ_idx[f, r]] * ta.stride[r]
    return key


@nb.njit(cache=True)
def _next_successor(ta, fr, f):
    """Advance the successor odometer of frame f; False after the last joint successor."""
    for r in range(fr.loc.shape[1] - 1, -1, -1):
        if fr.loc[f, r] < 0:
            continue
        m = _robot_move(ta, fr, f, r)
        fr.succ_idx[f, r] += 1
        if fr.succ_idx[f, r] < ta.m_sp1[m] - ta.m_sp0[m]:
            return True
        fr.succ_idx[f, r] = 0
    return False


@nb.njit(cache=True)
def _open(tab, sl, key):
    tab[sl, 0] = key
    tab[sl, 1] = _meta(OPEN, SEARCHED, -1)


@nb.njit(cache=True)
def _split_step(ta, fr, f, tab, hmask):
    """Resolve the components of split frame f in turn. Returns ``(done, key, slot)``: done ``WON``/``LOST``
    when finished, else 0 with the key and empty slot of a component state to visit first."""
    n = ta.n_loc.shape[0]
    while fr.next_comp[f] < fr.n_comp[f]:
        ci = fr.next_comp[f]
        members = 0
        only = -1
        subkey = 0
        for r in range(n):
            if fr.loc[f, r] >= 0 and fr.comp[f, r] == ci:
                members += 1
                only = r
                subkey += fr.loc[f, r] * ta.stride[r]
            else:
                subkey += ta.n_loc[r] * ta.stride[r]
        if members == 1:
            v = ta.c_single[ta.off[only] + fr.loc[f, only]]
            if v < 0:
                return LOST, 0, 0
            fr.worst[f] = max(fr.worst[f], v)
            fr.next_comp[f] += 1
            continue
        sl = table_slot(tab, subkey, hmask)
        if tab[sl, 0] == -1:
            return 0, subkey, sl
        if status_of(tab[sl, 1]) != WON:
            return LOST, 0, 0
        fr.worst[f] = max(fr.worst[f], value_of(tab[sl, 1]))
        fr.next_comp[f] += 1
    return WON, 0, 0


@nb.njit(cache=True)
def _scan_successors(ta, fr, f, tab, hmask, counters):
    """Look up every joint successor of the current joint move without descending: ``LOST`` if one is known
    lost, ``WON`` (with ``worst`` set) if all are known won, else 0."""
    lost = False
    known = True
    most = 0
    while True:
        counters[2] += 1
        sl = table_slot(tab, _successor_key(ta, fr, f), hmask)
        if tab[sl, 0] == -1:
            known = False
        elif status_of(tab[sl, 1]) != WON:
            lost = True
            break
        elif value_of(tab[sl, 1]) > most:
            most = value_of(tab[sl, 1])
        if not _next_successor(ta, fr, f):
            break
    for r in range(fr.loc.shape[1]):
        fr.succ_idx[f, r] = 0
    if lost:
        return LOST
    if known:
        fr.worst[f] = most
        return WON
    return 0


@nb.njit(cache=True)
def _search_step(ta, fr, f, tab, hmask, gamma, hull_check, counters):
    """Advance searched frame f. Returns ``(done, key, slot)`` like ``_split_step``."""
    n = ta.n_loc.shape[0]
    while True:
        phase = fr.phase[f]
        if phase == EXHAUSTED:
            return LOST, 0, 0
        if phase == CHOOSE:
            counters[0] += 1
            skip = _check_joint_move(ta, fr, f, gamma, hull_check)
            if skip >= 0:
                if not _next_joint_move(fr, f, skip):
                    fr.phase[f] = EXHAUSTED
                continue
            counters[1] += 1
            for r in range(n):
                fr.succ_idx[f, r] = 0
            fr.worst[f] = 0
            if fr.scan[f]:
                found = _scan_successors(ta, fr, f, tab, hmask, counters)
                if found == LOST:
                    if not _next_joint_move(fr, f, n - 1):
                        fr.phase[f] = EXHAUSTED
                    continue
                if found == WON:
                    return WON, 0, 0
            fr.phase[f] = DESCEND
            continue
        # DESCEND: the successors of the current joint move, in order
        while True:
            counters[2] += 1
            k = _successor_key(ta, fr, f)
            sl = table_slot(tab, k, hmask)
            if tab[sl, 0] == -1:
                return 0, k, sl
            if status_of(tab[sl, 1]) != WON:
                break
            if value_of(tab[sl, 1]) > fr.worst[f]:
                fr.worst[f] = value_of(tab[sl, 1])
            if not _next_successor(ta, fr, f):
                return WON, 0, 0
        # a successor is lost: the next joint move, scanning its successors first from now on
        fr.scan[f] = True
        fr.phase[f] = CHOOSE
        if not _next_joint_move(fr, f, n - 1):
            fr.phase[f] = EXHAUSTED


@nb.njit(cache=True)
def _finish(ta, fr, f, tab, mv, done, counters):
    """Record the result of frame f's state: its value and chosen moves if won."""
    slot = fr.slot[f]
    if fr.kind[f] == SPLIT:
        tab[slot, 1] = _meta(done, SPLIT, fr.worst[f] if done == WON else -1)
    elif done == WON:
        tab[slot, 1] = _meta(WON, SEARCHED, fr.worst[f] + 1)
        for r in range(ta.n_loc.shape[0]):
            mv[slot, r] = _robot_move(ta, fr, f, r) if fr.loc[f, r] >= 0 else -1
    else:
        tab[slot, 1] = _meta(LOST, SEARCHED, -1)
        counters[3] += 1


@nb.njit(cache=True)
def _joint_search(ta, start_key, gamma, hull_check, prio, tab, mv, fr, max_states, counters):
    """Depth-first AND-OR search of the joint reach game from ``start_key`` (see the module docstring).

    A joint state is an int64 key: digit ``r`` (radix ``n_loc[r] + 1``) is robot r's local cell, or
    ``n_loc[r]`` when robot r is not in the state's group. Results go to ``tab`` (won/lost, the value: worst-
    case steps to the joint target, the kind: searched or split) and ``mv`` (the chosen move of every robot
    of the group). The joint graph is acyclic, so a state's value is final when its post-order visit ends.
    Before descending into a joint move, its successors are scanned for a known loser, once a move of the
    state has failed (a state whose first move wins is not scanned twice). ``fr`` is the stack; its depth is
    the limit. Returns ``(0, states)``, ``(1, states)`` when ``max_states`` was hit, or ``(2, states)`` if the
    search went deeper than the stack (it cannot: the potential bounds every path; a guard, not a result).
    ``counters`` (int64, 4) accumulates joint moves tried, moves that passed the safety condition, successor
    lookups and states that lost.
    """
    hmask = tab.shape[0] - 1
    max_depth = fr.slot.shape[0]
    s0 = table_slot(tab, start_key, hmask)
    if tab[s0, 0] != -1:
        return 0, 0
    _open(tab, s0, start_key)
    n_states = 1
    _init_frame(ta, fr, 0, start_key, s0, prio)
    depth = 1
    while depth > 0:
        f = depth - 1
        if fr.kind[f] == SPLIT:
            done, key, sl = _split_step(ta, fr, f, tab, hmask)
        else:
            done, key, sl = _search_step(ta, fr, f, tab, hmask, gamma, hull_check, counters)
        if done == 0:  # visit the state ``key`` first
            if n_states >= max_states:
                return 1, n_states
            if depth >= max_depth:
                return 2, n_states
            _open(tab, sl, key)
            n_states += 1
            _init_frame(ta, fr, depth, key, sl, prio)
            depth += 1
            continue
        _finish(ta, fr, f, tab, mv, done, counters)
        depth -= 1
    return 0, n_states


@nb.njit(cache=True)
def _enqueue(tab, t, seen, queue, tail):
    """Queue the state of slot ``t`` once; returns the new tail, or -1 if the state is missing or not won."""
    if tab[t, 0] == -1 or status_of(tab[t, 1]) != WON:
        return -1
    return push_unseen(seen, queue, tail, t)


@nb.njit(cache=True)
def _closed_loop(ta, start_key, tab, mv, n_states):
    """Slots of the searched states visited from ``start_key`` under the chosen moves, through split states
    into their components. Returns ``(slots, ok)``; ok is False if a state is missing or lost."""
    n = ta.n_loc.shape[0]
    hmask = tab.shape[0] - 1
    seen = np.zeros(tab.shape[0], dtype=np.bool_)
    queue = np.empty(n_states + 1, dtype=np.int64)
    out = np.empty(n_states + 1, dtype=np.int64)
    nout = 0
    loc = np.empty(n, np.int64)
    comp = np.empty(n, np.int64)
    cnt = np.zeros(n, np.int64)
    sidx = np.zeros(n, np.int64)
    s0 = table_slot(tab, start_key, hmask)
    if tab[s0, 0] == -1 or status_of(tab[s0, 1]) != WON:
        return out[:0], False
    head = 0
    tail = 1
    queue[0] = s0
    seen[s0] = True
    while head < tail:
        sl = queue[head]
        head += 1
        key = tab[sl, 0]
        absent = 0
        for r in range(n):
            digit = (key // ta.stride[r]) % (ta.n_loc[r] + 1)
            if digit == ta.n_loc[r]:
                loc[r] = -1
                absent += ta.n_loc[r] * ta.stride[r]
            else:
                loc[r] = digit
        if kind_of(tab[sl, 1]) == SPLIT:
            ncomp = components_of(loc, ta.off, ta.dil, ta.dil_off, ta.masks, comp)
            for ci in range(ncomp):
                members = 0
                subkey = 0
                for r in range(n):
                    if loc[r] >= 0 and comp[r] == ci:
                        members += 1
                        subkey += loc[r] * ta.stride[r]
                    else:
                        subkey += ta.n_loc[r] * ta.stride[r]
                if members < 2:
                    continue
                tail = _enqueue(tab, table_slot(tab, subkey, hmask), seen, queue, tail)
                if tail < 0:
                    return out[:nout], False
            continue
        out[nout] = sl
        nout += 1
        for r in range(n):
            sidx[r] = 0
            if loc[r] >= 0:
                m = mv[sl, r]
                cnt[r] = ta.m_sp1[m] - ta.m_sp0[m]
        while True:
            k = absent
            for r in range(n):
                if loc[r] >= 0:
                    m = mv[sl, r]
                    k += ta.m_succ[ta.m_sp0[m] + sidx[r]] * ta.stride[r]
            tail = _enqueue(tab, table_slot(tab, k, hmask), seen, queue, tail)
            if tail < 0:
                return out[:nout], False
            r = n - 1
            while r >= 0:
                if loc[r] >= 0:
                    sidx[r] += 1
                    if sidx[r] < cnt[r]:
                        break
                    sidx[r] = 0
                r -= 1
            if r < 0:
                break
    return out[:nout], True


def search(arrays: TeamArrays, key: int, depth: int, prio, gamma: float, intersample: bool, budget: int):
    """One run of ``_joint_search`` from ``key`` with a fresh table sized for ``budget`` (load <= 0.6, so a
    small search stays in cache). Returns ``(won, over_budget, tab, mv, states, counters)``."""
    n = len(arrays.n_loc)
    cap = 1 << max(12, int(math.ceil(math.log2(budget / 0.6 + 16))))
    tab = np.full((cap, 2), -1, dtype=np.int64)
    mv = np.full((cap, n), -1, dtype=np.int32)
    counters = np.zeros(4, dtype=np.int64)
    code, states = _joint_search(arrays, key, float(gamma), bool(intersample), np.asarray(prio, dtype=np.int64),
                                 tab, mv, _frames(int(depth), n), int(budget), counters)
    if code == 2:
        raise RuntimeError("internal error: the joint search went deeper than the potential allows")
    slot = table_slot(tab, key, cap - 1)
    won = code == 0 and status_of(tab[slot, 1]) == WON
    return won, code == 1, tab, mv, int(states), counters


def closed_loop(arrays: TeamArrays, key: int, tab, mv, n_states: int):
    """``(slots, ok)`` of ``_closed_loop``: the table slots of the strategy's closed loop from ``key``."""
    return _closed_loop(arrays, key, tab, mv, n_states)
