"""Experiments: the planner table, sweeps of episodes and their executors, results and reports (paper IV-B).

* ``planners``: the planners an episode can name (lazy factories).
* ``sweep_spec``, ``sweep``, ``executors``: the paper's comparison as one resumable job, locally or on Dask.
* ``results``: episode and sweep folders as data (layout, loading, summary rows).
* ``report``: the paper's Fig. 2 and the tables behind it.

May import everything below it; only ``cli`` imports it."""
