"""The memory budget: estimate what a job will allocate before allocating it, and refuse it up front.

Synthesis (paper section III-B) holds, for a grid of ``nx * ny * nk`` cells and ``nu`` inputs, the stencils
(``nk * nu`` boxes), the obstacle mask and its summed-area table (``nx * ny``), the counters (``uint16`` of
shape ``(n_kept_slots, nx, ny)``, one per kept stencil slot; at most ``nk * nu`` before pruning) and the
``int32`` value and best-input arrays plus an ``int64`` queue over all ``nx * ny * nk`` cells. An image
decodes to ``rows * cols * channels`` bytes (twice for 16-bit) plus the map arrays. ``estimate_*`` return
bytes; ``check`` raises ``InputError`` (exit 2) with the estimate when it exceeds the budget.

The budget is ``--max-memory`` (``symexp --max-memory 2G COMMAND``, or ``SYMEXP_MAX_MEMORY``), by default
half of the physical memory, and never more than 80 % of an address-space limit (``ulimit -v``) when one is
set. Estimates count the large arrays only (the interpreter and numba add about 200 MB on top).
"""

from __future__ import annotations

import os
import re

from .errors import InputError

DEFAULT_SHARE = 0.5
_LIMIT: int | None = None
_UNITS = {"": 1, "B": 1, "K": 1024, "M": 1024 ** 2, "G": 1024 ** 3, "T": 1024 ** 4}


def physical_memory() -> int | None:
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _address_space_limit() -> int | None:
    try:
        # lazy: POSIX only
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return None
    return None if soft in (resource.RLIM_INFINITY, -1) else int(soft)


def default_limit() -> int:
    """Half of the physical memory (4 GiB when unknown), capped at 80 % of ``ulimit -v``."""
    phys = physical_memory()
    limit = int(DEFAULT_SHARE * phys) if phys else 4 * 1024 ** 3
    rlimit = _address_space_limit()
    if rlimit is not None:
        limit = min(limit, int(0.8 * rlimit))
    return limit


def parse_size(text, option: str = "--max-memory") -> int:
    """``"512M"``, ``"2G"``, ``"1.5GiB"``, ``"1000000"`` (bytes) -> bytes; ``InputError`` naming ``option``."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)(?:I?B)?\s*", str(text), flags=re.IGNORECASE)
    if not m:
        raise InputError(f"expected a size such as 512M or 2G, got {text!r}", key=option)
    value = float(m.group(1)) * _UNITS[m.group(2).upper()]
    if not value >= 1024 ** 2:
        raise InputError(f"must be at least 1M, got {text!r}", key=option)
    return int(value)


def set_limit(limit: int | None) -> None:
    """Set the budget of this process in bytes (None: the default)."""
    global _LIMIT
    _LIMIT = limit


def limit() -> int:
    if _LIMIT is not None:
        return _LIMIT
    env = os.environ.get("SYMEXP_MAX_MEMORY")
    if env:
        return parse_size(env, "SYMEXP_MAX_MEMORY")
    return default_limit()


def human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"


def check(estimate: float, what: str, path=None, key=None) -> None:
    """``InputError`` naming ``path``/``key`` when ``estimate`` bytes exceed the budget."""
    budget = limit()
    if estimate > budget:
        raise InputError(f"{what} needs about {human(estimate)}, more than the memory budget of {human(budget)} "
                         f"(set it with symexp --max-memory)", path, key)


# ------------------------------------------------------------------------------------------ estimators
def estimate_synthesis(nx: int, ny: int, nk: int, n_inputs: int, n_kept_slots: int | None = None) -> int:
    """Bytes of one synthesis on an ``nx * ny * nk`` grid with ``n_inputs`` inputs; ``n_kept_slots``: the
    stencil slots kept after pruning (default: all ``nk * n_inputs``, the bound before pruning)."""
    nx, ny, nk, nu = (int(v) for v in (nx, ny, nk, n_inputs))
    slots = nk * nu if n_kept_slots is None else int(n_kept_slots)
    cells = nx * ny * nk
    stencils = nk * nu * (2 * 3 * 8 + 6 * 8 + 8 + 3 * 8)    # reach boxes, offsets, checks, inputs
    plane = nx * ny * (1 + 8 + 1)                            # obstacle mask, summed-area table, target mask
    counters = slots * nx * ny * 2                           # uint16
    arrays = cells * (4 + 4 + 8)                             # value, best input, queue
    return stencils + plane + counters + arrays


def estimate_abstraction(nx: int, ny: int, nk: int, n_inputs: int) -> int:
    """Bytes before pruning: the stencils of every (heading, input) and the grid-sized masks."""
    return estimate_synthesis(nx, ny, nk, n_inputs, n_kept_slots=0) - int(nx) * int(ny) * int(nk) * 16


def estimate_image(rows: int, cols: int, channels: int = 1, bytes_per_sample: int = 1) -> int:
    """Bytes to decode an image and turn it into a map: the pixels, a float copy and the int8 grid."""
    pixels = int(rows) * int(cols)
    return pixels * int(channels) * int(bytes_per_sample) + pixels * (8 + 1 + 1)


def estimate_grid(rows: int, cols: int) -> int:
    """Bytes of an occupancy grid and the per-cell arrays every stage derives from it (int8, float, masks)."""
    return int(rows) * int(cols) * (1 + 8 + 8 + 2)
