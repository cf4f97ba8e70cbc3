"""Benchmark: the whole `symexp compose` process (numba's cache warm) on robots crossing in a bundled arena.

maps/arena_blocks (6 m x 6 m), the paper's robots at eta 0.1 (R1 at 2*pi/63), d_ij = r_i + r_j + 0.1,
gamma 0.5, targets as the per-robot controllers of `symexp synth`:

* two_crossing: R1 (unicycle) drives east along the bottom, R2 (omni) goes north across its path;
* three_crossing: the same plus R3 (omni), which must pass R2's target before R2 gets there;
* three_far: three robots in different strips, far apart: no joint game at all;
* two_x_waiting: maps/lse_arena, two omni robots in an X in its 1.3 m high south room: progress alone admits
  no joint strategy, one robot has to wait (the widest move set of ``composition.MOVE_LEVELS``).

Targets: three robots in at most 10 s and 2 GB on the 2-core reference machine; the far-apart round costs
no more than synthesizing the per-robot controllers. Writes bench/results/compose.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = ROOT / "maps/arena_blocks/arena_blocks.yaml"
LSE = ROOT / "maps/lse_arena/lse_arena.yaml"
ROBOTS = {"R1": "r1_unicycle", "R2": "r2_omni", "R3": "r3_omni"}
CASES = [
    {"name": "two_crossing", "map": BLOCKS, "robots": {"R1": ((5.0, 5.6, 0.4, 1.0), (2.6, 1.5, 0.0)),
                                        "R2": ((4.85, 5.15, 4.0, 4.3), (4.5, 0.5))},
     "target_s": 10.0, "target_mb": 2048},
    {"name": "three_crossing", "map": BLOCKS, "robots": {"R1": ((5.0, 5.6, 0.4, 1.0), (2.6, 1.5, 0.0)),
                                          "R2": ((4.85, 5.15, 4.0, 4.3), (4.5, 0.5)),
                                          "R3": ((4.35, 4.65, 5.2, 5.5), (5.4, 3.0))},
     "target_s": 10.0, "target_mb": 2048},
    {"name": "three_far", "map": BLOCKS, "robots": {"R1": ((5.0, 5.6, 0.4, 1.0), (5.0, 3.5, -1.5708)),
                                     "R2": ((0.65, 0.95, 0.65, 0.95), (0.8, 3.0)),
                                     "R3": ((2.6, 2.9, 5.2, 5.5), (2.75, 3.0))},
     "target_s": 10.0, "target_mb": 2048, "at_most_synthesis": True},
    {"name": "two_x_waiting", "map": LSE, "robots": {"R2": ((3.35, 3.65, 1.05, 1.35), (0.4, 0.35)),
                                                      "R3": ((3.35, 3.65, 0.25, 0.55), (0.4, 1.2))},
     "target_s": 10.0, "target_mb": 2048},
]
REPEATS = 2


def run(cmd):
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    stdout, stderr = proc.stdout.read(), proc.stderr.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"benchmark run failed: {' '.join(cmd)}\n{stderr}")
    return wall, usage.ru_maxrss / 1024.0, json.loads(stdout.strip().splitlines()[-1])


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
            for rid, (box, _) in case["robots"].items():
                out = folder / f"{rid}.npz"
                wall, _, stats = run([sys.executable, "-m", "symexp_cli", "synth", str(case["map"]), "--robot",
                                      str(ROOT / "configs/robots" / f"{ROBOTS[rid]}.yaml"), "--target",
                                      ",".join(str(b) for b in box), "-o", str(out), "--json"])
                synth_s += stats["abstraction_s"] + stats["synthesis_s"]
                synth_wall += wall
                ctrls.append(str(out))
            cmd = [sys.executable, "-m", "symexp_cli", "compose", *ctrls, "--team", str(folder / "team.yaml"),
                   "--poses", str(folder / "poses.json"), "--map", str(case["map"]), "-o", str(folder / "joint.npz"),
                   "--json"]
            run(cmd)  # warm numba's cache
            runs = [run(cmd) for _ in range(REPEATS)]
            wall = min(r[0] for r in runs)
            rss = max(r[1] for r in runs)
            stats = runs[0][2]
            verify_wall, _, verdict = run([sys.executable, "-m", "symexp_cli", "verify", str(folder / "joint.npz"),
                                           "--map", str(case["map"]), "--team", str(folder / "team.yaml"),
                                           "--json"])
            meets = wall <= case["target_s"] and rss <= case["target_mb"]
            if case.get("at_most_synthesis"):
                meets = meets and stats["compose_s"] <= synth_s
            results.append({
                "case": case["name"], "map": case["map"].parent.name, "robots": list(case["robots"]),
                "process_wall_s": round(wall, 3),
                "compose_s": stats["compose_s"], "peak_rss_mb": round(rss, 1), "target_s": case["target_s"],
                "target_mb": case["target_mb"], "meets_target": bool(meets), "groups": stats["groups"],
                "explored_states": stats["explored_states"], "stored_states": stats["stored_states"],
                "start_value": stats["start_value"], "waiting": stats["wait"], "joint": stats["joint"],
                "per_robot_synthesis_s": round(synth_s, 3), "per_robot_synth_process_s": round(synth_wall, 3),
                "verify_process_s": round(verify_wall, 3), "verified": bool(verdict["ok"]),
            })
            print(json.dumps(results[-1]), file=sys.stderr)
    out = ROOT / "bench" / "results" / "compose.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "compose", "machine_cpus": os.cpu_count(), "results": results},
                              indent=2) + "\n")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
