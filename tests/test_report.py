"""Tests of `symexp report` and ``experiments.report`` on real tiny episodes: the tiny sweep and one lone
`symexp simulate` episode."""

from __future__ import annotations

import base64
import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.experiments.results import IDENTITY_COLUMNS, collect
from symexp_cli.experiments.sweep import run_sweep
from symexp_cli.experiments.sweep_spec import load_sweep_spec

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "sweeps" / "tiny.yaml"
ROOMS = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
DUO = REPO / "configs" / "teams" / "duo.yaml"
PAPER3 = REPO / "configs" / "teams" / "paper3.yaml"
FIGURES = ("fig2_comparison.png", "coverage.png")  # and synthesis_per_round.png: not for baselines only


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def episodes(tmp_path_factory):
    """The tiny sweep (4 episodes) and one lone frontier episode."""
    root = tmp_path_factory.mktemp("report_inputs")
    result = run_sweep(load_sweep_spec(TINY), root / "tiny", workers=2)
    assert result.ok
    lone = root / "lone_frontier"
    sim = run("simulate", ROOMS, "--team", DUO, "--planner", "frontier", "--seed", "3", "--max-time", "20",
              "-o", lone)
    assert sim.exit_code == 0, sim.output
    return root / "tiny", lone


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_report_on_a_sweep_and_an_episode(tmp_path, episodes):
    sweep, lone = episodes
    out = tmp_path / "report"
    result = run("report", sweep, lone, sweep, "-o", out, "--json")  # the sweep twice: counted once
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["episodes"] == 5

    for name in ("summary.csv", "stats.csv", "report.md", "report.html", "report.json", *FIGURES):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert not (out / "synthesis_per_round.png").exists()  # the baselines synthesize nothing
    assert "No planner reported synthesis times." in (out / "report.md").read_text()
    rows = read_rows(out / "summary.csv")
    assert len(rows) == 5
    assert list(rows[0])[:5] == list(IDENTITY_COLUMNS)
    for column in ("exploration_time_s", "explored_fraction", "robot_robot_collisions",
                   "robot_obstacle_collisions", "min_clearance_m", "rounds", "termination", "wall_s"):
        assert column in rows[0]
    labels = {(r["map"], r["start_set"], r["planner"], r["seed"]) for r in rows}
    assert labels == {("rooms", "west", "frontier", "0"), ("rooms", "west", "rrt", "0"),
                      ("rooms", "r1", "frontier", "0"), ("rooms", "r1", "rrt", "0"),
                      ("arena_rooms", "team", "frontier", "3")}
    assert not list(out.glob(".*"))  # no temporary files left

    md = (out / "report.md").read_text()
    for name in FIGURES:
        assert f"]({name})" in md
    thumbs = re.findall(r"\[!\[[^]]*\]\((episodes/[^)]+\.thumb\.png)\)\]\((episodes/[^)]+\.png)\)", md)
    assert len(thumbs) == 5  # each thumbnail links to its full picture
    assert all((out / t).is_file() and (out / f).is_file() and t == f.replace(".png", ".thumb.png") for t, f in thumbs)

    page = (out / "report.html").read_text()
    sources = re.findall(r"""\bsrc\s*=\s*["']([^"']*)["']""", page)
    assert len(sources) == 2 + 5
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    links = re.findall(r"""\bhref\s*=\s*["']([^"']*)["']""", page)
    assert len(links) == 2 * 5 and all((out / link).is_file() for link in links)
    assert "<link" not in page and "<script" not in page and "url(" not in page
    png = base64.b64decode(sources[0].split(",", 1)[1])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_labels_of_an_episode_inside_a_sweep_come_from_sweep_json(episodes):
    sweep, _ = episodes
    records, missing = collect([sweep / "episodes" / "rooms__r1__rrt__seed0" / "episode.json"])
    assert not missing
    assert [(r.map, r.start_set, r.planner, r.seed) for r in records] == [("rooms", "r1", "rrt", 0)]


def test_incomplete_episodes_of_a_sweep_are_listed(tmp_path, episodes):
    sweep, _ = episodes
    copy = tmp_path / "sweep"
    shutil.copytree(sweep, copy)
    data = json.loads((copy / "sweep.json").read_text())
    data["episodes"][1]["status"] = "failed"
    data["episodes"][1]["error"] = "InputError: planner 'x' is not available"
    (copy / "sweep.json").write_text(json.dumps(data))
    shutil.rmtree(copy / "episodes" / data["episodes"][1]["name"])
    out = tmp_path / "report"
    result = run("report", copy, "-o", out)
    assert result.exit_code == 0, result.output
    assert len(read_rows(out / "summary.csv")) == 3
    assert "Episodes not complete" in (out / "report.md").read_text()
    assert "planner &#x27;x&#x27; is not available" in (out / "report.html").read_text()


