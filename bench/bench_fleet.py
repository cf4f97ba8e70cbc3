"""Benchmark: fleets from one dock on maps/nav2_warehouse, 1, 3, 6 and 10 robots, symbolic beside frontier
(issue 25).

Team: the three robot kinds of configs/teams/paper3.yaml in turn (R1 unicycle, R2 and R3 omni), with that
team file's distances, windows and stopping rule. Dock: starts 1.02 m apart on a grid around (0.3, 0.2), as
square as the count allows, filled row by row from the south-west (``dock_starts``; ``symexp simulate``
refuses a start whose footprint is not free, and the benchmark stops with its message). One ``symexp simulate ... --json`` process per episode (so peak RSS is that
episode's), seed 0, disturbances uniform within their bound.

Per episode: termination, T90, T99, end (simulated s), total path (m), collisions, real-time factor (simulated
s / wall s of the process, start-up included), peak RSS (MiB), the decision latency p50/p90/max (s, wall time
from a robot's request to its plan or its ``no_plan``; ``sim.metrics.DecisionLog``) and the ``no_plan`` counts
by reason. ``targets`` holds issue 25's targets for the 10-robot symbolic team: complete with 0 collisions,
real-time factor >= 2, peak RSS <= 1.5 GB, latency p90 <= 1 s, T90 <= half the 3-robot T90 and <= frontier's.
Writes bench/results/fleet.json (``--out`` to change).

    $ .venv/bin/python bench/bench_fleet.py [--robots 1,3,6,10] [--planners symbolic,frontier] [--jobs 1]
          [--max-time 1200] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from timed import timed_run  # noqa: E402

WORLD = ROOT / "maps" / "nav2_warehouse" / "warehouse.yaml"
TEAM = ROOT / "configs" / "teams" / "paper3.yaml"
DOCK = (0.3, 0.2)
SPACING = 1.02


def dock_starts(n: int, centre=DOCK, spacing: float = SPACING) -> list:
    """``n`` start positions ``[x, y]`` on a grid ``spacing`` apart around ``centre``: ``ceil(sqrt(n))``
    columns, rows filled from the south-west, the grid's bounding box centred on ``centre``."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    x0 = centre[0] - 0.5 * spacing * (cols - 1)
    y0 = centre[1] - 0.5 * spacing * (rows - 1)
    return [[round(x0 + spacing * (k % cols), 6), round(y0 + spacing * (k // cols), 6)] for k in range(n)]


def dock_team(n: int, folder: Path) -> Path:
    """A team file of ``n`` robots (paper3's kinds in turn, ids R1..Rn) at the dock, written in ``folder``."""
    base = yaml.safe_load(TEAM.read_text())
    kinds = base["robots"]
    robots = []
    for k, xy in enumerate(dock_starts(n)):
        kind = kinds[k % len(kinds)]
        start = xy + [0.0] if len(kind["start"]) == 3 else xy
        robots.append({"id": f"R{k + 1}", "robot": str((TEAM.parent / kind["robot"]).resolve()), "start": start})
    path = folder / f"dock{n}.yaml"
    path.write_text(yaml.safe_dump({**base, "robots": robots}, sort_keys=False))
    return path


def run_one(n: int, planner: str, max_time: float, folder: Path) -> dict:
    """One episode in its own ``symexp simulate`` process; the benchmark's row."""
    team = dock_team(n, folder)
    out = folder / f"{planner}{n}"
    cmd = [sys.executable, "-m", "symexp_cli", "simulate", str(WORLD), "--team", str(team), "--planner", planner,
           "--seed", "0", "--max-time", str(max_time), "--name", "nav2_warehouse", "-o", str(out), "--json", "-q"]
    wall, rss, _ = timed_run(cmd)
    m = json.loads((out / "episode.json").read_text())["metrics"]
    sim_s = m["exploration_time_s"]
    return {"robots": n, "planner": planner, "termination": m["termination"], "T90_s": m["T90_s"],
            "T99_s": m["T99_s"], "end_s": sim_s, "path_m": round(m["path_length_total_m"], 1),
            "collisions": m["robot_obstacle_collisions"] + m["robot_robot_collisions"],
            "explored_fraction_reachable": m["explored_fraction_reachable"],
            "real_time_factor": round(sim_s / wall, 3), "wall_s": round(wall, 1), "peak_rss_mb": round(rss, 1),
            "decision_latency_s": m.get("decision_latency_s"), "decision_count": m.get("decision_count"),
            "no_plan": m.get("no_plan"), "time_breakdown_mean_s": m["time_breakdown_mean_s"],
            "episode": str(out)}


def targets(rows: list) -> dict | None:
    """Issue 25's targets for the 10-robot symbolic team (module docstring); None when it did not run."""
    by = {(r["robots"], r["planner"]): r for r in rows}
    sym = by.get((10, "symbolic"))
    if sym is None:
        return None

    def t90(r):
        return float("inf") if r is None or r["T90_s"] is None else r["T90_s"]

    lat = sym["decision_latency_s"] or {}
    out = {"complete": sym["termination"] == "complete", "no_collisions": sym["collisions"] == 0,
           "real_time_factor>=2": sym["real_time_factor"] >= 2, "peak_rss<=1.5GB": sym["peak_rss_mb"] <= 1536,
           "latency_p90<=1s": lat.get("p90") is not None and lat["p90"] <= 1.0}
    if (3, "symbolic") in by:
        out["T90<=half_of_3"] = t90(sym) <= 0.5 * t90(by[(3, "symbolic")])
    if (10, "frontier") in by:
        out["T90<=frontier"] = t90(sym) <= t90(by[(10, "frontier")])
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default="1,3,6,10")
    parser.add_argument("--planners", default="symbolic,frontier")
    parser.add_argument("--max-time", type=float, default=1200.0)
    parser.add_argument("--jobs", type=int, default=1, help="episodes run at once (each is one process)")
    parser.add_argument("--keep", type=Path, help="keep the episode folders here (default: a temporary folder)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "fleet.json")
    args = parser.parse_args()
    runs = [(int(n), p) for n in args.robots.split(",") for p in args.planners.split(",")]
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        with ThreadPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(lambda r: run_one(r[0], r[1], args.max_time, folder), runs))
    for r in rows:
        print(json.dumps({k: v for k, v in r.items() if k != "time_breakdown_mean_s"}), file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or None
    args.out.write_text(json.dumps({"benchmark": "fleet", "commit": commit, "world": str(WORLD.relative_to(ROOT)),
                                    "team_kinds": str(TEAM.relative_to(ROOT)), "dock": list(DOCK),
                                    "spacing_m": SPACING, "machine_cores": os.cpu_count(), "jobs": args.jobs,
                                    "max_time_s": args.max_time, "load_average": list(os.getloadavg()),
                                    "wall_s": round(time.perf_counter() - started, 1),
                                    "episodes": rows, "targets_10_symbolic": targets(rows)}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
