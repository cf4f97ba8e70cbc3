"""The joint reach game of every group of coupled robots (paper section III-D): which groups there are, the
move orders the search tries (``priority_orders``), and the tables of the closed loop (``solve_groups``).

In a *priority* order the leading robot progresses first and the others try waiting first; which robot leads
is settled by small pair games; the *concurrent* order tries progress first for everyone.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import SymexpFailure
from .decoupling import components_of, coupled_pairs
from .distance import centre_distance_hat
from .joint_reach import closed_loop, search, table_slot, value_of
from .team_arrays import TeamArrays


def decoupled_groups(plans, arrays: TeamArrays) -> list[list[int]]:
    """Groups of robots (columns) whose futures from their current cells come within d_ij (requirement:
    robots in different groups never do, whatever allowed moves they make)."""
    loc = np.array([p.start_local for p in plans], dtype=np.int64)
    comp = np.empty(len(plans), dtype=np.int64)
    count = components_of(loc, arrays.off, arrays.dil, arrays.dil_off, arrays.masks, comp)
    return [[r for r in range(len(plans)) if comp[r] == c] for c in range(count)]


@dataclass
class JointTableData:
    """One group's joint table: ``local``/``moves`` are ``(m, n_robots)`` (-1 for robots not in the group)."""

    robots: tuple
    keys: np.ndarray
    local: np.ndarray
    value: np.ndarray
    moves: np.ndarray