def test_bad_inputs_exit_2(tmp_path, episodes, monkeypatch):
    neither = tmp_path / "neither"
    neither.mkdir()
    (neither / "notes.txt").write_text("hello")
    result = run("report", neither, "-o", tmp_path / "r1")  # listed as missing; nothing else to report
    assert result.exit_code == 2
    assert "no episodes to report" in result.stderr and "1 without a usable episode.json" in result.stderr
    assert not (tmp_path / "r1").exists()

    result = run("report", tmp_path / "missing", "-o", tmp_path / "r2")
    assert result.exit_code == 2 and "not found" in result.stderr

    _, lone = episodes
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if it were not installed
    result = run("report", lone, "-o", tmp_path / "r4")
    assert result.exit_code == 2 and "pip install 'symexp[plot]'" in result.stderr
    assert not (tmp_path / "r4").exists()


def _copy_map(src_yaml: Path, folder: Path) -> Path:
    """``src_yaml`` and its image as map_saver names them: ``folder/map.yaml`` + ``folder/map.pgm``."""
    import yaml

    folder.mkdir(parents=True)
    meta = yaml.safe_load(src_yaml.read_text())
    shutil.copy(src_yaml.parent / meta["image"], folder / "map.pgm")
    meta["image"] = "map.pgm"
    (folder / "map.yaml").write_text(yaml.safe_dump(meta))
    return folder / "map.yaml"


def test_maps_named_map_yaml_take_their_folder_and_never_merge(tmp_path, episodes):
    rooms = _copy_map(ROOMS, tmp_path / "held" / "rooms_copy")
    blocks = _copy_map(REPO / "maps" / "arena_blocks" / "arena_blocks.yaml", tmp_path / "held" / "blocks_copy")
    eps = []
    for world, extra in ((rooms, ()), (blocks, ("--starts", "auto")), (rooms, ("--name", "same")),
                         (blocks, ("--name", "same", "--starts", "auto"))):
        out = tmp_path / f"ep{len(eps)}"
        res = run("simulate", world, "--team", DUO, "--planner", "frontier", "--max-time", "3", "-o", out, *extra)
        assert res.exit_code == 0, res.output
        eps.append(out)
    names = [json.loads((e / "episode.json").read_text())["inputs"]["name"] for e in eps]
    assert names == ["rooms_copy", "blocks_copy", "same", "same"]
    records, _ = collect(eps)
    maps = [r.map for r in records]
    assert maps[:2] == ["rooms_copy", "blocks_copy"]
    assert maps[2] != maps[3] and maps[2].startswith("same@") and maps[3].startswith("same@")
    out = tmp_path / "report"
    assert run("report", *eps, "-o", out).exit_code == 0
    rows = read_rows(out / "summary.csv")
    assert [r["map"] for r in rows] == maps
    stats = read_rows(out / "stats.csv")
    assert {s["map"] for s in stats} == set(maps) and all(s["n"] == "1" for s in stats)


def test_report_header_counts_terminations_lists_new_metrics_and_links_animations(tmp_path, episodes):
    sweep, lone = episodes
    copy = tmp_path / "lone"
    shutil.copytree(lone, copy)
    assert run("animate", copy, "-o", copy / "episode.gif", "--max-frames", "3").exit_code == 0
    out = tmp_path / "report"
    assert run("report", sweep, copy, "-o", out).exit_code == 0
    md = (out / "report.md").read_text()
    terms = [json.loads((f / "episode.json").read_text())["metrics"]["termination"]
             for f in [*sorted((sweep / "episodes").iterdir()), copy]]
    expected = ", ".join(f"{terms.count(t)} {t}" for t in sorted(set(terms), key=lambda t: (-terms.count(t), t)))
    assert f"5 episode(s) ({expected}) on" in md
    for label in ("T90 [s]", "T99 [s]", "path length, all robots [m]", "sensing overlap [%]"):
        assert label in md
    rows = read_rows(out / "summary.csv")
    assert all(k in rows[0] for k in ("T90_s", "T99_s", "overlap_rate", "path_length_m_R1", "path_length_m_R2"))
    assert "[animation](episodes/lone.gif)" in md and (out / "episodes" / "lone.gif").is_file()
    assert '<a href="episodes/lone.gif">animation</a>' in (out / "report.html").read_text()


def test_sweep_names_a_map_yaml_by_its_folder_and_episodes_carry_the_name(tmp_path, episodes):
    import yaml

    world = _copy_map(ROOMS, tmp_path / "held_out" / "office_3")
    spec = yaml.safe_load(TINY.read_text())
    spec["team"] = str(DUO)
    spec["maps"] = [{"path": str(world), "starts": [{"name": "west", "poses": {"R1": [0.5, 0.5, 1.5708],
                                                                                  "R2": [1.0, 0.5]}}]}]
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec))
    assert [m.name for m in load_sweep_spec(tmp_path / "spec.yaml").maps] == ["office_3"]
    sweep, _ = episodes
    for folder in (sweep / "episodes").iterdir():
        assert json.loads((folder / "episode.json").read_text())["inputs"]["name"] == "rooms"


