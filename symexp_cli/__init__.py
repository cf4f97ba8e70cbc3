"""symexp: safe multi-robot exploration with symbolic control.

The package is a library of pure functions over numpy arrays, one module per concept of the paper
("Safe Multi-Robot Exploration using Symbolic Control"); the `cli` subpackage is a thin click layer over it.

Conventions used everywhere (stated once, referred to from the docstrings):

* Occupancy grids are ``int8`` arrays with -1 unknown, 0 free, 1 occupied; **row 0 is the lowest y**;
  map cell (r, c) is the closed square centred at ``(origin_x + (c + 0.5) * res, origin_y + (r + 0.5) * res)``.
* Symbolic cells are half-open boxes ``[lower + i * eta, lower + (i + 1) * eta)`` per state dimension; a
  concrete state belongs to the cell ``floor((x - lower) / eta)``.
* Headings are in radians, wrapped to ``[-pi, pi)``. Lengths are metres, times seconds.
"""

import os as _os
import tempfile as _tempfile

__version__ = "0.1.0"


def _ensure_numba_cache_dir() -> None:
    """Point NUMBA_CACHE_DIR at a writable folder before numba is imported.

    numba's ``cache=True`` fails at import when neither the package folder nor the user cache is writable
    (a read-only install, a locked-down cluster node). A user's own setting always wins.
    """
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return
    candidates = []
    xdg = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    candidates.append(_os.path.join(xdg, "symexp", "numba"))
    candidates.append(_os.path.join(_tempfile.gettempdir(), f"symexp-numba-{_os.getuid() if hasattr(_os, 'getuid') else 'user'}"))
    for path in candidates:
        try:
            _os.makedirs(path, exist_ok=True)
            probe = _tempfile.NamedTemporaryFile(dir=path, delete=True)
            probe.close()
        except OSError:
            continue
        _os.environ["NUMBA_CACHE_DIR"] = path
        return


_ensure_numba_cache_dir()
