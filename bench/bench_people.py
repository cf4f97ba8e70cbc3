"""Benchmark: exploration among moving people (issue 24).

The paper team with the TurtleBot3's LDS-01 lidar (3.5 m, configs/teams/demo3.yaml) on maps/aws_bookstore
(seeded automatic starts) and on a generated map of two 5.8 m x 4.8 m rooms joined by a corridor 1.6 m wide and
2.2 m long (``corridor_map``; the robots start in the west room, so they must pass the corridor),
with 3 and with 8 people wandering the whole map (``region`` = its free bounding box) at speeds drawn
uniformly in [0.5, 1.0] m/s from the seed, and the same episodes without people (the cost in exploration
time), for the symbolic planner (``symbolic``: without a people assumption; ``symbolic+seen`` and
``symbolic+unobserved``: the team file's ``people: {max_speed: 1.0, radius: 0.25, assume: ...}``, README
"People") and the frontier baseline; the people-aware planners' cost is measured against ``symbolic``'s
episodes without people. Per episode: robot-caused and all robot-person
contacts, robot-robot and robot-obstacle contacts, termination (a planner failure is recorded as
``failed: ...``: before issue 24's item 3 the symbolic planner ignores people, and a robot a person stopped
is off its plan's tube, which the planner reports as a failure or a ValueError), exploration time, the explored share of the reachable area, and the check that the
final merged map has no occupied cell where the true map is free. Writes bench/results/people.json.

    python bench/bench_people.py --seeds 20 [--jobs 2] [--maps aws_bookstore,corridor]
        [--planners symbolic,symbolic+seen,symbolic+unobserved,frontier] [--people 0,3,8] [--max-time 900]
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

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
MAPS = {"aws_bookstore": ROOT / "maps/aws_bookstore/map.yaml", "corridor": None}
TEAM = ROOT / "configs/teams/demo3.yaml"
CORRIDOR_STARTS = {"R1": [1.0, 1.0, 0.0], "R2": [1.0, 2.5, 0.0], "R3": [1.0, 4.0, 0.0]}
SPEEDS = (0.5, 1.0)
ASSUMED = {"max_speed": 1.0, "radius": 0.25}  # the people-aware planners' assumption: every person respects it


def corridor_map(folder: Path) -> Path:
    """Two rooms [0.1, 5.9] x [0.1, 4.9] and [8.1, 13.9] x [0.1, 4.9] (m) joined by the corridor
    [5.9, 8.1] x [1.7, 3.3] (1.6 m wide), walls everywhere else, 0.05 m cells; written as a ROS map."""
    sys.path.insert(0, str(ROOT))
    from symexp_cli.maps.occupancy import FREE, OCCUPIED, OccupancyMap
    from symexp_cli.maps.ros_yaml import save_ros_map

    res = 0.05
    occ = np.full((100, 280), OCCUPIED, dtype=np.int8)
    xc = (np.arange(280) + 0.5) * res
    yc = (np.arange(100) + 0.5) * res
    for x0, x1, y0, y1 in ((0.1, 5.9, 0.1, 4.9), (5.9, 8.1, 1.7, 3.3), (8.1, 13.9, 0.1, 4.9)):
        occ[np.ix_((yc >= y0) & (yc <= y1), (xc >= x0) & (xc <= x1))] = FREE
    path = folder / "corridor.yaml"
    save_ros_map(OccupancyMap(occ, res, (0.0, 0.0)), path)
    return path


def people_for(world, count: int, seed: int) -> list:
    """``count`` wanderers over the map's free bounding box, speeds uniform in ``SPEEDS`` from ``seed``."""
    from symexp_cli.maps.occupancy import FREE
    from symexp_cli.sim.people import Person

    rows, cols = np.nonzero(np.asarray(world.occ) == FREE)
    res, (ox, oy) = world.resolution, world.origin
    region = (ox + cols.min() * res, ox + (cols.max() + 1) * res, oy + rows.min() * res, oy + (rows.max() + 1) * res)
    rng = np.random.default_rng([seed, count, 24])
    return [Person(f"P{k + 1}", 0.25, float(rng.uniform(*SPEEDS)), 0.0, region=tuple(float(v) for v in region))
            for k in range(count)]


