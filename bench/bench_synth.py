"""Benchmark: the whole `symexp synth` process on the reference problem, numba's cache warm.

Reference problem: R1 with all 529 inputs on maps/arena_blocks (6 m x 6 m, 0.1 m walls, blocks
[1.5, 2.0] x [0, 4] and [3.5, 4.0] x [2, 6]), target [5.0, 5.6] x [0.4, 1.0], any heading, at
eta (0.1, 0.1, 2*pi/63) and (0.05, 0.05, 2*pi/63). Targets: 0.8 s / 300 MB and 5 s / 1 GB.
Writes bench/results/synth.json.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

from timed import timed_run

ROOT = Path(__file__).resolve().parents[1]
CASES = [
    {"name": "r1_eta0.1", "eta": "0.1,0.1,0.09973310011396169", "target_s": 0.8, "target_mb": 300},
    {"name": "r1_eta0.05", "eta": "0.05,0.05,0.09973310011396169", "target_s": 5.0, "target_mb": 1024},
]
REPEATS = 3


def run_once(case, out):
    cmd = [sys.executable, "-m", "symexp_cli", "synth", str(ROOT / "maps/arena_blocks/arena_blocks.yaml"),
           "--robot", str(ROOT / "bench/r1_reference.yaml"), "--target", "5.0,5.6,0.4,1.0",
           "--eta", case["eta"], "-o", out, "--overwrite", "--json"]  # the same output every repeat
    return timed_run(cmd)


def main():
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in CASES:
            out = os.path.join(tmp, case["name"] + ".npz")
            run_once(case, out)  # warm numba's cache
            runs = [run_once(case, out) for _ in range(REPEATS)]
            wall = min(r[0] for r in runs)
            rss = max(r[1] for r in runs)
            stats = runs[0][2]
            results.append({
                "case": case["name"], "process_wall_s": round(wall, 3), "peak_rss_mb": round(rss, 1),
                "target_s": case["target_s"], "target_mb": case["target_mb"],
                "meets_target": wall <= case["target_s"] and rss <= case["target_mb"],
                "cells": stats["cells"], "winning_cells": stats["winning_cells"],
                "inputs": stats["inputs"], "inputs_after_pruning": stats["inputs_after_pruning"],
                "inputs_after_pruning_per_heading": stats["inputs_after_pruning_per_heading"],
                "abstraction_s": stats["abstraction_s"], "synthesis_s": stats["synthesis_s"],
            })
            print(json.dumps(results[-1]), file=sys.stderr)
    out = ROOT / "bench" / "results" / "synth.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "synth", "machine_cpus": os.cpu_count(), "results": results}, indent=2) + "\n")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
