"""The arrays the joint search kernels share (paper section III-D): every robot of a group as flat,
documented numpy arrays (``TeamArrays``), built once per group from its ``controlled_robot.RobotPlan``s."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import SymexpFailure
from .controlled_robot import KIND_PROGRESS, KIND_WAIT
from .decoupling import BlockGrid, dilate_masks
from .distance import sound_margin


class TeamArrays(NamedTuple):
    """The robots' plans (``RobotPlan``) concatenated for the joint kernels. Robot ``r``'s universe cells are
    the *global cells* ``off[r]:off[r] + n_loc[r]``; its moves and successors are offset likewise, so one
    index addresses any robot's cell or move."""

    n_loc: np.ndarray
    """int64 ``(n,)``: universe size of each robot."""
    off: np.ndarray
    """int64 ``(n,)``: global cell of each robot's local cell 0."""
    stride: np.ndarray
    """int64 ``(n,)``: joint key = ``sum_r digit_r * stride[r]``, digit ``n_loc[r]`` for an absent robot."""
    c_phi: np.ndarray
    """int32 per global cell: the robot's potential there (0 in its goal set)."""
    c_single: np.ndarray
    """int32 per global cell: the robot's own reach game value (-1 losing)."""
    c_mvs: np.ndarray
    """int64 per global cell: first global move of the cell."""
    c_mve: np.ndarray
    """int64 per global cell: one past its last move."""
    c_np: np.ndarray
    """int64 per global cell: how many of its moves are progress moves (they come first)."""
    c_nw: np.ndarray
    """int64 per global cell: how many wait moves follow the progress moves."""
    c_cen: np.ndarray
    """float ``(cells, 2)``: cell centre (metres)."""
    m_kind: np.ndarray
    """int8 per global move: ``KIND_PROGRESS``, ``KIND_WAIT``, ``KIND_GOAL`` or ``KIND_PARK``."""
    m_hull: np.ndarray
    """float ``(moves, 4)``: box ``(x0, x1, y0, y1)`` swept during the move (metres)."""
    m_cr: np.ndarray
    """float ``(moves, 4)``: box of the move's successor cells' centres (metres)."""
    m_sp0: np.ndarray
    """int64 per global move: first index of its successors in ``m_succ``."""
    m_sp1: np.ndarray
    """int64 per global move: one past its last successor."""
    m_succ: np.ndarray
    """int32: successor local cells (local to the move's robot)."""
    moff: np.ndarray
    """int64 ``(n,)``: global move of each robot's move 0."""
    masks: np.ndarray
    """uint64 ``(cells, mask_words)``: future mask per global cell (``composition.decoupling``)."""
    dil: np.ndarray
    """uint64: masks dilated by d_ij; robot i's row for robot j's distance is ``dil_off[i, j] + local``."""
    dil_off: np.ndarray
    """int64 ``(n, n)``: first row of robot i's masks dilated by ``d[i, j]`` in ``dil``."""
    d: np.ndarray
    """float ``(n, n)``: prescribed distances d_ij (metres)."""
    marg: np.ndarray
    """float ``(n, n)``: sound quantization margins ``(eta_i + eta_j) / 2``."""

    def key(self, locals_: dict) -> int:
        """Key of the joint state ``{robot column: local cell}`` (absent robots get the absent digit)."""
        return int(sum(int(self.stride[r]) * (locals_[r] if r in locals_ else int(self.n_loc[r]))
                       for r in range(len(self.n_loc))))


def team_arrays(plans, d: np.ndarray, blocks: BlockGrid) -> TeamArrays:
    """Concatenate the plans (their ``masks`` set) for the kernels; ``d`` is ``(n, n)`` d_ij."""
    n = len(plans)
    n_loc = np.array([p.size for p in plans], dtype=np.int64)
    stride = np.ones(n, dtype=np.int64)
    total = 1
    for r in range(n):
        stride[r] = total
        total *= int(n_loc[r]) + 1
        if total >= 2 ** 62:
            raise SymexpFailure(f"joint cells of {n} robots with universes of {n_loc.tolist()} cells do not fit "
                                f"an int64 key; compose fewer robots at once")
    off = np.concatenate([[0], np.cumsum(n_loc)[:-1]]).astype(np.int64)
    nmov = np.array([len(p.m_kind) for p in plans], dtype=np.int64)
    moff = np.concatenate([[0], np.cumsum(nmov)[:-1]]).astype(np.int64)
    nsuc = np.array([len(p.m_succ) for p in plans], dtype=np.int64)
    soff = np.concatenate([[0], np.cumsum(nsuc)[:-1]]).astype(np.int64)
    counts = []
    for p in plans:
        cell = np.repeat(np.arange(p.size), np.diff(p.mv_ptr))
        counts.append(np.stack([np.bincount(cell[p.m_kind == k], minlength=p.size)
                                for k in (KIND_PROGRESS, KIND_WAIT)]))
    counts = np.concatenate(counts, axis=1).astype(np.int64)
    dil_rows, dil_off, cache, row = [], np.zeros((n, n), dtype=np.int64), {}, 0
    for i, p in enumerate(plans):
        for j in range(n):
            if i == j:
                continue
            radius = blocks.radius(float(d[i, j]))
            if (i, radius) not in cache:
                dil_rows.append(dilate_masks(p.masks, blocks, float(d[i, j])))
                cache[(i, radius)] = row
                row += p.size
            dil_off[i, j] = cache[(i, radius)]
    return TeamArrays(
        n_loc=n_loc, off=off, stride=stride,
        c_phi=np.concatenate([p.phi for p in plans]).astype(np.int32),
        c_single=np.concatenate([p.single_value for p in plans]).astype(np.int32),
        c_mvs=np.concatenate([moff[r] + p.mv_ptr[:-1] for r, p in enumerate(plans)]).astype(np.int64),
        c_mve=np.concatenate([moff[r] + p.mv_ptr[1:] for r, p in enumerate(plans)]).astype(np.int64),
        c_np=counts[0], c_nw=counts[1], c_cen=np.concatenate([p.centers for p in plans]),
        m_kind=np.concatenate([p.m_kind for p in plans]).astype(np.int8),
        m_hull=np.concatenate([p.m_hull for p in plans]), m_cr=np.concatenate([p.m_crange for p in plans]),
        m_sp0=np.concatenate([soff[r] + p.m_sp[:-1] for r, p in enumerate(plans)]).astype(np.int64),
        m_sp1=np.concatenate([soff[r] + p.m_sp[1:] for r, p in enumerate(plans)]).astype(np.int64),
        m_succ=np.concatenate([p.m_succ for p in plans]).astype(np.int32), moff=moff,
        masks=np.concatenate([p.masks for p in plans]).astype(np.uint64),
        dil=np.concatenate(dil_rows) if dil_rows else np.zeros((0, blocks.mask_words), np.uint64),
        dil_off=dil_off, d=np.asarray(d, float),
        marg=np.array([[sound_margin(a.grid.eta, b.grid.eta) for b in plans] for a in plans]))
