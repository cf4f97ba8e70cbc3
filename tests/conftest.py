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


def check_decision_log(episode_dir: Path) -> dict:
    """The episode's decision latency and ``no_plan`` counts (``sim.metrics.DecisionLog``) against its own
    events.jsonl: one latency per answer (a plan of kind target or hand-over, an assignment, or a ``no_plan``),
    each counted once and by reason, no latency on a re-plan of a waiting robot (it answers no request).
    Returns the metrics."""
    import json

    import numpy as np

    m = json.loads((episode_dir / "episode.json").read_text())["metrics"]
    events = [json.loads(line) for line in (episode_dir / "events.jsonl").read_text().splitlines()]
    answers = [e for e in events if e.get("type") in ("decision", "no_plan", "assignment")
               and "latency_s" in e]
    refused = [e for e in answers if e["type"] == "no_plan"]
    assert m["no_plan"]["total"] == len(refused) == sum(m["no_plan"]["per_robot"].values())
    by_reason: dict = {}
    for e in refused:
        by_reason[e["reason"]] = by_reason.get(e["reason"], 0) + 1
    assert m["no_plan"]["by_reason"] == by_reason
    assert all(e.get("kind") != "replan" for e in answers if e["type"] == "decision")
    assert m["decision_count"] == len(answers) - len(refused)
    lat = np.array([e["latency_s"] for e in answers])
    if not len(lat):
        assert m["decision_latency_s"] is None
        return m
    assert (lat >= 0).all()
    s = m["decision_latency_s"]
    assert s["count"] == len(lat) and s["max"] == pytest.approx(lat.max(), abs=1e-6)
    assert lat.min() - 1e-6 <= s["p50"] <= s["p90"] <= s["max"]
    assert sum(v["count"] for v in m["decision_latency_per_robot_s"].values() if v) == len(lat)
    return m


def parked_cells_of(joint_path: Path, rid: str):
    """World boxes ``(n, 2 * ndim)`` (lo..., hi...) of the cells where robot ``rid``'s plan in the joint file
    parks (its rows of value 0: every state it can end in), read from the file alone (``formats.plan_file``
    layout; flat cell ``(i * ny + j) * nk + h``)."""
    import numpy as np

    with np.load(joint_path) as j:
        q = [str(i) for i in j["ids"]].index(rid)
        lower, eta, shape = j[f"r{q}_lower"], j[f"r{q}_eta"], tuple(int(s) for s in j[f"r{q}_shape"])
        cells = np.unique(j[f"r{q}_cell"][j[f"r{q}_value"] == 0])
    nk = shape[2] if len(shape) > 2 else 1
    i, rest = np.divmod(cells, shape[1] * nk)
    j_, h = np.divmod(rest, nk)
    idx = np.stack([i, j_, h][: len(shape)], axis=1)
    lo = lower + idx * eta
    return np.concatenate([lo, lo + eta], axis=1)


def check_wins_from(controller_path: Path, boxes) -> None:
    """Every cell of the controller file's grid that meets one of the world ``boxes`` (lo..., hi..., half-open
    cells) is in its winning domain (value >= 0)."""
    import numpy as np

    with np.load(controller_path) as c:
        lower, eta, shape, value = c["lower"], c["eta"], tuple(c["shape"]), c["value"].reshape(tuple(c["shape"]))
    for b in np.asarray(boxes, dtype=float):
        n = len(b) // 2
        first = np.floor((b[:n] - lower) / eta + 1e-9).astype(int)
        last = np.ceil((b[n:] - lower) / eta - 1e-9).astype(int) - 1
        assert (first[:2] >= 0).all() and (last[:2] < np.asarray(shape[:2])).all(), b
        idx = np.ix_(*[np.arange(f, l + 1) % s for f, l, s in zip(first, last, shape)])  # headings wrap
        assert (value[idx] >= 0).all(), b


def check_handover(decisions: Path, folder: Path, record: dict) -> None:
    """A hand-over decision composes (``exploration.handover``): its controller wins from every arrival cell
    it records, and those cells are cells where the plan it follows parks, read from that plan's own decision
    folder (its joint file), so the record cannot claim a set the previous plan does not end in."""
    import numpy as np

    rid = record["robots"][0]
    parked = parked_cells_of(decisions / f"{record['handover_from']:04d}" / "joint.npz", rid)
    arrival = np.asarray(record["arrival"], dtype=float)
    assert len(arrival) and all(np.isclose(parked, box).all(axis=1).any() for box in arrival), folder.name
    check_wins_from(folder / f"{rid}.npz", arrival)
