"""The symbolic core: grids, reach boxes, the abstraction, synthesis and synthesis domains (paper III-B).

* ``grid``: uniform state grids with half-open cells (Definition 3.3).
* ``reach``: the reach and sweep boxes the abstraction is built from (``Reach``-bar of section II-B).
* ``abstraction``: obstacle cells, target cells and the translation stencils of one robot on a map.
* ``transitions``: the transition relation as the numba kernels read it, and the hulls of moves.
* ``synthesis``: the reach fixed point, value functions and controllers (Theorem 3.6).
* ``domains``: local synthesis domains (the part of the map a controller is synthesized on).
* ``controller_files``: controller files as symexp reads them back (with their validated robot).

May import: ``robots``, ``maps``, ``formats`` and the root helpers. The verifier imports only ``grid``."""
