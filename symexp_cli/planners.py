"""The planners an episode can name (``simulate --planner``, a sweep's ``planners:``, ``run --planner``).

One explicit table, name -> factory: ``symbolic`` (the paper's planner, ``exploration``) and the two
baselines of section IV-B, ``frontier`` and ``rrt`` (``baselines``). Each factory imports its planner's
module when called, so naming a planner loads only that one, and ``import symexp_cli.simulation`` stays light.
The planner interface is in ``simulation``'s module docstring.
"""

from __future__ import annotations

from typing import Callable

from .errors import InputError


def _symbolic(**params):
    from .exploration import make_symbolic_planner

    return make_symbolic_planner(**params)


def _frontier(**params):
    from .baselines.frontier import FrontierPlanner

    return FrontierPlanner(**params)


def _rrt(**params):
    from .baselines.rrt import RRTPlanner

    return RRTPlanner(**params)


PLANNERS: dict[str, Callable] = {"symbolic": _symbolic, "frontier": _frontier, "rrt": _rrt}


def get_planner(name: str, **params):
    """A fresh planner ``PLANNERS[name](**params)``; ``InputError`` for a name not in the table."""
    if name not in PLANNERS:
        raise InputError(f"planner {name!r} is not available (available: {sorted(PLANNERS)})")
    return PLANNERS[name](**params)
