"""The paper's composition with a distance function and its joint reach controller (sections III-C, III-D),
with the corrections of Lemma 3.8 and Definition 3.10 (README, "Composition and distance").

* ``distance``: the distance function, the sound and the paper's margins, the corrected decrease condition.
* ``controlled_robot``: one robot's controlled system ``Sigma_i | C_i`` as the joint game uses it (its moves,
  goal set and universe).
* ``decoupling``: future masks: which robots can never interact and need no joint game.
* ``joint_reach``: the reach game of one group of coupled robots, built on the fly.
* ``group_games``: every group's game, in priority orders, into joint tables.
* ``compose``: matching controllers to a team, and ``compose``, the stage ``--coordination paper`` runs.

May import: ``symbolic``, ``formats``, ``robots``, ``maps`` and the root helpers; never ``reservations``."""
