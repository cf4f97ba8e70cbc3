"""Pictures and animations of maps, targets and episodes (matplotlib through the ``plot`` extra, OpenCV
fallbacks without it).

* ``pictures``: the shared drawing primitives (axes in metres, a scale bar, a legend).
* ``targets_picture``: ``symexp targets --png``.
* ``episode_picture``: ``episode.png``.
* ``animation``: ``symexp animate`` (reads episode folders itself).

May import: ``maps`` and the root helpers only (they draw arrays, so the simulator can use them)."""
