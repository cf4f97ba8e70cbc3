"""Coordination by time-indexed reservations (beyond the paper's III-C/D; README, "Coordination").

* ``tubes``: a robot's plan (its time-indexed closed loop, tube and reservation), re-basing, parking.
* ``game``: the time-indexed reach game of one robot against the others' reservations.
* ``compaction``: narrowing a static closed loop's tube, re-checked against robots parked for ever.
* ``coordination``: planning a robot, or a team in priority orders, against reservations.
* ``compose_stage``: the ``symexp compose`` stage over files.

May import: ``symbolic``, ``formats``, ``robots``, ``maps`` and the root helpers; never ``composition``."""
