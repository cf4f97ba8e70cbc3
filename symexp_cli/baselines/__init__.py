"""The two baselines of the paper's comparison (section IV-B; DESIGN section 3, "Baselines (IV-B)").

Both drive the same robots, with the same input bounds, through an ordinary navigation stack and without the
symbolic guarantees, tuned as their authors and ROS's navigation stack do by default:

* ``costmap``: the inflated costmap and A* on it (navfn's costs);
* ``follower``: saturated pure pursuit and the goal follower both planners share;
* ``frontier``: ``FrontierPlanner``, frontier-based exploration (Yamauchi 1997, 1998);
* ``rrt``: ``RRTPlanner``, multi-robot RRT exploration (Umari and Mukhopadhyay 2017).

Both see other robots neither in the map nor in planning: what collisions they have come from the dynamics
limits, unknown space and the absence of inter-robot guarantees. ``experiments.planners`` names them
``frontier`` and ``rrt``.

May import: ``sim.interface``, ``robots``, ``maps`` and the root helpers."""
