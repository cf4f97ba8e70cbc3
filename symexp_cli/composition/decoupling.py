"""Future masks and decoupling (paper section III-D: robots that can never interact need no joint game).

A robot's *future mask* at a universe cell is the set of blocks (a raster of position cells) it can sweep
from that cell on, hulls between samples included: a fixed point over its allowed moves. Two robots whose
masks at their current cells are at least ``d_ij`` apart (exact box-to-box infinity-norm distance of unions
of closed cells) are decoupled: whatever allowed moves they make, they never come within ``d_ij``. The
components of the coupling graph (``formats.coupled_groups``) are the groups that play a joint game.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..formats.coupled_groups import component_labels, components
from .controlled_robot import RobotPlan
from .distance import EPS, position_eta

_MAX_MASK_WORDS = 192
_component_labels = nb.njit(cache=True)(component_labels)


@dataclass(frozen=True)
class BlockGrid:
    """The raster of the future masks: blocks ``[lower + b * size, lower + (b + 1) * size)`` per axis.

    A mask is ``shape[0]`` rows (x blocks) of ``words`` uint64 words each; bit ``by`` of row ``bx`` is block
    ``(bx, by)``. Where every robot's position cells are blocks (same eta, aligned grids: the default) a mask
    is an exact union of cells and the coupling test below is the exact box-to-box distance; otherwise hulls
    are rasterized outward (conservative).
    """

    lower: np.ndarray
    size: np.ndarray
    shape: tuple[int, int]

    @property
    def words(self) -> int:
        return (self.shape[1] + 63) // 64

    @property
    def mask_words(self) -> int:
        return self.shape[0] * self.words

    def radius(self, d: float) -> tuple[int, int]:
        """Blocks ``(rx, ry)``: two closed blocks ``delta`` apart are closer than ``d`` iff
        ``|delta_x| <= rx and |delta_y| <= ry`` (their gap is ``(|delta| - 1) * size``); rounded up."""
        return tuple(int(math.ceil(d / float(s) + EPS)) for s in self.size)

    def to_npz(self) -> dict:
        return {"block_lower": np.asarray(self.lower, float), "block_size": np.asarray(self.size, float),
                "block_shape": np.asarray(self.shape, np.int64)}


def block_grid_for(plans) -> BlockGrid:
    """A block raster covering every hull of every robot's moves; blocks are the robots' cells when they share
    a position eta, doubled until a mask fits in ``_MAX_MASK_WORDS`` words."""
    etas = np.array([position_eta(p.grid.eta) for p in plans])
    size = etas.min(axis=0)
    lo = np.min([p.m_hull[:, [0, 2]].min(axis=0) for p in plans], axis=0)
    hi = np.max([p.m_hull[:, [1, 3]].max(axis=0) for p in plans], axis=0)
    while True:
        lower = np.floor(lo / size + EPS) * size
        shape = tuple(int(v) for v in np.ceil((hi - lower) / size - EPS))
        grid = BlockGrid(lower=lower, size=size.copy(), shape=(max(shape[0], 1), max(shape[1], 1)))
        if grid.mask_words <= _MAX_MASK_WORDS:
            return grid
        size = size * 2.0


def hull_blocks(plan: RobotPlan, blocks: BlockGrid) -> np.ndarray:
    """Block index ranges ``(bx0, bx1, by0, by1)`` (inclusive) covering each move's hull box."""
    eta = position_eta(plan.grid.eta)
    offset = (plan.grid.lower[:2] - blocks.lower) / blocks.size
    exact = (np.all(np.abs(eta - blocks.size) <= 1e-12 * blocks.size)
             and np.all(np.abs(offset - np.round(offset)) < 1e-6))
    if exact:
        off = np.round(offset).astype(np.int64)
        out = plan.m_hull_ij.copy()
        out[:, 0:2] += off[0]
        out[:, 2:4] += off[1]
        return out
    h = plan.m_hull
    bx0 = np.floor((h[:, 0] - blocks.lower[0]) / blocks.size[0]).astype(np.int64)
    bx1 = np.ceil((h[:, 1] - blocks.lower[0]) / blocks.size[0]).astype(np.int64) - 1
    by0 = np.floor((h[:, 2] - blocks.lower[1]) / blocks.size[1]).astype(np.int64)
    by1 = np.ceil((h[:, 3] - blocks.lower[1]) / blocks.size[1]).astype(np.int64) - 1
    out = np.stack([bx0, np.maximum(bx1, bx0), by0, np.maximum(by1, by0)], axis=1)
    out[:, 0:2] = np.clip(out[:, 0:2], 0, blocks.shape[0] - 1)
    out[:, 2:4] = np.clip(out[:, 2:4], 0, blocks.shape[1] - 1)
    return out


@nb.njit(cache=True)
def _fill_rect(mask, bx0, bx1, by0, by1, words):
    for bx in range(bx0, bx1 + 1):
        for by in range(by0, by1 + 1):
            mask[bx * words + (by >> 6)] |= np.uint64(1) << np.uint64(by & 63)