def priority_orders(plans, group, arrays: TeamArrays, gamma: float, intersample: bool,
                    pair_budget: int = 160_000) -> tuple[list[np.ndarray], dict]:
    """The move orders the joint search tries, as ``prio`` arrays (smaller first; all equal: concurrent).

    In a priority order the robot of highest priority among those of a joint state progresses first and the
    others try waiting first, which finds strategies with small closed loops (one robot passes while the
    others hover, then they are decoupled). Which robot should pass first is asked of every coupled pair: a
    small priority game each way (budget ``pair_budget / 8``, then ``pair_budget`` if neither way was won),
    and the way that is won with fewer explored states wins the pair. The
    orders are then: robots ranked by pairs won (ties: head to head, robots that cannot wait in place first,
    team order); the concurrent order, where every robot tries progress first; every other permutation
    (groups of up to four robots), or every other lead.
    """
    def order_of(seq):
        prio = np.zeros(len(plans), dtype=np.int64)
        for rank, r in enumerate(seq):
            prio[r] = rank
        return prio

    beats: dict = {}
    report = {}
    spent = 0
    if len(group) > 2:
        for a, b in itertools.combinations(group, 2):
            loc = {a: plans[a].start_local, b: plans[b].start_local}
            if not coupled_pairs(a, loc[a], b, loc[b], arrays.off, arrays.dil, arrays.dil_off, arrays.masks):
                continue
            depth = int(plans[a].phi[loc[a]] + plans[b].phi[loc[b]]) + len(plans) + 8
            cost = {a: math.inf, b: math.inf}
            budget = max(1000, pair_budget // 8)
            while budget <= pair_budget and cost[a] == cost[b] == math.inf:
                for first, second in ((a, b), (b, a)):
                    prio = np.full(len(plans), len(plans), dtype=np.int64)
                    prio[first], prio[second] = 0, 1
                    # the second way only has to beat the first one's count
                    allowed = budget if cost[second] == math.inf else int(cost[second])
                    won, _, _, _, states, _ = search(arrays, arrays.key(loc), depth, prio, gamma, intersample,
                                                      allowed)
                    spent += states
                    cost[first] = states if won else math.inf
                budget *= 8
            if cost[a] != cost[b]:
                beats[(a, b) if cost[a] < cost[b] else (b, a)] = True
            report[f"{plans[a].id}-{plans[b].id}"] = {plans[a].id: cost[a], plans[b].id: cost[b]}
    wins = {r: sum(1 for (x, _) in beats if x == r) for r in group}

    def rank_key(r):
        return (-wins[r], plans[r].goal_kind != "park", r)

    ranked = sorted(group, key=rank_key)
    for _ in range(len(ranked)):  # head to head among equal wins
        for x in range(len(ranked) - 1):
            a, b = ranked[x], ranked[x + 1]
            if wins[a] == wins[b] and (b, a) in beats:
                ranked[x], ranked[x + 1] = b, a
    candidates = [ranked, None]
    if len(group) <= 4:
        candidates += [list(p) for p in itertools.permutations(ranked)]
    else:
        candidates += [[r] + [x for x in ranked if x != r] for r in ranked]
    orders, seen = [], set()
    for seq in candidates:
        prio = np.zeros(len(plans), dtype=np.int64) if seq is None else order_of(seq)
        key = tuple(prio.tolist())
        if key not in seen:
            seen.add(key)
            orders.append(prio)
    return orders, {"pair_costs": report, "ranked": [plans[r].id for r in ranked], "explored_states": spent}


def solve_groups(plans, groups, arrays: TeamArrays, gamma: float, intersample: bool = True,
                 max_states: int = 1_000_000, strategy: str = "auto") -> tuple[list[JointTableData], dict]:
    """The joint reach game of every group of two or more robots, from the robots' current cells.

    ``strategy``: ``auto`` tries the move orders of ``priority_orders`` in turn, each with half of what is
    left of ``max_states`` explored joint states; ``priority`` and ``concurrent`` use only that order.
    Raises ``SymexpFailure`` when a group has no joint strategy under any of them within the budget."""
    group_stats, out, total = [], [], 0
    for g in groups:
        if len(g) < 2:
            continue
        loc = {r: plans[r].start_local for r in g}
        _check_start_separation(plans, g, arrays)
        key = arrays.key(loc)
        depth = int(sum(int(plans[r].phi[loc[r]]) for r in g)) + len(plans) + 8
        t0 = time.perf_counter()
        orders, tournament = priority_orders(plans, g, arrays, gamma, intersample)
        if strategy == "priority":
            orders = orders[:1]
        elif strategy == "concurrent":
            orders = orders[1:2]
        tried, spent, result = _try_orders(plans, g, arrays, key, depth, orders, gamma, intersample, max_states)
        total += spent + tournament["explored_states"]
        if result is None:
            raise SymexpFailure(
                f"no joint strategy for {[plans[r].id for r in g]} from their current cells: every joint strategy "
                f"restricted to the per-robot controllers can violate a distance d_ij, or the search ran out of "
                f"its budget of {max_states} joint states "
                f"({'; '.join(t['order'] + ': ' + t['result'] for t in tried)})")
        tab, mv, n_states = result
        slots, ok = closed_loop(arrays, key, tab, mv, n_states)
        if not ok:
            raise RuntimeError("internal error: the chosen joint strategy reaches an unsolved joint state")
        out += _tables(arrays, tab, mv, slots)
        group_stats.append({"robots": [plans[r].id for r in g],
                            "explored_states": int(spent + tournament["explored_states"]),
                            "value": int(value_of(tab[table_slot(tab, key, len(tab) - 1), 1])),
                            "stored_states": int(len(slots)), "order": tried[-1]["order"], "attempts": tried,
                            "tournament": tournament,
                            "search_s": round(time.perf_counter() - t0, 4)})
    stats = {"groups": group_stats, "explored_states": int(total),
             "stored_states": int(sum(len(t.keys) for t in out))}
    return out, stats


def _check_start_separation(plans, group, arrays: TeamArrays) -> None:
    """The joint game starts from cells whose ``dist_hat`` is non-negative for every pair (Lemma 3.8)."""
    for x, a in enumerate(group):
        for b in group[x + 1:]:
            ca, cb = plans[a].centers[plans[a].start_local], plans[b].centers[plans[b].start_local]
            if centre_distance_hat(ca, cb, arrays.d[a, b], arrays.marg[a, b]) < 0:
                raise SymexpFailure(
                    f"robots {plans[a].id} and {plans[b].id} start too close for the sound margin: their cell "
                    f"centres are {float(np.max(np.abs(ca - cb))):.3f} m apart, the joint game needs "
                    f"d_ij + (eta_i + eta_j)/2 = {arrays.d[a, b] + arrays.marg[a, b]:.3f} m")


def _try_orders(plans, group, arrays: TeamArrays, key: int, depth: int, orders, gamma: float, intersample: bool,
                max_states: int):
    """The move orders in turn, each with half of what is left of the budget (a lost order leaves its rest).
    Returns ``(tried, spent, result)``: a report per order, the states explored, and ``(tab, mv, states)`` of
    the order that won (None if none did)."""
    tried, spent = [], 0
    for q, prio in enumerate(orders):
        allowed = (max_states - spent) if q == len(orders) - 1 else (max_states - spent) // 2
        if allowed < 1000:
            break
        won, over, tab, mv, n_states, counters = search(arrays, key, depth, prio, gamma, intersample, allowed)
        spent += n_states
        label = ("concurrent" if not prio.any() else
                 "priority " + ">".join(plans[r].id for r in sorted(group, key=lambda r: prio[r])))
        tried.append({"order": label, "explored_states": n_states,
                      "result": "won" if won else ("budget" if over else "lost"),
                      "moves_tried": int(counters[0]), "moves_safe": int(counters[1]),
                      "lookups": int(counters[2]), "lost_states": int(counters[3])})
        if won:
            return tried, spent, (tab, mv, n_states)
    return tried, spent, None


def _tables(arrays: TeamArrays, tab, mv, slots) -> list[JointTableData]:
    """The closed loop's states split by which robots they hold (one table per set), sorted by key."""
    n = len(arrays.n_loc)
    k = tab[slots, 0]
    val = value_of(tab[slots, 1])
    digits = (k[:, None] // arrays.stride[None, :]) % (arrays.n_loc[None, :] + 1)
    present = digits != arrays.n_loc[None, :]
    local = np.where(present, digits, -1)
    moves = np.where(present, mv[slots] - arrays.moff[None, :], -1).astype(np.int64)
    pattern = present @ (1 << np.arange(n))
    out = []
    for pat in np.unique(pattern):
        rows = np.nonzero(pattern == pat)[0]
        order = rows[np.argsort(k[rows])]
        robots = tuple(int(r) for r in range(n) if (int(pat) >> r) & 1)
        out.append(JointTableData(robots=robots, keys=k[order], local=local[order],
                                  value=val[order].astype(np.int32), moves=moves[order]))
    return out
