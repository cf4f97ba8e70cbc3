"""Benchmark: wall time per simulated second of `symexp simulate` for each baseline, numba's cache warm.

Case: maps/arena_rooms (5 m x 4 m, three rooms) with configs/teams/paper3.yaml (R1 unicycle, R2 and R3
omni), seeds 0-4, each episode run to its end (complete / stalled / max_time, at most 600 s simulated).
Reported per planner: total wall seconds over total simulated seconds, split into the planner's share
(``planning_wall_s``) and the rest (dynamics, contacts, monitor, lidar, merging, writing the folder).
Writes bench/results/simulate.json.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from symexp_cli.maps.map_files import load_map  # noqa: E402
from symexp_cli.robots.team import load_team  # noqa: E402
from symexp_cli.sim.episode import run_episode  # noqa: E402
from symexp_cli.sim.episode_files import prepare_episode_dir  # noqa: E402

WORLD = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
TEAM = ROOT / "configs" / "teams" / "paper3.yaml"
PLANNERS = ("symbolic", "frontier", "rrt")
SEEDS = range(5)
MAX_TIME_S = 600.0


def main():
    world = load_map(WORLD)
    team = load_team(TEAM)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for planner in PLANNERS:
            run_episode(world, team, planner, prepare_episode_dir(Path(tmp) / f"warm_{planner}"), seed=99,
                        max_time=30.0)  # compile / load numba's cache
            wall = sim_s = plan_s = synth_s = 0.0
            slowest_round = 0.0
            episodes = []
            for seed in SEEDS:
                t0 = time.perf_counter()
                ep = run_episode(world, team, planner, prepare_episode_dir(Path(tmp) / f"{planner}_{seed}"),
                                 seed=seed, max_time=MAX_TIME_S, world_path=WORLD)
                dt = time.perf_counter() - t0
                m = ep["metrics"]
                wall += dt
                sim_s += m["exploration_time_s"]
                plan_s += ep["timing"]["planning_wall_s"]
                if planner == "symbolic":
                    synth_s += sum(m["synthesis_s"])
                    slowest_round = max([slowest_round] + m["synthesis_s"])
                episodes.append({"seed": seed, "termination": m["termination"],
                                 "exploration_time_s": m["exploration_time_s"], "wall_s": round(dt, 4),
                                 "explored_fraction": m["explored_fraction"],
                                 "robot_obstacle_collisions": m["robot_obstacle_collisions"],
                                 "robot_robot_collisions": m["robot_robot_collisions"]})
            results.append({
                "planner": planner, "world": str(WORLD.relative_to(ROOT)), "team": str(TEAM.relative_to(ROOT)),
                "episodes": len(episodes), "simulated_s": sim_s, "wall_s": round(wall, 4),
                "wall_per_simulated_s": round(wall / sim_s, 6),
                "planner_wall_per_simulated_s": round(plan_s / sim_s, 6),
                "simulator_wall_per_simulated_s": round((wall - plan_s) / sim_s, 6),
                "synthesis_share_of_wall": round(synth_s / wall, 4) if synth_s else None,
                "slowest_round_synthesis_s": round(slowest_round, 4) if synth_s else None,
                "target_symbolic_episode_s": 120.0 if planner == "symbolic" else None,
                "slowest_episode_wall_s": max(e["wall_s"] for e in episodes),
                "per_episode": episodes,
            })
            print(json.dumps({k: v for k, v in results[-1].items() if k != "per_episode"}), file=sys.stderr)
    out = ROOT / "bench" / "results" / "simulate.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "simulate", "cpu_count": os.cpu_count(), "results": results},
                              indent=2) + "\n")


if __name__ == "__main__":
    main()
