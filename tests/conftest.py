"""Shared test fixtures: where the bundled maps, the ROS format fixtures and ``../shared/maps`` live.

NUMBA_CACHE_DIR is pointed at a writable temporary folder before anything imports numba, so ``cache=True``
kernels work on read-only checkouts and CI runners; set to the empty string it counts as unset (like every
environment variable symexp reads).
"""

import os
import tempfile
from pathlib import Path

if not os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = os.path.join(
        tempfile.gettempdir(), f"symexp-test-numba-{os.getuid() if hasattr(os, 'getuid') else 'user'}")
os.makedirs(os.environ["NUMBA_CACHE_DIR"], exist_ok=True)

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BUNDLED_MAPS = REPO / "maps"
FORMAT_SAMPLES = REPO / "tests" / "fixtures" / "format_samples"  # ROS map_server / nav2 fixtures, not maps
SHARED_MAPS = REPO.parent / "shared" / "maps"  # CI checks ../shared out beside the clone; a user's clone has none


def real_map_dirs() -> list[Path]:
    """The bundled maps copied from other repositories (their SOURCE.txt names a ``source_repo``), sorted."""
    return sorted(d.parent for d in BUNDLED_MAPS.glob("*/SOURCE.txt") if "source_repo:" in d.read_text())


@pytest.fixture(scope="session")
def bundled_maps_dir() -> Path:
    """The maps shipped with symexp (``maps/`` in the checkout)."""
    return BUNDLED_MAPS


@pytest.fixture(scope="session")
def format_samples_dir() -> Path:
    """The ROS format fixtures (negate, yaw, ``mode: scale``) under ``tests/fixtures/format_samples``."""
    return FORMAT_SAMPLES
