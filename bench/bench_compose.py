"""Benchmark: the whole `symexp compose` process (numba's cache warm), coordination by reservations (the
default), against the paper's composition where it is asked for (``"paper": True``, cut at 60 s).

The paper's robots (R1 unicycle at eta 0.05, R2/R3 omni at 0.1), d_ij = r_i + r_j + 0.1, controllers from
`symexp synth --start` (local windows):

* corridor_swap: R1 and R2 swap the ends of a straight 1.4 m x 6 m corridor (target <= 5 s);
* corridor_three_crossing: the same while R3 comes down from a hall and crosses the corridor (<= 10 s);
* three_in_a_row: maps/arena_rooms, three robots in a row 0.5 m apart (the paper sweep's "west" start),
  going north side by side (<= 10 s). The starts sit 5 cm off the 0.1 m cell boundaries: a
  start exactly on one may round to either cell, and two cells 0.3 m apart cannot be certified d_ij apart;
* two_crossing, three_far: maps/arena_blocks, a crossing and three robots far apart.

Every composed file is re-checked by `symexp verify --team`. Writes bench/results/compose.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timed import timed_run

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BLOCKS = ROOT / "maps/arena_blocks/arena_blocks.yaml"
LSE = ROOT / "maps/lse_arena/lse_arena.yaml"
ROBOTS = {"R1": "r1_unicycle", "R2": "r2_omni", "R3": "r3_omni"}
CORRIDOR = "corridor"  # generated: a straight 1.4 m x 6 m corridor (see corridor_map)
HALL = "corridor_hall"  # the corridor with a 1.2 m x 2 m hall opening north of its middle
ROOMS = ROOT / "maps/arena_rooms/arena_rooms.yaml"
CASES = [
    {"name": "corridor_swap", "map": CORRIDOR, "robots": {"R1": ((5.5, 5.9, 0.7, 1.1), (0.6, 0.9, 0.0)),
                                                          "R2": ((0.5, 0.9, 0.7, 1.1), (5.8, 0.9))},
     "target_s": 5.0, "target_mb": 2048, "paper": True},
    {"name": "corridor_three_crossing", "map": HALL, "robots": {"R1": ((5.5, 5.9, 0.7, 1.1), (0.6, 0.9, 0.0)),
                                                                "R2": ((0.5, 0.9, 0.7, 1.1), (5.8, 0.9)),
                                                                "R3": ((3.0, 3.3, 0.3, 0.6), (3.2, 2.9))},
     "target_s": 10.0, "target_mb": 2048},
    {"name": "three_in_a_row", "map": ROOMS, "robots": {"R1": ((0.35, 0.65, 1.85, 2.15), (0.45, 0.5, 0.0)),
                                                        "R2": ((0.85, 1.15, 1.85, 2.15), (0.95, 0.5)),
                                                        "R3": ((1.35, 1.65, 1.85, 2.15), (1.45, 0.5))},
     "target_s": 10.0, "target_mb": 2048},
    {"name": "two_crossing", "map": BLOCKS, "robots": {"R1": ((5.0, 5.6, 0.4, 1.0), (2.6, 1.5, 0.0)),
                                                       "R2": ((4.85, 5.15, 4.0, 4.3), (4.5, 0.5))},
     "target_s": 10.0, "target_mb": 2048},
    {"name": "three_far", "map": BLOCKS, "robots": {"R1": ((5.0, 5.6, 0.4, 1.0), (5.0, 3.5, -1.5708)),
                                                    "R2": ((0.65, 0.95, 0.65, 0.95), (0.8, 3.0)),
                                                    "R3": ((2.6, 2.9, 5.2, 5.5), (2.75, 3.0))},
     "target_s": 10.0, "target_mb": 2048},
]
PAPER_TIMEOUT_S = 60.0


def corridor_map(path: Path, hall: bool) -> Path:
    """The generated corridor (walls 0.2 m, resolution 0.05 m) as map.npz; ``hall`` opens x 2.6-3.8 north."""
    import numpy as np

    from symexp_cli.maps.map_files import save_npz
    from symexp_cli.maps.occupancy import OccupancyMap

    res, wall, width, length = 0.05, 0.2, 1.4, 6.0
    rows = int(round((width + 2 * wall + (2.0 if hall else 0.0)) / res))
    cols = int(round((length + 2 * wall) / res))
    occ = np.ones((rows, cols), np.int8)
    w = int(round(wall / res))
    occ[w:w + int(round(width / res)), w:cols - w] = 0
    if hall:
        occ[w:rows - w, int(round(2.6 / res)):int(round(3.8 / res))] = 0
    save_npz(OccupancyMap(occ, res, (0.0, 0.0)), path)
    return path


REPEATS = 2


def main():
    import yaml

    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for case in CASES:
            folder = tmp / case["name"]
            folder.mkdir()
            team = {"robots": [{"id": rid, "robot": str(ROOT / "configs/robots" / f"{ROBOTS[rid]}.yaml"),
                                "start": list(start)} for rid, (_, start) in case["robots"].items()],
                    "gamma": 0.5}
            (folder / "team.yaml").write_text(yaml.safe_dump(team))
            (folder / "poses.json").write_text(json.dumps({rid: list(start)
                                                           for rid, (_, start) in case["robots"].items()}))
            synth_s, synth_wall = 0.0, 0.0
            ctrls = []
            if case["map"] in (CORRIDOR, HALL):
                case["map"] = corridor_map(folder / "map.npz", case["map"] == HALL)
            for rid, (box, start) in case["robots"].items():
                out = folder / f"{rid}.npz"
                robot = str(ROOT / "configs/robots" / f"{ROBOTS[rid]}.yaml")
                wall, _, stats = timed_run([sys.executable, "-m", "symexp_cli", "synth", str(case["map"]), "--robot",
                                            robot, "--target", ",".join(str(b) for b in box), "--start",
                                            ",".join(str(v) for v in start), "-o", str(out), "--json"])
                synth_s += stats["abstraction_s"] + stats["synthesis_s"]
                synth_wall += wall
                ctrls.append(str(out))
            cmd = [sys.executable, "-m", "symexp_cli", "compose", *ctrls, "--team", str(folder / "team.yaml"),
                   "--poses", str(folder / "poses.json"), "--map", str(case["map"]), "--overwrite",
                   "-o", str(folder / "joint.npz"), "--json"]  # the same output every repeat
            try:
                timed_run(cmd)  # warm numba's cache
            except SystemExit as exc:  # no joint strategy: recorded, not hidden
                results.append({"case": case["name"], "robots": list(case["robots"]), "meets_target": False,
                                "failed": str(exc).strip().splitlines()[-1][:400]})
                print(json.dumps(results[-1]), file=sys.stderr)
                continue
            runs = [timed_run(cmd) for _ in range(REPEATS)]
            wall = min(r[0] for r in runs)
            rss = max(r[1] for r in runs)
            stats = runs[0][2]
            verify_wall, _, verdict = timed_run([sys.executable, "-m", "symexp_cli", "verify",
                                                 str(folder / "joint.npz"), "--map", str(case["map"]), "--team",
                                                 str(folder / "team.yaml"), "--json"])
            meets = wall <= case["target_s"] and rss <= case["target_mb"] and verdict["ok"]
            entry = {"case": case["name"], "map": Path(case["map"]).parent.name if case["map"] != folder / "map.npz"
                     else "generated corridor", "robots": list(case["robots"]), "coordination": "reservations",
                     "process_wall_s": round(wall, 3), "compose_s": stats["compose_s"], "peak_rss_mb": round(rss, 1),
                     "target_s": case["target_s"], "target_mb": case["target_mb"], "meets_target": bool(meets),
                     "order": stats["order"], "modes": stats["modes"], "horizons": stats["horizons"],
                     "rows": stats["rows"], "orders_tried": stats["attempts"],
                     "per_robot_synthesis_s": round(synth_s, 3), "per_robot_synth_process_s": round(synth_wall, 3),
                     "verify_process_s": round(verify_wall, 3), "verified": bool(verdict["ok"])}
            if case.get("paper"):
                t0 = time.perf_counter()
                try:
                    proc = subprocess.run(cmd[:-3] + ["--coordination", "paper", "-o", str(folder / "paper.npz"),
                                                      "--json"], capture_output=True, text=True,
                                          timeout=PAPER_TIMEOUT_S)
                    entry["paper"] = {"exit": proc.returncode, "wall_s": round(time.perf_counter() - t0, 2),
                                      "message": (proc.stderr.strip().splitlines() or [""])[-1][:300]}
                except subprocess.TimeoutExpired:
                    entry["paper"] = {"exit": None, "wall_s": PAPER_TIMEOUT_S,
                                      "message": f"no joint controller within {PAPER_TIMEOUT_S:g} s (stopped)"}
            results.append(entry)
            print(json.dumps(results[-1]), file=sys.stderr)
    out = ROOT / "bench" / "results" / "compose.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "compose", "machine_cpus": os.cpu_count(), "results": results},
                              indent=2) + "\n")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