def episode(args):
    """One episode in a spawned worker: its row (module docstring)."""
    map_name, map_path, planner, count, seed, max_time, out = args
    sys.path.insert(0, str(ROOT))
    from symexp_cli.errors import SymexpFailure
    from symexp_cli.experiments.planners import get_planner
    from symexp_cli.maps.map_files import load_map
    from symexp_cli.maps.occupancy import FREE, OCCUPIED
    from symexp_cli.robots.team import load_team, team_from_dict
    from symexp_cli.sim.episode import run_episode
    from symexp_cli.sim.starts import auto_starts

    world = load_map(map_path)
    team = load_team(TEAM)
    planner, _, assume = planner.partition("+")
    if assume:
        team = team_from_dict({**yaml.safe_load(TEAM.read_text()), "people": {**ASSUMED, "assume": assume}}, TEAM)
    starts = ({k: np.array(v) for k, v in CORRIDOR_STARTS.items()} if map_name == "corridor"
              else auto_starts(world, team, seed))
    people = people_for(world, count, seed)
    row = {"map": map_name, "planner": planner + ("+" + assume if assume else ""), "people": count, "seed": seed,
           "speeds": [round(p.speed, 3) for p in people]}
    t0 = time.perf_counter()
    try:
        ep = run_episode(world, team, get_planner(planner), out, seed=seed, starts=starts, max_time=max_time,
                         world_path=map_path, people=people)
    except (SymexpFailure, ValueError) as exc:  # the symbolic planner off its tube (module docstring)
        row.update({"termination": f"failed: {type(exc).__name__}: {exc}", "wall_s": round(time.perf_counter() - t0, 2)})
        return row
    m = ep["metrics"]
    merged = load_map(Path(out) / "final_map.yaml").occ
    row.update({key: m.get(key) for key in (
        "termination", "exploration_time_s", "explored_fraction_reachable", "robot_caused_person_contacts",
        "robot_person_contacts", "robot_robot_collisions", "robot_obstacle_collisions", "min_person_clearance_m",
        "min_separation_inf_m", "stuck_reason")})
    row["occupied_where_free"] = int(np.count_nonzero((merged == OCCUPIED) & (np.asarray(world.occ) == FREE)))
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return row


def summarize(rows) -> list:
    """Per (map, planner, people): counts summed over the seeds, terminations, mean exploration time, and
    the mean time against the same seeds without people."""
    out = []
    keys = sorted({(r["map"], r["planner"], r["people"]) for r in rows})
    for m, p, n in keys:
        rs = [r for r in rows if (r["map"], r["planner"], r["people"]) == (m, p, n)]
        ok = [r for r in rs if not r["termination"].startswith("failed")]
        entry = {"map": m, "planner": p, "people": n, "episodes": len(rs),
                 "terminations": {t: sum(r["termination"] == t for r in ok) for t in sorted({r["termination"] for r in ok})},
                 "failed": len(rs) - len(ok)}
        for key in ("robot_caused_person_contacts", "robot_person_contacts", "robot_robot_collisions",
                    "robot_obstacle_collisions", "occupied_where_free"):
            entry[key] = sum(r[key] for r in ok)
        if ok:
            entry["exploration_time_mean_s"] = round(float(np.mean([r["exploration_time_s"] for r in ok])), 1)
            entry["explored_reachable_min"] = min(r["explored_fraction_reachable"] for r in ok)
            base = {r["seed"]: r for r in rows if (r["map"], r["planner"].split("+")[0], r["people"]) == (m, p.split("+")[0], 0)
                    and not r["termination"].startswith("failed")}
            pairs = [(r["exploration_time_s"], base[r["seed"]]["exploration_time_s"]) for r in ok if r["seed"] in base]
            if n and pairs:
                entry["time_vs_no_people"] = round(float(np.mean([a for a, _ in pairs]) / np.mean([b for _, b in pairs])), 3)
        out.append(entry)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--maps", default=",".join(MAPS))
    ap.add_argument("--planners", default="symbolic,frontier")
    ap.add_argument("--people", default="0,3,8", help="people counts; 0 gives the episodes without people")
    ap.add_argument("--max-time", type=float, default=900.0, help="simulated seconds per episode at most")
    opts = ap.parse_args()
    names = [m for m in opts.maps.split(",") if m]
    planners = [p for p in opts.planners.split(",") if p]
    counts = [int(c) for c in opts.people.split(",") if c]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        paths = {m: MAPS[m] or corridor_map(tmp) for m in names}
        tasks = [(m, str(paths[m]), p, n, s, opts.max_time, str(tmp / f"{m}_{p.replace('+', '_')}_{n}_{s}"))
                 for m in names for p in planners for n in counts for s in range(opts.seeds)
                 if not (n == 0 and "+" in p)]  # without people the assumption changes nothing but the cost
        ctx = multiprocessing.get_context("spawn")  # fork after numba's threads hangs
        with ProcessPoolExecutor(max_workers=opts.jobs, mp_context=ctx) as pool:
            rows = list(pool.map(episode, tasks))
    result = {"benchmark": "people", "team": str(TEAM.relative_to(ROOT)), "speeds_mps": list(SPEEDS),
              "seeds": opts.seeds, "max_time_s": opts.max_time, "jobs": opts.jobs, "machine_cpus": os.cpu_count(),
              "command": " ".join(["python", "bench/bench_people.py", *sys.argv[1:]]),
              "wall_s": round(time.perf_counter() - t0, 1), "summary": summarize(rows), "episodes": rows}
    out = ROOT / "bench" / "results" / "people.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["summary"], indent=2), file=sys.stderr)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
