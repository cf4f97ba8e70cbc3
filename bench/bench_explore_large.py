"""Benchmark: three-robot exploration of real building maps, the symbolic planner beside frontier exploration
with the same starts (issues "real buildings" and 23).

Bundled maps (maps/): willow_full (58 x 47 m office), nav2_warehouse (30 x 50 m), aws_warehouse_002
(31 x 30 m), aws_bookstore. Team: configs/teams/paper3.yaml (R1 unicycle, R2 and R3 omni, 8 m lidar; the
shared stopping rule at its defaults). Starts: three footprint-free cells of the largest footprint-reachable
region, the first nearest to the map's free-space centre, the others 1 m away along the free space (recorded
in the JSON). Each episode runs in its own process (so peak RSS is that episode's), disturbances uniform
within their bound, seed 0.

Per episode: termination, exploration time, T90, T99, path length, the time breakdown (mean per robot),
real-time factor (simulated s / wall s, synthesis included; target >= 2 for symbolic), explored fraction of
the footprint-reachable free area (target >= 0.95), collisions (target 0 for symbolic), peak RSS (target
<= 1 GB) and the distribution of decision times. Per map, ``symbolic_vs_frontier``: whether the symbolic
exploration time, T90 and T99 are at most frontier's and its path at most 1.25 times frontier's. Writes
bench/results/explore_large.json.

    $ .venv/bin/python bench/bench_explore_large.py [--max-time 1800] [--maps willow_full,...]
          [--planners symbolic,frontier] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BUNDLED = ROOT / "maps"
MAPS = {"willow_full": "willow_full/willow-full-0.05.yaml", "nav2_warehouse": "nav2_warehouse/warehouse.yaml",
        "aws_warehouse_002": "aws_warehouse_002/map.yaml", "aws_bookstore": "aws_bookstore/map.yaml"}
TEAM = ROOT / "configs" / "teams" / "paper3.yaml"


def pick_starts(world, team) -> dict:
    """Deterministic, separated starts in the largest footprint-reachable region (see the module docstring)."""
    from scipy import ndimage

    from symexp_cli.maps.footprint import footprint_cells

    margin = max(e.radius for e in team.robots) + 0.15
    ok = footprint_cells(world.occ, world.resolution, margin)
    labels, n = ndimage.label(ok, structure=np.ones((3, 3), int))
    biggest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
    region = labels == biggest
    rows, cols = np.nonzero(region)
    xs, ys = world.cell_center(rows, cols)
    centre = np.array([xs.mean(), ys.mean()])
    order = np.argsort(np.hypot(xs - centre[0], ys - centre[1]))
    chosen = []
    for q in order:
        p = np.array([xs[q], ys[q]])
        if all(np.abs(p - c).max() >= 1.0 for c in chosen):
            if not chosen or min(np.abs(p - c).max() for c in chosen) <= 2.0:
                chosen.append(p)
        if len(chosen) == len(team.ids):
            break
    return {rid: [round(float(p[0]), 3), round(float(p[1]), 3), 0.0] for rid, p in zip(team.ids, chosen)}


def run_one(name: str, planner: str, max_time: float, out: Path) -> dict:
    """One episode in this process (called in a child process)."""
    from symexp_cli.maps.map_files import load_map
    from symexp_cli.robots.team import load_team
    from symexp_cli.sim.episode import run_episode

    world = load_map(BUNDLED / MAPS[name])
    team = load_team(TEAM)
    starts = pick_starts(world, team)
    t0 = time.perf_counter()
    from symexp_cli.experiments.planners import get_planner

    ep = run_episode(world, team, get_planner(planner), out, seed=0, max_time=max_time,
                     starts={k: np.asarray(v, float) for k, v in starts.items()}, world_path=BUNDLED / MAPS[name])
    wall = time.perf_counter() - t0
    m = ep["metrics"]
    decisions = []
    for line in (out / "events.jsonl").read_text().splitlines():
        e = json.loads(line)
        if e.get("type") == "decision":
            decisions.append(e["planning_s"])
    d = np.asarray(decisions) if decisions else np.zeros(1)
    return {"map": name, "planner": planner, "starts": starts, "termination": m["termination"],
            "stuck_reason": m.get("stuck_reason"), "simulated_s": m["exploration_time_s"], "T90_s": m["T90_s"],
            "T99_s": m["T99_s"], "path_length_total_m": m["path_length_total_m"],
            "time_breakdown_mean_s": m["time_breakdown_mean_s"], "wall_s": round(wall, 2),
            "real_time_factor": round(m["exploration_time_s"] / wall, 3) if wall else None,
            "explored_fraction": m["explored_fraction"], "explored_fraction_reachable": m["explored_fraction_reachable"],
            "robot_obstacle_collisions": m["robot_obstacle_collisions"],
            "robot_robot_collisions": m["robot_robot_collisions"], "min_separation_inf_m": m["min_separation_inf_m"],
            "decisions": len(decisions),
            "decision_s": {"median": round(float(np.median(d)), 4), "p90": round(float(np.percentile(d, 90)), 4),
                           "max": round(float(d.max()), 4), "total": round(float(d.sum()), 3)},
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)}


def compare(sym, front) -> dict | None:
    """Symbolic against frontier on one map: each of exploration time, T90 and T99 at most frontier's (a
    threshold never reached counts as infinitely late), and the path at most 1.25 times frontier's."""
    if not sym or not front or "error" in sym or "error" in front:
        return None

    def late(r, key):
        return float("inf") if r[key] is None else r[key]

    out = {f"{k}<=frontier": late(sym, k) <= late(front, k) for k in ("simulated_s", "T90_s", "T99_s")}
    out["path<=1.25x"] = sym["path_length_total_m"] <= 1.25 * front["path_length_total_m"]
    out["path_ratio"] = round(sym["path_length_total_m"] / front["path_length_total_m"], 3)
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--max-time", type=float, default=1800.0)
    parser.add_argument("--maps", default=",".join(MAPS))
    parser.add_argument("--planners", default="symbolic,frontier")
    parser.add_argument("--jobs", type=int, default=1, help="episodes run at once (each is one process)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--planner", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(run_one(args.child, args.planner, args.max_time, Path(args.out))))
        return
    names = [(m, p) for m in args.maps.split(",") for p in args.planners.split(",")]
    started = time.perf_counter()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        running = {}
        pending = list(names)
        while pending or running:
            while pending and len(running) < args.jobs:  # each episode in its own process, --jobs at a time
                name = pending.pop(0)
                tag = "-".join(name)
                logs = (open(Path(tmp) / f"{tag}.out", "w"), open(Path(tmp) / f"{tag}.err", "w"))
                running[name] = (subprocess.Popen([sys.executable, __file__, "--child", name[0], "--planner", name[1],
                                                   "--out", str(Path(tmp) / tag), "--max-time", str(args.max_time)],
                                                  stdout=logs[0], stderr=logs[1], text=True), logs)
            done = [name for name, (proc, _) in running.items() if proc.poll() is not None]
            if not done:
                time.sleep(1.0)
                continue
            for name in done:
                proc, logs = running.pop(name)
                for f in logs:
                    f.close()
                stdout = (Path(tmp) / f"{'-'.join(name)}.out").read_text()
                stderr = (Path(tmp) / f"{'-'.join(name)}.err").read_text()
                if proc.returncode != 0:
                    r = {"map": name[0], "planner": name[1], "error": stderr.strip().splitlines()[-1:]}
                else:
                    r = json.loads(stdout.strip().splitlines()[-1])
                if "error" not in r and r["planner"] == "symbolic":  # the symbolic planner's own targets
                    r["targets_met"] = {"real_time_factor>=2": r["real_time_factor"] >= 2,
                                        "explored_reachable>=0.95": r["explored_fraction_reachable"] >= 0.95,
                                        "no_collisions": r["robot_obstacle_collisions"]
                                        + r["robot_robot_collisions"] == 0,
                                        "peak_rss<=1GB": r["peak_rss_mb"] <= 1024}
                results[name] = r
                print(json.dumps(r), file=sys.stderr)
    episodes = [results[name] for name in names]
    comparison = {m: compare(results.get((m, "symbolic")), results.get((m, "frontier")))
                  for m in args.maps.split(",")}
    out = ROOT / "bench" / "results" / "explore_large.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "explore_large", "team": str(TEAM.relative_to(ROOT)),
                               "machine_cores": os.cpu_count(), "jobs": args.jobs, "max_time_s": args.max_time,
                               "wall_s": round(time.perf_counter() - started, 1), "episodes": episodes,
                               "symbolic_vs_frontier": comparison}, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
