"""Explore-Bench metrics (``sim.metrics``): definitions on hand-made maps, and in a real episode."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from symexp_cli.cli import main
from conftest import check_decision_log
from symexp_cli.sim.metrics import DecisionLog, ExploreBenchTracker

REPO = Path(__file__).resolve().parents[1]


def test_thresholds_are_first_times_over_the_explorable_area():
    explorable = np.zeros((1, 100), dtype=bool)
    explorable[0, :100] = True
    tr = ExploreBenchTracker(explorable)
    for t, known in ((0.0, 50), (1.0, 89), (2.0, 90), (3.0, 98), (4.0, 99), (5.0, 100)):
        occ = np.full((1, 100), -1, dtype=np.int8)
        occ[0, :known] = 0
        tr.update(t, occ)
    out = tr.result([np.zeros((1, 100))], ["R1"], {"R1": 1.5})
    assert out["T90_s"] == 2.0 and out["T99_s"] == 4.0
    never = ExploreBenchTracker(explorable)
    never.update(0.0, np.full((1, 100), -1, dtype=np.int8))
    res = never.result([np.full((1, 100), -1)], ["R1"], {"R1": 0.0})
    assert res["T90_s"] is None and res["T99_s"] is None


def test_overlap_rate_and_path_length_total():
    tr = ExploreBenchTracker(np.ones((1, 10), dtype=bool))
    a = np.full((1, 10), -1)
    b = np.full((1, 10), -1)
    a[0, 0:6] = 0  # cells 0..5
    b[0, 4:10] = 1  # cells 4..9: 4 and 5 sensed by both
    out = tr.result([a, b], ["R1", "R2"], {"R1": 1.25, "R2": 2.5})
    assert out["overlap_rate"] == 0.2  # 2 of the 10 sensed cells
    assert out["path_length_total_m"] == 3.75
    assert out["sensed_cells_per_robot"] == {"R1": 6, "R2": 6}
    assert tr.result([a], ["R1"], {"R1": 0})["overlap_rate"] == 0.0


def test_episode_json_carries_the_metrics(tmp_path):
    out = tmp_path / "ep"
    res = CliRunner().invoke(main, ["simulate", str(REPO / "maps/arena_rooms/arena_rooms.yaml"), "--team",
                                    str(REPO / "configs/teams/demo3.yaml"), "--planner", "frontier",
                                    "--max-time", "40", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    m = json.loads((out / "episode.json").read_text())["metrics"]
    cov = m["coverage_over_time"]
    assert m["T90_s"] is not None and 0 < m["T90_s"] <= 40
    assert m["T99_s"] is None or m["T99_s"] >= m["T90_s"]
    # the coverage series (of all true free cells) cannot pass 90 % before T90 (of the explorable ones)
    assert all(f < 0.9 for t, f in cov if t < m["T90_s"])
    assert m["path_length_total_m"] == round(sum(m["path_length_m"].values()), 6) > 0
    assert 0 < m["overlap_rate"] < 1
    assert set(m["sensed_cells_per_robot"]) == {"R1", "R2", "R3"}
    line = json.loads(res.stdout.strip().splitlines()[-1])
    assert line["T90_s"] == m["T90_s"] and line["overlap_rate"] == m["overlap_rate"]
    log = check_decision_log(out)  # frontier's answers are its goal assignments
    assert log["decision_count"] >= 3 and log["no_plan"]["total"] == 0


def test_decision_log_counts_answers_and_refusals_by_robot_and_reason():
    log = DecisionLog(["R1", "R2"])
    log.update([{"type": "decision", "robot": "R1", "kind": "target", "latency_s": 0.1},
                {"type": "decision", "robot": "R1", "kind": "replan"},              # answers no request
                {"type": "no_plan", "robot": "R2", "reason": "no_joint_strategy", "latency_s": 0.4},
                {"type": "no_plan", "robot": "R2", "reason": "no_safe_target", "latency_s": 0.2},
                {"type": "round", "robot": "R1", "latency_s": 9.0}])                # not an answer
    log.update([{"type": "decision", "robot": "R2", "kind": "handover", "latency_s": 0.3},
                {"type": "no_plan", "robot": "R9", "reason": "x", "latency_s": 5.0}])  # not in the team
    out = log.result()
    assert out["decision_latency_s"] == {"p50": 0.25, "p90": 0.37, "max": 0.4, "count": 4}
    assert out["decision_latency_per_robot_s"]["R1"] == {"p50": 0.1, "p90": 0.1, "max": 0.1, "count": 1}
    assert out["decision_count"] == 2
    assert out["no_plan"] == {"total": 2, "by_reason": {"no_joint_strategy": 1, "no_safe_target": 1},
                              "per_robot": {"R1": 0, "R2": 2}}
    assert DecisionLog(["R1"]).result()["decision_latency_s"] is None
