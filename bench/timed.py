"""One benchmarked process: wall time, peak memory and the JSON summary line of a `symexp ... --json` run."""

from __future__ import annotations

import json
import os
import subprocess
import time


def timed_run(cmd: list[str]) -> tuple[float, float, dict]:
    """Run ``cmd``; ``(wall seconds, peak RSS MiB of that process, its last stdout line as JSON)``. Exits
    with the command's stderr when it fails."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    stdout, stderr = proc.stdout.read(), proc.stderr.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"benchmark run failed: {' '.join(cmd)}\n{stderr}")
    return wall, usage.ru_maxrss / 1024.0, json.loads(stdout.strip().splitlines()[-1])
