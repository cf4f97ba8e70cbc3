"""A robot's reach controller for one target on a local synthesis domain (paper section III-B, on the part of
the map between the robot and its target: ``symbolic.domains``).

``reach_controller`` synthesizes on the domain of the robot's state (or of every state it may be in, for a
hand-over: ``exploration.handover``) and its target; when those states are not all winning it widens the
domain once, then (``refine``) halves the position quantization, twice on small grids (between point obstacles
such as chair legs only finer cells fit the inter-sample hulls)."""

from __future__ import annotations

import numpy as np

from ..formats.controller_file import value_at
from ..symbolic.controller_cache import ControllerCache, synthesize_with
from ..symbolic.domains import DEFAULT_MARGIN_M, domain_for, widen

# Largest synthesis grid (cells, headings included) a widened or refined domain may have: with the game on
# it, about 250 MB, so three robots' decisions stay within the 1 GB an episode may use on a building map.
MAX_DOMAIN_CELLS = 1_500_000
# A second halving only from grids up to this size: finer than that a failing candidate costs seconds per
# attempt (R1 at 0.0125 m with 63 headings) and the robot retries it every few seconds.
QUARTER_CELLS = 100_000


def reach_controller(robot, known, state, box, intersample: bool = True, refine: bool = True, wins=None,
                     cache: ControllerCache | None = None):
    """A reach controller for the target ``box`` (xmin, xmax, ymin, ymax) on a local domain holding ``state``,
    synthesized on the known map: the domain, once widened, then (``refine``) at half and a quarter of the
    position quantization on a tighter domain. ``wins(controller) -> bool`` is what the controller must
    satisfy (default: ``state`` is in its winning domain). ``cache``: reuse controllers of earlier decisions
    where that is exact or sound (``symbolic.controller_cache``). Returns ``(controller or None, eta used)``."""

    if wins is None:
        def wins(ctrl):
            return value_at(ctrl.grid, ctrl.value, state) >= 0
    domain = domain_for(known, robot, state, box)
    tried, widened, halvings = [], False, 0
    while True:
        ctrl = synthesize_with(cache, known, robot, box, domain.grid, intersample=intersample, wins=wins)
        tried.append([float(e) for e in robot.eta[:2]])
        if wins(ctrl):
            ctrl.stats["window_margin"] = domain.margin
            return ctrl, tried[-1]
        if not widened:
            widened = True
            wider = widen(domain, known, robot, state, box)
            if wider is not None and wider.grid.size <= MAX_DOMAIN_CELLS:
                domain = wider
                continue
        if refine and halvings < (2 if domain.grid.size <= QUARTER_CELLS else 1):
            halvings += 1
            eta = np.asarray(robot.eta, dtype=float).copy()
            eta[:2] = eta[:2] / 2.0
            finer = robot.with_overrides(eta=eta)
            for margin in sorted({domain.margin, DEFAULT_MARGIN_M, 0.4}, reverse=True):
                w2 = domain_for(known, finer, state, box, margin=margin)  # the widest domain that fits
                if w2.grid.size <= MAX_DOMAIN_CELLS:
                    robot, domain = finer, w2
                    break
            else:
                return None, tried[-1]
            continue
        return None, tried[-1]
