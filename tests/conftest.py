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


def check_time_breakdown(episode_dir: Path, exact: bool = True) -> dict:
    """The episode's per-robot time breakdown (``sim.time_breakdown``) against its own trajectory.csv, an
    independent record of the inputs applied: every robot's classes sum to the episode's time; driving and
    turning are the periods with a translating or only rotating input. ``exact``: every other period had the
    zero input (the symbolic planner parks exactly; a baseline holding its place commands small corrections,
    labelled ``no_plan``, so there only ``driving + turning <= moving periods`` holds). Returns the metrics."""
    import csv
    import json

    episode = json.loads((episode_dir / "episode.json").read_text())
    m = episode["metrics"]
    rows: dict = {}
    with open(episode_dir / "trajectory.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            rows.setdefault(r["robot"], []).append(r)
    for rid, classes in m["time_breakdown_s"].items():
        applied = rows[rid][:-1]  # the last row of each robot is the end, with zero input
        tau = episode["inputs"]["sampling_time_s"]
        assert sum(classes.values()) == pytest.approx(m["exploration_time_s"]) == pytest.approx(len(applied) * tau)
        driving = sum(1 for r in applied if float(r["v"]) != 0.0) * tau
        turning = sum(1 for r in applied if float(r["v"]) == 0.0 and float(r["omega"]) != 0.0) * tau
        if exact:
            assert (classes["driving"], classes["turning"]) == pytest.approx((driving, turning)), rid
        else:
            assert classes["driving"] + classes["turning"] <= driving + turning + 1e-9, rid
    return m
