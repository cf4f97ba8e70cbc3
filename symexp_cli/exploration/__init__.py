"""The symbolic exploration planners (paper section III, Problem 2.4), behind the simulator's planner
interface (``sim.interface.Planner``).

* ``reservation_planner``: the default, without a round barrier: a robot gets its next decision as soon as
  it reaches a target, planned against the others' time-indexed reservations.
* ``candidates``: which targets a robot tries, assigned for the team by information gain per time.
* ``local_controller``: a reach controller for one target on a local synthesis domain.
* ``making_way``: when there is no plan: driving robots give way, idle ones step aside.
* ``handover``: driving through a target into the next decision (sequential composition).
* ``round_planner``: the paper's loop in rounds with the paper's composition (``--coordination paper``).

May import: ``targets``, ``composition``, ``reservations``, ``symbolic``, ``formats``, ``robots``, ``maps``,
``sim.interface`` and the root helpers."""
