"""The independent verifier (DESIGN section 4): re-checks controller and joint files from scratch.

* ``reach``: the verifier's own reach and sweep boxes, written apart from ``symbolic.reach``.
* ``controller``: reach controller files against a map and the user's specification.
* ``moves``: one robot's moves as the joint verifier enumerates them.
* ``joint``: ``symexp-joint/1`` files (the paper's composition; corrected Lemmas 3.8, 3.11, Theorem 3.13).
* ``plans``: ``symexp-joint/2`` files (reservations): every row's move and every pair's separation.
* ``files``: reading either joint format with its verifier.

May import: ``formats``, ``robots``, ``maps``, the cell rule of ``symbolic.grid`` and the root helpers; never
``symbolic``'s reach, abstraction, transitions or synthesis, so a bug there cannot hide itself."""
