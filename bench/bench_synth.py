"""Benchmark: the whole `symexp synth` process on the reference problem, and what a process pays to start.

Reference problem: R1 with all 529 inputs on maps/arena_blocks (6 m x 6 m, 0.1 m walls, blocks
[1.5, 2.0] x [0, 4] and [3.5, 4.0] x [2, 6]), target [5.0, 5.6] x [0.4, 1.0], any heading, at
eta (0.1, 0.1, 2*pi/63) and (0.05, 0.05, 2*pi/63). Targets (issue 25): at eta 0.1 the process in at most
0.8 s and abstraction plus synthesis in at most 0.4 s, 300 MB; at eta 0.05 5 s, 1 GB; `symexp --help` under
0.3 s; a first run after `make` (`symexp warmup` into an empty NUMBA_CACHE_DIR) no slower than a warm one.

Each figure is the median of REPEATS runs (wall, and each part of synth's --json: startup_s, read_s,
abstraction_s, synthesis_s, write_s). The runs use numba caches in a temporary folder: ``after_warmup`` (after
`symexp warmup --force`, as `make` leaves the installation: the kernels compiled ahead of time, numba's own
cache empty; ``first_run_after_warmup`` is its first run) and ``numba_cache_only`` (``SYMEXP_NO_AOT=1``: the
njit kernels from numba's cache, warmed by one cold run, ``cold_first_run_s``).

``localization`` (issue 22: synthesis with the error bound costs at most 1.5x the time of zero error): the eta
0.1 problem for a robot with localization [0.05, 0.05, 0.05] and its rate bound (bench/
r1_reference_localization.yaml), and with a 0.02 rad heading bound, each against the zero-error run: the
ratio of abstraction plus synthesis, and the winning cells of both (the error shrinks the winning domain).
Writes bench/results/synth.json.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timed import timed_run

ROOT = Path(__file__).resolve().parents[1]
CASES = [
    {"name": "r1_eta0.1", "eta": "0.1,0.1,0.09973310011396169", "target_s": 0.8, "target_compute_s": 0.4,
     "target_mb": 300},
    {"name": "r1_eta0.05", "eta": "0.05,0.05,0.09973310011396169", "target_s": 5.0, "target_compute_s": None,
     "target_mb": 1024},
]
PARTS = ("startup_s", "read_s", "abstraction_s", "synthesis_s", "write_s")
REPEATS = 5
HELP_TARGET_S = 0.3


def symexp(*args) -> list[str]:
    return [sys.executable, "-m", "symexp_cli", *args]


LOCALIZED = ROOT / "bench/r1_reference_localization.yaml"
LOCALIZATION_CASES = {"issue_bound": [0.05, 0.05, 0.05], "heading_0.02": [0.05, 0.05, 0.02]}
LOCALIZATION_TARGET_RATIO = 1.5


def synth(case, out, cache, aot=True, robot=ROOT / "bench/r1_reference.yaml"):
    os.environ["NUMBA_CACHE_DIR"] = cache
    os.environ["SYMEXP_NO_AOT"] = "" if aot else "1"
    return timed_run(symexp("synth", str(ROOT / "maps/arena_blocks/arena_blocks.yaml"), "--robot",
                            str(robot), "--target", "5.0,5.6,0.4,1.0", "--eta", case["eta"],
                            "-o", out, "--overwrite", "--json"))  # the same output every run


def summary(runs) -> dict:
    """Medians of the runs' wall time and parts; the largest peak RSS."""
    out = {"process_wall_s": round(statistics.median(r[0] for r in runs), 3),
           "peak_rss_mb": round(max(r[1] for r in runs), 1)}
    for part in PARTS:
        out[part] = round(statistics.median(r[2][part] for r in runs), 4)
    out["abstraction_plus_synthesis_s"] = round(statistics.median(
        r[2]["abstraction_s"] + r[2]["synthesis_s"] for r in runs), 4)
    return out


