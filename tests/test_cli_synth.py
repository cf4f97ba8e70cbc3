"""`symexp synth` and `symexp verify` as a user runs them: exit codes, messages, files."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = str(ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml")
R1 = str(ROOT / "configs" / "robots" / "r1_unicycle.yaml")
R2 = str(ROOT / "configs" / "robots" / "r2_omni.yaml")
TARGET = "5.0,5.6,0.4,1.0"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_synth_json_summary_and_verify(tmp_path):
    out = tmp_path / "R1.npz"
    result = run("synth", BLOCKS, "--robot", R1, "--target", TARGET, "--start", "0.5,0.5,1.57", "-o", out, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    for key in ("cells", "inputs", "inputs_after_pruning", "winning_cells", "startup_s", "read_s", "domain_s",
                "abstraction_s", "synthesis_s", "write_s", "peak_rss_mb", "start_value"):
        assert key in summary
    assert summary["inputs"] == 529 and summary["inputs_after_pruning"] < 529 * 63
    assert summary["start_value"] > 0
    with np.load(out) as data:
        assert str(data["format"]) == "symexp-controller/2" and len(data["window"]) == 4
        assert json.loads(str(data["model"]))["model"] == "unicycle"
    verified = run("verify", out, "--map", BLOCKS, "--json")
    assert verified.exit_code == 0 and json.loads(verified.stdout)["ok"] is True


def test_start_outside_the_domain_exits_1_without_output(tmp_path):
    out = tmp_path / "R1.npz"
    result = run("synth", BLOCKS, "--robot", R2, "--target", TARGET, "--start", "0.25,1.0", "-o", out)
    assert result.exit_code == 1
    assert "outside the winning domain" in result.stderr
    assert not out.exists()
    result = run("synth", BLOCKS, "--robot", R2, "--target", TARGET, "--start", "1.75,2.0", "-o", out)
    assert result.exit_code == 2 and "start (1.75, 2) is inside an obstacle" in result.stderr  # bad input
    assert not out.exists()


def test_verify_rejects_a_tampered_file_and_a_wrong_map(tmp_path):
    out = tmp_path / "R2.npz"
    assert run("synth", BLOCKS, "--robot", R2, "--target", TARGET, "-o", out).exit_code == 0
    with np.load(out) as data:
        arrays = {k: data[k] for k in data.files}
    value = arrays["value"]
    cell = tuple(np.argwhere(value >= 3)[0])
    value[cell] = 1
    tampered = tmp_path / "tampered.npz"
    np.savez(tampered, **arrays)
    result = run("verify", tampered, "--map", BLOCKS)
    assert result.exit_code == 1 and "cell" in result.stderr
    other = str(ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml")
    result = run("verify", out, "--map", other)
    assert result.exit_code == 1 and "digest" in result.stderr


@pytest.mark.parametrize("args, needle", [
    (["--robot", "missing.yaml", "--target", TARGET], "missing.yaml"),
    (["--robot", R1, "--target", "1,2,3"], "--target"),
    (["--robot", R1, "--target", "2,1,0,1"], "--target"),
    (["--robot", R1], "--target"),
    (["--robot", R1, "--targets", "t.json"], "--id"),
])
def test_bad_usage_exits_2_without_output(tmp_path, args, needle):
    out = tmp_path / "c.npz"
    result = run("synth", BLOCKS, *args, "-o", out)
    assert result.exit_code == 2
    assert needle in result.output + result.stderr
    assert not out.exists()


def test_bad_robot_config_names_file_and_key(tmp_path):
    data = yaml.safe_load(Path(R1).read_text())
    data["inputs"]["v"]["step"] = -0.1
    bad = tmp_path / "bad_robot.yaml"
    bad.write_text(yaml.safe_dump(data))
    result = run("synth", BLOCKS, "--robot", bad, "--target", TARGET, "-o", tmp_path / "c.npz")
    assert result.exit_code == 2
    assert str(bad) in result.stderr and "inputs.v" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_targets_file_with_another_maps_digest_is_refused(tmp_path):
    targets = tmp_path / "targets.json"
    targets.write_text(json.dumps({"map_digest": "0" * 64, "robots": {"R1": [
        {"rank": 1, "center": [5.3, 0.7], "T": [[5.0, 0.4], [5.6, 1.0]]}]}}))
    result = run("synth", BLOCKS, "--robot", R1, "--targets", targets, "--id", "R1", "-o", tmp_path / "c.npz")
    assert result.exit_code == 2 and "digest" in result.stderr


def test_verify_bad_files_exit_2(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    assert run("verify", junk, "--map", BLOCKS).exit_code == 2
    assert run("verify", tmp_path / "none.npz", "--map", BLOCKS).exit_code == 2


def test_synth_as_a_real_process_writes_json_to_stdout_only(tmp_path):
    out = tmp_path / "R2.npz"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "symexp_cli", "synth", BLOCKS, "--robot", R2, "--target", TARGET,
                           "-o", str(out), "--json"], capture_output=True, text=True, timeout=300)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["winning_cells"] > 0
    assert out.exists()
    # the parts of the process's time are disjoint: together no more than its wall time (the interpreter's
    # start-up, in startup_s, is measured in clock ticks of 10 ms)
    parts = [summary[k] for k in ("startup_s", "read_s", "domain_s", "abstraction_s", "synthesis_s", "write_s")]
    assert min(parts) >= 0 and summary["startup_s"] > 0 and sum(parts) <= wall + 0.01
