"""The conventions every command shares (README, "Conventions"): one --overwrite rule for every output, a
`wrote ...` line from every writer, input errors for boxes outside the map and starts in walls, --max-time
and the sampling time, rounded --json floats, and empty environment variables that count as unset."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from symexp_cli.cli import main

REPO = Path(__file__).resolve().parents[1]
PARTIAL = REPO / "maps/arena_rooms/partial.yaml"
ROOMS = REPO / "maps/arena_rooms/arena_rooms.yaml"
PAPER3 = REPO / "configs/teams/paper3.yaml"
R2 = REPO / "configs/robots/r2_omni.yaml"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_every_command_that_writes_takes_overwrite():
    """Every command with an output option has --overwrite; sweep resumes its folder instead (its docstring)."""
    for name, cmd in main.commands.items():
        options = {o for p in cmd.params for o in getattr(p, "opts", [])}
        if "-o" in options and name != "sweep":
            assert "--overwrite" in options, name
    assert "--overwrite" not in {o for p in main.commands["sweep"].params for o in p.opts}
    assert "Resumable" in main.commands["sweep"].help


def test_an_existing_output_is_refused_unless_overwrite(tmp_path):
    """ingest (-o, --ros and its .pgm), merge and targets (-o, --png): refused in one line naming the option,
    nothing changed; --overwrite replaces; each writer says what it wrote."""
    npz, ros, png, targets = tmp_path / "m.npz", tmp_path / "m.yaml", tmp_path / "t.png", tmp_path / "t.json"
    first = run("ingest", PARTIAL, "-o", npz, "--ros", ros)
    assert first.exit_code == 0 and f"wrote {npz}" in first.stderr and f"wrote {ros} and m.pgm" in first.stderr
    cases = [(("ingest", PARTIAL, "-o", npz), "-o", npz),
             (("ingest", PARTIAL, "-o", tmp_path / "new.npz", "--ros", ros), "--ros", ros),
             (("merge", PARTIAL, npz, "-o", npz), "-o", npz)]
    (tmp_path / "x.pgm").write_bytes(b"mine")
    cases.append((("merge", PARTIAL, npz, "-o", tmp_path / "x.yaml"), "-o", tmp_path / "x.pgm"))
    png.write_bytes(b"mine")
    cases.append((("targets", PARTIAL, "--team", PAPER3, "-o", targets, "--png", png), "--png", png))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for args, option, path in cases:
        res = run(*args)
        assert res.exit_code == 2, args
        assert res.stderr == f"symexp: error: {option}: {path} exists already (give --overwrite to replace it, " \
                             "or a new name)\n", res.stderr
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # nothing written, nothing removed
    for args, _, path in cases:
        res = run(*args, "--overwrite")
        assert res.exit_code == 0, (args, res.output)
        assert "wrote " in res.stderr, args
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and json.loads(targets.read_text())["robots"]
    assert run("targets", PARTIAL, "--team", PAPER3, "-o", "-").exit_code == 0  # stdout is never refused


def test_synth_refuses_a_target_outside_the_map_and_a_start_in_a_wall(tmp_path):
    out = tmp_path / "c.npz"
    res = run("synth", PARTIAL, "--robot", R2, "--target", "7,7.5,1,1.5", "-o", out)
    assert res.exit_code == 2 and res.stderr == (
        "symexp: error: --target: the box [7, 7.5] x [1, 1.5] lies outside the map [-0.05, 5.05] x "
        "[-0.05, 4.05]\n"), res.stderr
    res = run("synth", PARTIAL, "--robot", R2, "--target", "3,3.3,1,1.3", "--start", "0.0,1.0", "-o", out)
    assert res.exit_code == 2 and res.stderr.startswith(
        "symexp: error: --start: start (0, 1) is inside an obstacle: the robot's footprint"), res.stderr
    res = run("synth", PARTIAL, "--robot", R2, "--target", "3,3.3,1,1.3", "--start", "9,1", "-o", out)
    assert res.exit_code == 2 and "start (9, 1) is outside the map" in res.stderr
    assert not out.exists()


def test_max_time_rounds_up_to_the_sampling_time_and_says_so(tmp_path):
    res = run("simulate", ROOMS, "--team", REPO / "configs/teams/duo.yaml", "--planner", "frontier",
              "--max-time", "2.5", "-o", tmp_path / "ep", "--json")
    assert res.exit_code == 0, res.output
    assert ("frontier: --max-time 2.5 s is not a multiple of the sampling time 1 s: the episode runs at most "
            "3 step(s), 3 s") in res.stderr
    assert json.loads(res.stdout)["exploration_time_s"] == 3.0
    again = run("simulate", ROOMS, "--team", REPO / "configs/teams/duo.yaml", "--planner", "frontier",
                "--max-time", "2", "-o", tmp_path / "ep")
    assert again.exit_code == 2 and "-o: " in again.stderr and "--overwrite" in again.stderr
    assert "not a multiple" not in run("simulate", ROOMS, "--team", REPO / "configs/teams/duo.yaml", "--planner",
                                       "frontier", "--max-time", "2", "-o", tmp_path / "ep", "--overwrite").stderr


def test_json_floats_are_rounded():
    res = run("info", PARTIAL, "--json")
    assert res.exit_code == 0
    assert '"width_m": 5.1,' in res.stdout and "00000000" not in res.stdout
    assert json.loads(res.stdout)["origin"] == [-0.05, -0.05]


def test_an_empty_environment_variable_is_unset(tmp_path):
    """symexp and the test suite's conftest alike: NAME= behaves as if NAME were not set (one process)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": "", "MPLCONFIGDIR": "", "SYMEXP_MAX_MEMORY": ""}
    code = ("import runpy, os, sys; runpy.run_path('tests/conftest.py'); d = os.environ['NUMBA_CACHE_DIR']; "
            "assert d and os.path.isdir(d), d; from symexp_cli.cli import main; "
            "main(sys.argv[1:], standalone_mode=False); assert os.environ['MPLCONFIGDIR']")
    res = subprocess.run([sys.executable, "-c", code, "targets", str(PARTIAL), "--team", str(PAPER3),
                          "-o", str(tmp_path / "t.json"), "--png", str(tmp_path / "t.png")], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_readme_section_that_is_named_exists():
    """`see "X"` in the README and `README, "X"` in the code name a heading of the README (or its start)."""
    import re

    readme = (REPO / "README.md").read_text()
    headings = [line.lstrip("#").strip() for line in readme.splitlines() if line.startswith("#")]
    texts = [readme] + [p.read_text() for p in (REPO / "symexp_cli").rglob("*.py")]
    named = {" ".join(m.split()) for t in texts for m in re.findall(r'(?:[Ss]ee|README,)\s+"([^"]+)"', t)}
    assert {"ROS interop", "Conventions", "Reports"} <= named
    missing = sorted(n for n in named if not any(h.startswith(n) for h in headings))
    assert not missing, missing
