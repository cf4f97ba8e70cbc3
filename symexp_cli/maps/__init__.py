"""Occupancy maps: the paper's map P (section II-D) and everything that is geometry on it.

The bottom of the tree, with ``formats``.

May import: the root helpers only (``errors``, ``config``, ``fileio``, ``budget``), never anything of the
planner.

* ``occupancy``: the map type ``OccupancyMap`` (``int8`` grid, -1 unknown, 0 free, 1 occupied, row 0 = lowest
  y) and its digest.
* ``images``: PGM (P2/P5, 8/16 bit, maxval honoured) and PNG decoding, within the memory budget.
* ``ros_yaml``: ROS map_server / nav2 map_io YAML semantics in, map_saver files out.
* ``map_files``: the normalized ``map.npz``, and ``load_map`` for either form.
* ``merge``: the paper's merged map (Remark 2.3), conservative coarsening, ``symexp info``'s summary and the
  free cells' bounding box.
* ``raster``: summed-area tables with the scalar and batched box sums, distance to obstacles.
* ``footprint``: cells where a robot's box footprint fits (numpy only).
* ``geodesic``: footprint-geodesic fields and paths, submaps by geodesic distance, narrowest passages, and the
  free area (and centre cells) a footprint can reach.
* ``frontiers``: frontier cells and their clusters.
* ``gain``: information gain of a viewpoint (the unknown cells a scan from there could reveal).
* ``completion``: the stopping rule every planner shares (when exploration is done)."""
