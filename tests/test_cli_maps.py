"""Tests of `symexp ingest`, `symexp info` and `symexp merge` (click CliRunner and one real subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import FORMAT_SAMPLES

from symexp_cli.cli import main
from symexp_cli.maps.map_files import load_map, save_npz
from symexp_cli.maps.occupancy import OccupancyMap

REPO = Path(__file__).resolve().parents[1]
ARENA = REPO / "maps" / "arena_blocks" / "arena_blocks.yaml"
ROOMS = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
YAW_SAMPLE = FORMAT_SAMPLES / "ros1_testmap_png_yaw" / "testmap.yaml"


def run(*args, cwd=None):
    runner = CliRunner()
    if cwd is None:
        return runner.invoke(main, [str(a) for a in args])
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return runner.invoke(main, [str(a) for a in args])
    finally:
        os.chdir(old)


def files_in(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def test_ingest_writes_npz_and_ros(tmp_path):
    result = run("ingest", ARENA, "-o", tmp_path / "map.npz", "--ros", tmp_path / "ros" / "back.yaml", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert result.stdout.count("\n") == 1
    m = load_map(ARENA)
    assert summary["digest"] == m.digest and summary["rows"] == 120 and summary["cols"] == 120
    assert load_map(tmp_path / "map.npz") == m
    assert load_map(tmp_path / "ros" / "back.yaml") == m
    assert files_in(tmp_path) == {"map.npz", "ros", "ros/back.yaml", "ros/back.pgm"}


def test_ingest_ros_round_trip_from_npz(tmp_path):
    m = load_map(ROOMS)
    save_npz(m, tmp_path / "rooms.npz")
    result = run("ingest", tmp_path / "rooms.npz", "--ros", tmp_path / "rooms.yaml")
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert load_map(tmp_path / "rooms.yaml") == m


def test_ingest_needs_an_output(tmp_path):
    result = run("ingest", ARENA, cwd=tmp_path)
    assert result.exit_code == 2
    assert "give -o" in result.stderr
    assert files_in(tmp_path) == set()


def test_ingest_threshold_rule_and_ignore_yaw(tmp_path):
    refused = run("ingest", YAW_SAMPLE, "-o", tmp_path / "m.npz")
    assert refused.exit_code == 2 and "--ignore-yaw" in refused.stderr
    assert not (tmp_path / "m.npz").exists()
    ok = run("ingest", YAW_SAMPLE, "-o", tmp_path / "m.npz", "--ignore-yaw", "--threshold-rule", "nav2")
    assert ok.exit_code == 0, ok.output
    assert load_map(tmp_path / "m.npz").shape == (10, 10)
    bad_rule = run("ingest", ARENA, "-o", tmp_path / "x.npz", "--threshold-rule", "ros3")
    assert bad_rule.exit_code == 2 and not (tmp_path / "x.npz").exists()


def test_info_text_and_json():
    text = run("info", ARENA)
    assert text.exit_code == 0, text.output
    m = load_map(ARENA)
    assert "120 x 120 cells" in text.stdout and "6 m x 6 m" in text.stdout and m.digest in text.stdout
    assert "unknown:    0.0 %" in text.stdout
    as_json = run("info", ARENA, "--json")
    line = json.loads(as_json.stdout)
    assert line["map"] == str(ARENA) and line["unknown_fraction"] == 0.0 and line["resolution"] == 0.05
    assert as_json.stderr == ""


def test_merge(tmp_path):
    a = OccupancyMap(np.array([[-1, 0, -1], [1, -1, -1]]), 0.1, (0.0, 0.0))
    b = OccupancyMap(np.array([[0, -1, 1], [0, -1, -1]]), 0.1, (0.0, 0.0))
    save_npz(a, tmp_path / "a.npz")
    save_npz(b, tmp_path / "b.npz")
    result = run("merge", tmp_path / "a.npz", tmp_path / "b.npz", "-o", tmp_path / "m.npz", "--json")
    assert result.exit_code == 0, result.output
    merged = load_map(tmp_path / "m.npz")
    assert merged.occ.tolist() == [[0, 0, 1], [1, -1, -1]]
    assert json.loads(result.stdout)["digest"] == merged.digest
    as_ros = run("merge", tmp_path / "a.npz", tmp_path / "b.npz", "-o", tmp_path / "m.yaml")
    assert as_ros.exit_code == 0 and load_map(tmp_path / "m.yaml") == merged


def test_merge_mismatch_is_bad_input(tmp_path):
    save_npz(OccupancyMap(np.zeros((2, 2), np.int8), 0.1, (0.0, 0.0)), tmp_path / "a.npz")
    save_npz(OccupancyMap(np.zeros((2, 2), np.int8), 0.05, (0.0, 0.0)), tmp_path / "b.npz")
    result = run("merge", tmp_path / "a.npz", tmp_path / "b.npz", "-o", tmp_path / "m.npz")
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and "b.npz" in lines[0] and "resolution" in lines[0]
    assert not (tmp_path / "m.npz").exists()
    assert run("merge", "-o", tmp_path / "m.npz").exit_code == 2


# ----------------------------------------------------------------------------------------------------------------
# bad input: exit 2, one line on stderr naming the file, no output left behind
# ----------------------------------------------------------------------------------------------------------------

GOOD = {
    "image": "m.pgm",
    "resolution": 0.05,
    "origin": [0.0, 0.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}
GOOD_PGM = b"P5\n3 2\n255\n" + bytes([0, 254, 205, 254, 254, 0])


def _yaml(**changes):
    doc = dict(GOOD)
    for key, value in changes.items():
        if value is ...:
            del doc[key]
        else:
            doc[key] = value
    return yaml.safe_dump(doc)


BAD_INPUTS = {  # case: (YAML text or None for no file, image name, image bytes or None, text the error must hold)
    "missing-yaml": (None, "m.pgm", None, "map.yaml: file not found"),
    "missing-key": (_yaml(resolution=...), "m.pgm", GOOD_PGM, "map.yaml: resolution: missing key"),
    "invalid-key": (_yaml(origin="here"), "m.pgm", GOOD_PGM, "map.yaml: origin: expected [x, y, yaw]"),
    "bad-yaml": ("image: [m.pgm\n", "m.pgm", GOOD_PGM, "map.yaml: invalid YAML"),
    "not-a-mapping": ("- 1\n- 2\n", "m.pgm", GOOD_PGM, "map.yaml: expected a YAML mapping"),
    "thresh-range": (_yaml(occupied_thresh=1.2), "m.pgm", GOOD_PGM, "map.yaml: occupied_thresh: must lie in"),
    "free-ge-occupied": (_yaml(free_thresh=0.8), "m.pgm", GOOD_PGM, "map.yaml: free_thresh: 0.8 must be smaller"),
    "unknown-mode": (_yaml(mode="ternary"), "m.pgm", GOOD_PGM, "map.yaml: mode: unknown mode"),
    "zero-resolution": (_yaml(resolution=0), "m.pgm", GOOD_PGM, "map.yaml: resolution: must be > 0"),
    "negative-resolution": (_yaml(resolution=-1.0), "m.pgm", GOOD_PGM, "map.yaml: resolution: must be > 0"),
    "non-numeric": (_yaml(free_thresh="low"), "m.pgm", GOOD_PGM, "map.yaml: free_thresh: expected a number"),
    "missing-image": (_yaml(image="gone.pgm"), "m.pgm", GOOD_PGM, "map.yaml: image: image file"),
    "truncated-image": (_yaml(), "m.pgm", GOOD_PGM[:-2], "m.pgm: truncated image"),
    "unreadable-image": (_yaml(image="m.png"), "m.png", b"\x89PNG\r\n\x1a\n garbage", "m.png: cannot decode image"),
    "maxval-mismatch": (_yaml(), "m.pgm", b"P5\n3 2\n15\n" + bytes([0, 14, 15, 16, 1, 0]), "m.pgm: sample value 16"),
    "size-mismatch": (_yaml(), "m.pgm", b"P2\n3 2\n255\n0 1 2 3 4\n", "m.pgm: truncated image"),
    "bad-maxval": (_yaml(), "m.pgm", b"P5\n3 2\n0\n" + bytes(6), "m.pgm: maxval 0 outside"),
    "yaw": (_yaml(origin=[0.0, 0.0, 0.3]), "m.pgm", GOOD_PGM, "map.yaml: origin: origin yaw 0.3 rad"),
}


def _prepare(tmp_path: Path, case: str) -> Path:
    text, image_name, image, _ = BAD_INPUTS[case]
    src = tmp_path / "in"
    src.mkdir()
    if text is not None:
        (src / "map.yaml").write_text(text)
    if image is not None:
        (src / image_name).write_bytes(image)
    return src / "map.yaml"


@pytest.mark.parametrize("command", ["ingest", "info", "merge"])
@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_exit_2_one_line_no_output(tmp_path, case, command):
    map_yaml = _prepare(tmp_path, case)
    out = tmp_path / "out"
    before = files_in(tmp_path)
    if command == "ingest":
        args = ["ingest", map_yaml, "-o", out / "map.npz", "--ros", out / "ros.yaml"]
    elif command == "info":
        args = ["info", map_yaml, "--json"]
    else:
        args = ["merge", ARENA, map_yaml, "-o", out / "merged.npz"]
    result = run(*args)
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("symexp: error: ")
    assert BAD_INPUTS[case][3] in lines[0], lines[0]
    assert result.stdout == ""
    assert files_in(tmp_path) == before


def test_unwritable_output_is_bad_input(tmp_path):
    (tmp_path / "taken").mkdir()
    result = run("ingest", ARENA, "-o", tmp_path / "taken")
    assert result.exit_code == 2
    assert len(result.stderr.splitlines()) == 1 and "taken" in result.stderr
    assert files_in(tmp_path) == {"taken"}


def test_npz_to_stdout_is_refused(tmp_path):
    result = run("ingest", ARENA, "-o", "-", cwd=tmp_path)
    assert result.exit_code == 2 and len(result.stderr.splitlines()) == 1
    assert files_in(tmp_path) == set()


def test_edited_npz_is_bad_input(tmp_path):
    m = OccupancyMap(np.zeros((2, 2), np.int8), 0.1, (0.0, 0.0))
    np.savez(tmp_path / "e.npz", occ=np.ones((2, 2), np.int8), resolution=0.1, origin=np.zeros(2), digest=m.digest)
    result = run("info", tmp_path / "e.npz")
    assert result.exit_code == 2 and "e.npz: digest: digest mismatch" in result.stderr


# ----------------------------------------------------------------------------------------------------------------
# a real process
# ----------------------------------------------------------------------------------------------------------------


def _python_m(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    command = [sys.executable, "-m", "symexp_cli", *map(str, args)]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=60)


def test_subprocess_pipeline(tmp_path):
    ingest = _python_m("ingest", ARENA, "-o", "map.npz", "--json", cwd=tmp_path)
    assert ingest.returncode == 0, ingest.stderr
    digest = json.loads(ingest.stdout)["digest"]
    info = _python_m("info", "map.npz", "--json", cwd=tmp_path)
    assert info.returncode == 0 and json.loads(info.stdout)["digest"] == digest
    bad = _python_m("info", "nowhere.yaml", cwd=tmp_path)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.splitlines() == ["symexp: error: nowhere.yaml: file not found"]
    assert files_in(tmp_path) == {"map.npz"}
