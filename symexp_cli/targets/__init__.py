"""Safe frontier targets (paper section III-A).

* ``windows``: the target, safety and frontier windows T, S, F of a candidate (eqs. 3-5) and their box tests.
* ``sftd``: the Safe Frontier Target Detector: submaps, candidates, ranking.
* ``target_file``: ``targets.json``, its one owner.

May import: ``symbolic``, ``robots``, ``maps`` and the root helpers."""
