"""What made a result: the versions of symexp and of its numeric stack, and the peak memory and age of the process.

Episode files, synthesis statistics and sweep records carry them, so a result describes itself (after evo)."""

from __future__ import annotations

import os
import platform
import sys
import time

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


def process_age_s() -> float | None:
    """Seconds since this process started, the interpreter's own start-up included (Linux: ``/proc/self/stat``,
    in steps of a clock tick, 10 ms); None where that is not known."""
    try:
        with open("/proc/self/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()  # field 22, starttime, is [19]
        return time.clock_gettime(time.CLOCK_BOOTTIME) - int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return None
