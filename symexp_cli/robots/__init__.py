"""Robots: plant models, robot configurations and teams (paper sections II-B, II-C, IV-A).

* ``models``: the nominal post map ``f(x, u)`` and the physical motion between samples of each model
  (``unicycle`` exact arcs, ``unicycle_euler``, ``omni``).
* ``robot``: a robot file (``configs/robots/*.yaml``) as a validated ``RobotConfig``; which inputs a plan
  may use at its first step.
* ``team``: a team file (robots, d_ij, gamma, windows) and poses files.

May import: ``maps`` and the root helpers. What a model's cells reach is the symbolic core's
(``symbolic.reach``), not the robot's."""
