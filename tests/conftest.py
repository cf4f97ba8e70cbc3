"""Shared test fixtures: where the bundled and the shared real maps live.

NUMBA_CACHE_DIR is pointed at a writable temporary folder before anything imports numba, so ``cache=True``
kernels work on read-only checkouts and CI runners.
"""

import os
import tempfile
from pathlib import Path

os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    os.path.join(tempfile.gettempdir(), f"symexp-test-numba-{os.getuid() if hasattr(os, 'getuid') else 'user'}"),
)
os.makedirs(os.environ["NUMBA_CACHE_DIR"], exist_ok=True)

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED_MAPS = REPO.parent / "shared" / "maps"  # CI checks ../shared out beside the clone
BUNDLED_MAPS = REPO / "maps"


@pytest.fixture(scope="session")
def shared_maps_dir() -> Path:
    """``../shared/maps`` (real ROS maps and format fixtures); tests using it skip when it is absent."""
    if not SHARED_MAPS.is_dir():
        pytest.skip(f"shared maps not found at {SHARED_MAPS}")
    return SHARED_MAPS


@pytest.fixture(scope="session")
def bundled_maps_dir() -> Path:
    """The maps shipped with symexp (``maps/`` in the checkout)."""
    return BUNDLED_MAPS
