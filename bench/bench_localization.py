"""Benchmark: exploration certified for robots that act on pose estimates (issue 22).

The paper team (configs/teams/paper3.yaml) with every robot's `localization` set to [0.05, 0.05, 0.05]
(m, m, rad), optionally with `localization_rate` [0.01, 0.01, 0.005] (m/s, m/s, rad/s; --rate), estimates at
the bound (`--localization extreme`) and disturbances at theirs (`--disturbance extreme`), on the three arenas
and maps/aws_bookstore, seeds 0..N-1 with seeded automatic starts; and the same episodes without the error, for
the cost. Per episode: collisions (robot-obstacle, robot-robot, on the true poses), the smallest true
inf-norm separation against d_ij, the explored share of the reachable area, termination, exploration time,
planning time, and (with --verify) `symexp verify` of every decision folder against the team's specification.
Writes bench/results/localization.json.

    python bench/bench_localization.py --seeds 20 --jobs 2 [--rate] [--verify] [--maps arena_rooms,...]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
MAPS = {"arena_rooms": "maps/arena_rooms/arena_rooms.yaml", "arena_corridor": "maps/arena_corridor/arena_corridor.yaml",
        "arena_blocks": "maps/arena_blocks/arena_blocks.yaml", "aws_bookstore": "maps/aws_bookstore/map.yaml"}
ERROR = [0.05, 0.05, 0.05]
RATE = [0.01, 0.01, 0.005]
MAX_TIME = {"aws_bookstore": 1800.0}


def team_file(folder: Path, error, rate) -> Path:
    """paper3 with the localization bound (and rate) in every robot's file, written under ``folder``."""
    team = yaml.safe_load((ROOT / "configs/teams/paper3.yaml").read_text())
    for entry in team["robots"]:
        robot = yaml.safe_load((ROOT / "configs/teams" / entry["robot"]).resolve().read_text())
        robot["localization"] = list(error)
        if rate is not None:
            robot["localization_rate"] = list(rate)
        path = folder / f"{entry['id']}.yaml"
        path.write_text(yaml.safe_dump(robot))
        entry["robot"] = path.name
    out = folder / "team.yaml"
    out.write_text(yaml.safe_dump(team))
    return out


def episode(args):
    """One episode in a spawned worker: its metrics and, with ``verify``, every decision's verdict."""
    map_name, seed, team_path, mode, verify, out = args
    sys.path.insert(0, str(ROOT))
    from click.testing import CliRunner

    from symexp_cli.cli import main
    from symexp_cli.experiments.planners import get_planner
    from symexp_cli.maps.map_files import load_map
    from symexp_cli.robots.team import load_team
    from symexp_cli.sim.episode import run_episode
    from symexp_cli.sim.starts import auto_starts

    world = load_map(ROOT / MAPS[map_name])
    team = load_team(team_path)
    starts = auto_starts(world, team, seed)
    t0 = time.perf_counter()
    ep = run_episode(world, team, get_planner("symbolic"), out, seed=seed, starts=starts,
                     max_time=MAX_TIME.get(map_name, 900.0), disturbance="extreme", localization=mode,
                     world_path=ROOT / MAPS[map_name])
    wall = time.perf_counter() - t0
    m = ep["metrics"]
    d_min = min(ep["inputs"]["team"]["d_ij"].values())
    row = {"map": map_name, "seed": seed, "termination": m["termination"], "exploration_time_s": m["exploration_time_s"],
           "explored_fraction_reachable": m["explored_fraction_reachable"],
           "robot_obstacle_collisions": m["robot_obstacle_collisions"], "robot_robot_collisions": m["robot_robot_collisions"],
           "min_separation_inf_m": m["min_separation_inf_m"], "d_ij_min": d_min,
           "planning_s_total": round(sum(m.get("planning_s") or []), 3), "wall_s": round(wall, 2),
           "path_length_total_m": m.get("path_length_total_m")}
    if verify:
        runner = CliRunner()
        failures, count = [], 0
        for folder in sorted((Path(out) / "decisions").iterdir()) if (Path(out) / "decisions").is_dir() else []:
            count += 1
            res = runner.invoke(main, ["-q", "verify", str(folder / "joint.npz"), "--map", str(folder / "map.npz"),
                                       "--team", str(team_path)])
            if res.exit_code != 0:
                failures.append({"decision": folder.name, "output": res.output.strip()[:300]})
        row["decisions_verified"] = count
        row["decision_failures"] = failures
    return row


def summarize(rows):
    out = {}
    for name in sorted({r["map"] for r in rows}):
        rs = [r for r in rows if r["map"] == name]
        out[name] = {
            "episodes": len(rs), "complete": sum(r["termination"] == "complete" for r in rs),
            "collisions": sum(r["robot_obstacle_collisions"] + r["robot_robot_collisions"] for r in rs),
            "min_separation_inf_m": min((r["min_separation_inf_m"] for r in rs if r["min_separation_inf_m"] is not None),
                                        default=None),
            "d_ij_min": min(r["d_ij_min"] for r in rs),
            "explored_reachable_min": min(r["explored_fraction_reachable"] for r in rs),
            "exploration_time_mean_s": round(sum(r["exploration_time_s"] for r in rs) / len(rs), 2),
            "planning_s_mean": round(sum(r["planning_s_total"] for r in rs) / len(rs), 2),
            "decision_failures": sum(len(r.get("decision_failures", [])) for r in rs),
        }
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--rate", action="store_true", help="also bound the error's rate (localization_rate)")
    ap.add_argument("--verify", action="store_true", help="verify every decision folder")
    ap.add_argument("--maps", default=",".join(MAPS))
    ap.add_argument("--no-baseline", action="store_true", help="skip the episodes without localization error")
    opts = ap.parse_args()
    names = [m for m in opts.maps.split(",") if m]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        variants = {"error": team_file(tmp, ERROR, RATE if opts.rate else None)}
        if not opts.no_baseline:
            (tmp / "exact").mkdir()
            variants["exact"] = team_file(tmp / "exact", [0.0, 0.0, 0.0], None)
        tasks = [(m, s, str(path), "extreme", opts.verify and v == "error", str(tmp / f"{v}_{m}_{s}"))
                 for v, path in variants.items() for m in names for s in range(opts.seeds)]
        labels = [v for v in variants for _ in names for _ in range(opts.seeds)]
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=opts.jobs, mp_context=ctx) as pool:
            rows = list(pool.map(episode, tasks))
    result = {"benchmark": "localization", "error": ERROR, "rate": RATE if opts.rate else None,
              "localization_mode": "extreme", "disturbance": "extreme", "seeds": opts.seeds, "jobs": opts.jobs,
              "machine_cpus": os.cpu_count(), "wall_s": round(time.perf_counter() - t0, 1)}
    for v in dict.fromkeys(labels):
        vrows = [r for r, lab in zip(rows, labels) if lab == v]
        result[v] = {"summary": summarize(vrows), "episodes": vrows}
    out = ROOT / "bench" / "results" / ("localization_rate.json" if opts.rate else "localization.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v["summary"] for k, v in result.items() if isinstance(v, dict) and "summary" in v}, indent=2),
          file=sys.stderr)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
