"""The planners an episode can name (``simulate --planner``, a sweep's ``planners:``, ``run --planner``).

One explicit table, name -> factory: ``symbolic`` (the paper's planner, ``exploration.reservation_planner``: time-indexed
reservations by default, the paper's rounds with ``coordination="paper"``) and the two baselines of section
IV-B, ``frontier`` and ``rrt`` (``baselines``). Each factory imports its planner's module when called, so
naming a planner loads only that one. The planner interface is ``sim.interface.Planner``; the simulator takes
planner objects, never names, so this table sits above it.
"""

from __future__ import annotations

from typing import Callable

from ..errors import InputError


def _symbolic(coordination: str = "reservations", **params):
    """The ``symbolic`` planner: reservations (default, no round barrier) or the paper's rounds."""
    if coordination == "paper":
        from ..exploration.round_planner import RoundPlanner  # lazy: naming a planner loads only that one

        return RoundPlanner(**params)
    if coordination != "reservations":
        raise ValueError(f"unknown coordination {coordination!r}")
    from ..exploration.reservation_planner import ReservationPlanner  # lazy: naming a planner loads only that one

    return ReservationPlanner(**params)


def _frontier(**params):
    from ..baselines.frontier import FrontierPlanner  # lazy: naming a planner loads only that one

    return FrontierPlanner(**params)


def _rrt(**params):
    from ..baselines.rrt import RRTPlanner  # lazy: naming a planner loads only that one

    return RRTPlanner(**params)


PLANNERS: dict[str, Callable] = {"symbolic": _symbolic, "frontier": _frontier, "rrt": _rrt}


def get_planner(name: str, **params):
    """A fresh planner ``PLANNERS[name](**params)``; ``InputError`` for a name not in the table."""
    if name not in PLANNERS:
        raise InputError(f"planner {name!r} is not available (available: {sorted(PLANNERS)})")
    return PLANNERS[name](**params)
