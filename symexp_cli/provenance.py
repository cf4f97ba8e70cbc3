"""What made a result: the versions of symexp and of its numeric stack, and the peak memory of the process.

Episode files, synthesis statistics and sweep records carry them, so a result describes itself (after evo)."""

from __future__ import annotations

import platform
import sys

import numpy as np

from . import __version__


def versions() -> dict:
    """What made a result file: symexp, python and numpy, and scipy and numba when this process loaded them."""


    out = {"symexp": __version__, "numpy": np.__version__, "python": platform.python_version()}
    for name in ("scipy", "numba"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = getattr(module, "__version__", None)
    return out


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MiB (``ru_maxrss``, KiB on Linux), as result files
    record it (a controller's ``stats.peak_rss_mb``)."""
    # lazy: POSIX only
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