def wall(cmd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def localization_costs(tmp, cache, zero) -> dict:
    """The eta 0.1 problem with each localization bound of LOCALIZATION_CASES against ``zero`` (its entry)."""
    text = LOCALIZED.read_text()
    out = {}
    for name, bound in LOCALIZATION_CASES.items():
        robot = Path(tmp) / f"r1_{name}.yaml"
        robot.write_text(text.replace("localization: [0.05, 0.05, 0.05]", f"localization: {bound}"))
        runs = [synth(CASES[0], os.path.join(tmp, "loc.npz"), cache, robot=robot) for _ in range(REPEATS)]
        entry = summary(runs)
        entry.update({"localization": bound, "localization_rate": [0.01, 0.01, 0.005],
                      "winning_cells": runs[0][2]["winning_cells"], "winning_cells_zero_error": zero["winning_cells"]})
        entry["time_ratio"] = round(entry["abstraction_plus_synthesis_s"]
                                    / zero["after_warmup"]["abstraction_plus_synthesis_s"], 3)
        entry["meets_target"] = entry["time_ratio"] <= LOCALIZATION_TARGET_RATIO
        out[name] = entry
        print("localization", name, json.dumps(entry), file=sys.stderr)
    return out


def main():
    load_before = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        warm, cold = os.path.join(tmp, "after_warmup"), os.path.join(tmp, "numba_cache_only")
        os.environ["NUMBA_CACHE_DIR"] = warm
        warmup_s = wall(symexp("warmup", "--force", "-q"))
        for case in CASES:
            out = os.path.join(tmp, case["name"] + ".npz")
            first = synth(case, out, warm)  # the first run after `make`
            runs = [synth(case, out, warm) for _ in range(REPEATS)]
            stats = runs[0][2]
            entry = {"after_warmup": summary(runs), "first_run_after_warmup": summary([first])}
            entry.update({
                "target_s": case["target_s"], "target_compute_s": case["target_compute_s"],
                "target_mb": case["target_mb"],
                "cells": stats["cells"], "winning_cells": stats["winning_cells"], "inputs": stats["inputs"],
                "inputs_after_pruning": stats["inputs_after_pruning"],
                "inputs_after_pruning_per_heading": stats["inputs_after_pruning_per_heading"],
            })
            cold_first = synth(case, out, cold, aot=False)  # compiles the njit kernels into an empty cache
            entry["numba_cache_only"] = summary([synth(case, out, cold, aot=False) for _ in range(REPEATS)])
            entry["numba_cache_only"]["cold_first_run_s"] = round(cold_first[0], 3)
            ok, first = entry["after_warmup"], entry["first_run_after_warmup"]
            compute = case["target_compute_s"]
            compute_ok = compute is None or ok["abstraction_plus_synthesis_s"] <= compute
            entry["meets_target"] = (ok["process_wall_s"] <= case["target_s"] and ok["peak_rss_mb"] <= case["target_mb"]
                                     and compute_ok and first["process_wall_s"] <= 1.1 * ok["process_wall_s"])
            results[case["name"]] = entry
            print(case["name"], json.dumps(entry), file=sys.stderr)
        localization = localization_costs(tmp, warm, results["r1_eta0.1"])
        os.environ["NUMBA_CACHE_DIR"], os.environ["SYMEXP_NO_AOT"] = warm, ""
        help_s = statistics.median(wall(symexp("--help")) for _ in range(REPEATS))
    out = ROOT / "bench" / "results" / "synth.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "benchmark": "synth", "machine_cpus": os.cpu_count(), "repeats": REPEATS, "statistic": "median",
        # the 1-minute load average before and after: on a shared machine the medians are only as good as it
        "load_average": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "warmup_s": round(warmup_s, 2),
        "help_s": round(help_s, 3), "help_target_s": HELP_TARGET_S, "help_meets_target": help_s < HELP_TARGET_S,
        "results": results, "localization": localization}, indent=2) + "\n")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