@nb.njit(cache=True)
def _future_masks(order, phi, mv_ptr, m_sp, m_succ, mblocks, nwords, words):
    """Fixed point ``mask[l] = hulls of l's moves | masks of their successors``, level by level of the
    potential: progress successors lie on lower, finished levels; wait and hold moves stay on the level,
    so each level is swept until it settles."""
    n = order.shape[0]
    masks = np.zeros((n, nwords), dtype=np.uint64)
    for l in range(n):
        for m in range(mv_ptr[l], mv_ptr[l + 1]):
            _fill_rect(masks[l], mblocks[m, 0], mblocks[m, 1], mblocks[m, 2], mblocks[m, 3], words)
    sweeps = 0
    start = 0
    while start < n:
        stop = start
        while stop < n and phi[order[stop]] == phi[order[start]]:
            stop += 1
        level = phi[order[start]]
        first = True
        changed = True
        while changed:
            changed = False
            sweeps += 1
            for q in range(start, stop):
                l = order[q]
                row = masks[l]
                for m in range(mv_ptr[l], mv_ptr[l + 1]):
                    for t in range(m_sp[m], m_sp[m + 1]):
                        s = m_succ[t]
                        # lower levels are final: they only need merging on the first sweep
                        if s == l or (not first and phi[s] != level):
                            continue
                        other = masks[s]
                        for w in range(nwords):
                            v = row[w] | other[w]
                            if v != row[w]:
                                row[w] = v
                                changed = True
            first = False
        start = stop
    return masks, sweeps


def future_masks(plan: RobotPlan, blocks: BlockGrid) -> np.ndarray:
    """For every universe cell, the blocks the robot can sweep from it on (``(n, mask_words)`` uint64)."""
    order = np.argsort(plan.phi, kind="stable")
    masks, sweeps = _future_masks(order, plan.phi, plan.mv_ptr, plan.m_sp, plan.m_succ, hull_blocks(plan, blocks),
                                  blocks.mask_words, blocks.words)
    plan.stats["mask_sweeps"] = int(sweeps)
    return masks


@nb.njit(cache=True)
def _dilate(masks, nbx, words, rx, ry):
    """Chebyshev dilation of every mask by ``rx`` rows and ``ry`` bits."""
    n = masks.shape[0]
    out = np.zeros_like(masks)
    tmp = np.zeros(nbx * words, dtype=np.uint64)
    for l in range(n):
        src = masks[l]
        tmp[:] = 0
        for bx in range(nbx):
            for s in range(-ry, ry + 1):
                ws = abs(s) >> 6
                bs = np.uint64(abs(s) & 63)
                for w in range(words):
                    if s >= 0:
                        a = w - ws
                        if a < 0:
                            continue
                        v = src[bx * words + a] << bs
                        if bs != 0 and a - 1 >= 0:
                            v |= src[bx * words + a - 1] >> (np.uint64(64) - bs)
                    else:
                        a = w + ws
                        if a >= words:
                            continue
                        v = src[bx * words + a] >> bs
                        if bs != 0 and a + 1 < words:
                            v |= src[bx * words + a + 1] << (np.uint64(64) - bs)
                    tmp[bx * words + w] |= v
        row = out[l]
        for bx in range(nbx):
            for t in range(max(0, bx - rx), min(nbx, bx + rx + 1)):
                for w in range(words):
                    row[bx * words + w] |= tmp[t * words + w]
    return out


def dilate_masks(masks: np.ndarray, blocks: BlockGrid, d: float) -> np.ndarray:
    """The blocks closer than ``d`` (infinity norm, closed blocks) to each mask; bits beyond the raster's
    last row of bits are cleared."""
    rx, ry = blocks.radius(d)
    out = _dilate(masks, blocks.shape[0], blocks.words, rx, ry)
    tail = blocks.shape[1] % 64
    if tail:
        keep = np.uint64((1 << tail) - 1)
        out.reshape(len(out), blocks.shape[0], blocks.words)[:, :, -1] &= keep
    return out


def masks_apart(dilated_i: np.ndarray, mask_j: np.ndarray) -> bool:
    """Two robots' futures are at least d apart iff robot j's mask misses i's mask dilated by d."""
    return not np.any(dilated_i & mask_j)


def coupling_components(plans, locals_, dilated, masks) -> list[list[int]]:
    """Connected components of the coupling graph of the robots ``range(len(plans))`` at local cells."""
    n = len(plans)
    coupled = np.zeros((n, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            coupled[i, j] = not masks_apart(dilated[i][j][locals_[i]], masks[j][locals_[j]])
    return components(coupled, np.ones(n, dtype=bool))


@nb.njit(cache=True)
def coupled_pairs(i, li, j, lj, off, dil, dil_off, masks):
    """Do robots i and j, at local cells li and lj, come within d_ij (the team arrays' masks)?"""
    a = dil_off[i, j] + li
    b = off[j] + lj
    for w in range(masks.shape[1]):
        if dil[a, w] & masks[b, w]:
            return True
    return False


@nb.njit(cache=True)
def components_of(loc, off, dil, dil_off, masks, comp):
    """Label the robots present in ``loc`` (local cell >= 0) by coupling component; returns the count."""
    n = loc.shape[0]
    coupled = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        if loc[i] < 0:
            continue
        for j in range(i + 1, n):
            if loc[j] >= 0:
                coupled[i, j] = coupled_pairs(i, loc[i], j, loc[j], off, dil, dil_off, masks)
    return _component_labels(coupled, loc >= 0, comp)