def test_arena_name_rules():
    from symexp_cli.sim.episode_files import arena_name

    assert arena_name("maps/arena_rooms/arena_rooms.yaml") == "arena_rooms"
    assert arena_name("held_out/office_3/map.yaml") == "office_3"
    assert arena_name("held_out/office_3/map.npz") == "office_3"
    assert arena_name(None) == "map"
    assert arena_name("map.yaml") == Path.cwd().name  # a bare map.yaml: the folder it lies in


# ------------------------------------------------------------------- partial episodes (issue 11, items 3, 4)
EPISODE_FILES = ("episode.json", "trajectory.csv", "events.jsonl", "final_map.yaml", "final_map.pgm", "episode.png")


def assert_valid_partial(folder: Path, termination: str) -> dict:
    for name in EPISODE_FILES:
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0, name
    episode = json.loads((folder / "episode.json").read_text())
    assert episode["partial"] is True
    m = episode["metrics"]
    assert m["termination"] == termination
    assert m["robot_obstacle_collisions"] == 0 and m["robot_robot_collisions"] == 0
    assert 0 < m["explored_fraction"] <= 1
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    assert events[-1]["type"] == "termination" and events[-1]["termination"] == termination
    rows = read_rows(folder / "trajectory.csv")
    assert rows and float(rows[-1]["t"]) == pytest.approx(m["exploration_time_s"])
    assert not list(folder.glob(".*"))
    return episode


@pytest.fixture(scope="module")
def wall_budget_episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("partial") / "wall"
    result = run("simulate", ROOMS, "--team", PAPER3, "--planner", "symbolic", "--max-wall", "2", "-o", out,
                 "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["partial"] is True
    return out


def test_max_wall_ends_the_episode_cleanly_as_wall_budget(wall_budget_episode):
    episode = assert_valid_partial(wall_budget_episode, "wall_budget")
    assert episode["inputs"]["max_wall_s"] == 2.0
    # a full symbolic episode here takes about 50 simulated seconds; 2 wall seconds stop it well before
    assert episode["metrics"]["exploration_time_s"] < 45


def test_max_wall_is_validated_before_anything_is_created(tmp_path):
    for bad in ("0", "-1", "nan", "inf"):
        result = run("simulate", ROOMS, "--team", DUO, "--planner", "frontier", "--max-wall", bad,
                     "-o", tmp_path / "x")
        assert result.exit_code == 2, (bad, result.output)
        assert "--max-wall" in result.stderr
    assert not (tmp_path / "x").exists()


def test_sigterm_ends_the_episode_with_a_valid_partial_folder(tmp_path):
    out = tmp_path / "ep"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "symexp_cli", "simulate", str(ROOMS), "--team", str(PAPER3),
                             "--planner", "symbolic", "-o", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    deadline = time.monotonic() + 120
    def planning_began():
        return any((out / d).is_dir() and any((out / d).iterdir()) for d in ("decisions", "rounds"))

    while not planning_began():  # the planner has written its first decision
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert b"Traceback" not in stderr
    assert b"interrupted" in stderr
    assert_valid_partial(out, "interrupted")


def test_report_over_complete_partial_and_missing_folders(tmp_path, episodes, wall_budget_episode):
    _, lone = episodes
    killed = tmp_path / "killed"  # what a kill -9 leaves: decisions/ only
    (killed / "decisions" / "0001").mkdir(parents=True)
    (killed / "decisions" / "0001" / "decision.json").write_text("{}")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "episode.json").write_text("{not json")
    out = tmp_path / "report"
    result = run("report", lone, wall_budget_episode, killed, broken, "-o", out, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["episodes"], summary["partial"], summary["missing"]) == (2, 1, 2)
    rows = {r["name"]: r for r in read_rows(out / "summary.csv")}
    assert rows[lone.name]["partial"] == "false"
    assert rows[wall_budget_episode.name]["partial"] == "true"
    assert rows[wall_budget_episode.name]["termination"] == "wall_budget"
    md = (out / "report.md").read_text()
    assert "Episodes not complete" in md and "1 of these episode(s) are partial" in md and "PARTIAL" in md
    assert "| killed | missing | an episode that did not finish" in md
    assert "| broken | unreadable |" in md and "invalid JSON" in md
    assert not list(out.glob(".*"))

    records, missing = collect([killed])
    assert not records and [(m.name, m.status) for m in missing] == [("killed", "missing")]
