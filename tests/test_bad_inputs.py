"""Bad inputs through the CLI (issue 14): every case must exit 2 (bad input) or 1 (runtime failure) with one
line on stderr naming the file or the option, no traceback, and nothing left behind.

Most cases run in-process through click's CliRunner (one Python, so the module stays fast); the memory cases
run in one subprocess under a 4 GiB address-space limit (resource.setrlimit), where an allocation that the
memory budget failed to refuse would die with MemoryError instead. The last test kills a sweep with
SIGKILL and checks that its workers die with it and that a rerun completes every episode.
"""

from __future__ import annotations

import copy
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main

REPO = Path(__file__).resolve().parents[1]
ROOMS_YAML = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
ROOMS_PGM = REPO / "maps" / "arena_rooms" / "arena_rooms.pgm"
OMNI = yaml.safe_load((REPO / "configs" / "robots" / "r2_omni.yaml").read_text())
UNICYCLE = yaml.safe_load((REPO / "configs" / "robots" / "r1_unicycle.yaml").read_text())
NAN, INF = float("nan"), float("inf")
DELETE = object()


def files_under(folder: Path) -> set:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    """Valid inputs every case starts from: map, robots, team, poses, a controller, targets.json."""
    root = tmp_path_factory.mktemp("kit")
    runner = CliRunner()

    def ok(*args):
        result = runner.invoke(main, ["-q", *map(str, args)])
        assert result.exit_code == 0, result.output
        return result

    ok("ingest", ROOMS_YAML, "-o", root / "map.npz")
    (root / "omni.yaml").write_text(yaml.safe_dump(OMNI))
    (root / "unicycle.yaml").write_text(yaml.safe_dump(UNICYCLE))
    (root / "team.yaml").write_text(yaml.safe_dump(team_dict(root)))
    (root / "poses.yaml").write_text("R1: [1.0, 1.0, 0.0]\nR2: [3.0, 1.0]\n")
    ok("synth", root / "map.npz", "--robot", root / "omni.yaml", "--target", "1.5,2.0,1.0,1.5", "-o",
       root / "ctrl.npz")
    ok("targets", root / "map.npz", "--team", root / "team.yaml", "-o", root / "targets.json")
    ok("synth", root / "map.npz", "--robot", root / "unicycle.yaml", "--target", "1.4,1.9,0.7,1.3", "--start",
       "1,1,0", "-o", root / "R1.npz")
    ok("synth", root / "map.npz", "--robot", root / "omni.yaml", "--target", "3.0,3.5,1.2,1.7", "--start", "3,1",
       "-o", root / "R2.npz")
    ok("compose", f"R1={root / 'R1.npz'}", f"R2={root / 'R2.npz'}", "--team", root / "team.yaml", "--poses",
       root / "poses.yaml", "--map", root / "map.npz", "-o", root / "joint.npz")
    return root


def team_dict(root: Path) -> dict:
    return {"robots": [{"id": "R1", "robot": str(root / "unicycle.yaml"), "start": [1.0, 1.0, 0.0]},
                       {"id": "R2", "robot": str(root / "omni.yaml"), "start": [3.0, 1.0, 0.0]}],
            "distance": {"d_margin": 0.1}, "gamma": 0.5}


def mutate(data: dict, dotted: str, value) -> dict:
    out = copy.deepcopy(data)
    keys = dotted.split(".")
    node = out
    for k in keys[:-1]:
        node = node.setdefault(k, {}) if isinstance(node, dict) else node[int(k)]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    elif value is DELETE:
        node.pop(last, None)
    else:
        node[last] = value
    return out


@dataclass
class Case:
    """``files``: name -> text, bytes or ``callable(kit) -> text | bytes``, written into the case folder;
    ``args``: the command line, ``{kit}`` and ``{case}`` replaced by the folders; ``names``: what the one
    error line must mention."""

    id: str
    args: list
    names: list
    files: dict = field(default_factory=dict)
    code: int = 2
    stdin: bytes | None = None


CASES: list[Case] = []


def case(*args, **kw):
    CASES.append(Case(*args, **kw))


# ------------------------------------------------------------------------------------------ robot files
SYNTH = ["synth", "{kit}/map.npz", "--robot", "{case}/robot.yaml", "--target", "1.5,2.0,1.0,1.5",
         "-o", "{case}/out.npz"]
ROBOT_MUTATIONS = [
    ("model", "hovercraft"), ("model", 3), ("model", DELETE), ("model", None),
    ("radius", -1), ("radius", 0), ("radius", NAN), ("radius", INF), ("radius", "abc"), ("radius", True),
    ("radius", 1e9), ("radius", DELETE), ("radius", [0.1]),
    ("sampling_time", 0), ("sampling_time", -1), ("sampling_time", 1e300), ("sampling_time", NAN),
    ("sampling_time", "x"),
    ("eta", [0, 0.1]), ("eta", [-0.1, 0.1]), ("eta", [NAN, 0.1]), ("eta", [0.1]), ("eta", "x"),
    ("eta", [0.1, INF]), ("eta", [0.1, 0.1, 0.1]), ("eta", DELETE),
    ("disturbance", [-1, 0]), ("disturbance", [NAN, 0]), ("disturbance", [1e9, 0]), ("disturbance", "big"),
    ("inputs.vx.step", 1e-7), ("inputs.vx.min", -1e6), ("inputs.vx.max", 1e6), ("inputs.vx.step", 0),
    ("inputs.vx.step", -0.1), ("inputs.vx.min", 0.5), ("inputs.vx.step", 0.07), ("inputs.vx", DELETE),
    ("inputs.vz", {"min": 0, "max": 1, "step": 1}), ("inputs.vx.stepp", 0.1), ("inputs.vx.max", NAN),
    ("inputs", [1, 2]),
    ("reach", "bogus"), ("reach", 3), ("reach_method", "interval"), ("colour", "red"),
    ("sensor.range", -1), ("sensor.beams", 0.5), ("sensor.beams", 1e9), ("sensor.noise", -1),
    ("sensor.fov", 90), ("sensor", 3), ("states", [1]),
]
for key, value in ROBOT_MUTATIONS:
    shown = "DELETE" if value is DELETE else repr(value)
    top = key.split(".")[0]
    case(f"robot-{key}={shown}", SYNTH, ["robot.yaml", top],
         files={"robot.yaml": yaml.safe_dump(mutate(OMNI, key, value))})
UNICYCLE_MUTATIONS = [
    ("states.theta.periodic", "no"), ("states.theta.periodic", 1), ("states.theta.max", -4.0),
    ("states.theta.min", NAN), ("states.phi", {"min": 0, "max": 1}), ("states.theta.wrap", True),
    ("eta", [0.05, 0.05, 0.3]), ("inputs.omega.step", 1e-9),
]
for key, value in UNICYCLE_MUTATIONS:
    case(f"unicycle-{key}={value!r}", SYNTH, ["robot.yaml", key.split(".")[0]],
         files={"robot.yaml": yaml.safe_dump(mutate(UNICYCLE, key, value))})
BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 9)}]\n" for i in range(8))
for name, text in [("alias-bomb", BOMB), ("recursive-alias", "a: &a [*a]\n"), ("invalid", "model: [omni\n"),
                   ("list", "- model\n- omni\n"), ("empty", ""), ("scalar", "omni\n"),
                   ("deep", "[" * 3000 + "]" * 3000 + "\n")]:
    case(f"robot-yaml-{name}", SYNTH, ["robot.yaml"], files={"robot.yaml": text})
case("robot-yaml-binary", SYNTH, ["robot.yaml"], files={"robot.yaml": b"\x00\xff\xfe model: omni"})
case("robot-yaml-huge", SYNTH, ["robot.yaml", "too large"], files={"robot.yaml": "#" * (5 * 1024 * 1024)})
case("robot-missing", ["synth", "{kit}/map.npz", "--robot", "{case}/nope.yaml", "--target", "1,2,1,2",
                       "-o", "{case}/o.npz"], ["nope.yaml", "not found"])

# ------------------------------------------------------------------------------------------- team files
TARGETS = ["targets", "{kit}/map.npz", "--team", "{case}/team.yaml", "-o", "{case}/t.json"]
TEAM_MUTATIONS = [
    ("gamma", 0), ("gamma", 1.5), ("gamma", NAN), ("gamma", "x"), ("tau_win", -1), ("tau_win", 0.01),
    ("phi_win", 0.05), ("phi_win", INF), ("targets_per_robot", 0), ("targets_per_robot", 2.5),
    ("targets_per_robot", -1), ("distance.d_margin", -1), ("distance.d_margin", NAN),
    ("distance.overrides", {"R1-R9": 0.5}), ("distance.overrides", {"R1-R1": 0.5}),
    ("distance.overrides", {"R1-R2": 0.01}), ("distance.overrides", {"R1-R2": "x"}),
    ("distance.overrides", [1]), ("distance.dmargin", 0.1), ("distance", 3), ("colour", "red"),
    ("robots", []), ("robots", "R1"), ("robots.0.id", "R 1"), ("robots.1.id", "R1"), ("robots.0.robot", 3),
    ("robots.0.robot", "/nonexistent/robot.yaml"), ("robots.0.start", [1]), ("robots.0.start", [NAN, 1]),
    ("robots.0.start", "x"), ("robots.0.speed", 1), ("robots.0", "R1"),
]
for key, value in TEAM_MUTATIONS:
    case(f"team-{key}={value!r}", TARGETS, ["team.yaml", key.split(".")[0]],
         files={"team.yaml": lambda kit, case, key=key, value=value:
                yaml.safe_dump(mutate(team_dict(kit), key, value))})
case("team-robot-file-unknown-key", TARGETS, ["bad_robot.yaml", "reach_method"],
     files={"bad_robot.yaml": yaml.safe_dump({**OMNI, "reach_method": "interval"}),
            "team.yaml": lambda kit, case: yaml.safe_dump(mutate(team_dict(kit), "robots.1.robot",
                                                           str(case / "bad_robot.yaml")))})

# ----------------------------------------------------------------------------------------------- poses
POSES = ["targets", "{kit}/map.npz", "--team", "{kit}/team.yaml", "--poses", "{case}/poses.yaml",
         "-o", "{case}/t.json"]
for name, text, key in [
    ("unknown-id", "R1: [1, 1]\nR2: [3, 1]\nR9: [2, 2]\n", "R9"), ("missing-robot", "R1: [1, 1]\n", "R2"),
    ("nan", "R1: [.nan, 1]\nR2: [3, 1]\n", "R1"), ("short", "R1: [1]\nR2: [3, 1]\n", "R1"),
    ("text", "R1: abc\nR2: [3, 1]\n", "R1"), ("outside", "R1: [100, 1]\nR2: [3, 1]\n", "outside"),
    ("in-wall", "R1: [0.0, 0.0]\nR2: [3, 1]\n", "R1"), ("too-close", "R1: [1, 1]\nR2: [1.1, 1]\n", "R1-R2"),
    ("list", "- [1, 1]\n", "mapping"), ("inf", "R1: [1, .inf]\nR2: [3, 1]\n", "R1"),
]:
    case(f"poses-{name}", POSES, ["poses.yaml", key], files={"poses.yaml": text})
case("poses-json-invalid", [*POSES[:5], "{case}/poses.json", *POSES[6:]], ["poses.json", "invalid JSON"],
     files={"poses.json": "{R1: [1, 1]"})

# -------------------------------------------------------------------------------------------- map YAML
MAP_YAML = {"image": str(ROOMS_PGM), "mode": "trinary", "resolution": 0.05, "origin": [-0.05, -0.05, 0.0],
            "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}
INFO = ["info", "{case}/map.yaml"]
for key, value in [("resolution", 0), ("resolution", -1), ("resolution", 1e-300), ("resolution", NAN),
                   ("resolution", "abc"), ("resolution", 1e9), ("origin", [1, 2]), ("origin", [NAN, 0, 0]),
                   ("origin", [1e300, 0, 0]), ("origin", [0, 0, 0.5]), ("negate", 2), ("negate", "yes"),
                   ("occupied_thresh", 1.5), ("free_thresh", -0.1), ("free_thresh", 0.9), ("mode", "foo"),
                   ("image", DELETE), ("image", "/nonexistent.pgm"), ("image", 3), ("resolution", DELETE)]:
    case(f"map-{key}={value if value is not DELETE else 'DELETE'!r}", INFO, ["map.yaml"],
         files={"map.yaml": yaml.safe_dump(mutate(MAP_YAML, key, value))})
for name, data in [("truncated", b"P5\n100 100\n255\n" + b"\x00" * 50), ("bad-magic", b"P9\n1 1\n255\n\x00"),
                   ("maxval", b"P5\n2 2\n70000\n" + b"\x00" * 8), ("no-pixels", b"P5\n0 0\n255\n"),
                   ("png-garbage", b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)]:
    case(f"map-image-{name}", INFO, ["img"],
         files={"img": data, "map.yaml": lambda kit, case: yaml.safe_dump(
             {**MAP_YAML, "image": str(case / "img")})})
case("map-npz-garbage", ["info", "{case}/m.npz"], ["m.npz"], files={"m.npz": b"PK\x03\x04 not a zip"})
case("map-npz-missing-occ", ["info", "{case}/m.npz"], ["m.npz", "occ"],
     files={"m.npz": lambda kit, case: npz_bytes(resolution=np.array(0.05), origin=np.zeros(2), digest=np.array("x"))})
case("map-npz-digest", ["info", "{case}/m.npz"], ["m.npz", "digest"],
     files={"m.npz": lambda kit, case: npz_bytes(occ=np.zeros((4, 4), np.int8), resolution=np.array(0.05),
                                           origin=np.zeros(2), digest=np.array("0" * 64))})
case("map-npz-values", ["info", "{case}/m.npz"], ["m.npz", "occ"],
     files={"m.npz": lambda kit, case: npz_bytes(occ=np.full((4, 4), 7, np.int8), resolution=np.array(0.05),
                                           origin=np.zeros(2), digest=np.array("0" * 64))})
case("map-npz-object", ["info", "{case}/m.npz"], ["m.npz"],
     files={"m.npz": lambda kit, case: npz_bytes(occ=np.array([None, 1], dtype=object))})
case("map-unknown-suffix", ["info", "{case}/m.txt"], ["m.txt"], files={"m.txt": "hello"})
case("map-missing", ["info", "{case}/none.yaml"], ["none.yaml"])


case("ingest-output-under-a-file", ["ingest", "{kit}/map.npz", "-o", "{case}/afile/m.npz"],
     ["afile", "not a folder"],
     files={"afile": "x"})
case("ingest-bad-yaml", ["ingest", "{case}/map.yaml", "-o", "{case}/m.npz"], ["map.yaml", "resolution"],
     files={"map.yaml": yaml.safe_dump(mutate(MAP_YAML, "resolution", NAN))})
case("merge-different-grids", ["merge", "{kit}/map.npz", "{case}/small.yaml", "-o", "{case}/m.npz"],
     ["small.yaml"], files={"small.pgm": b"P5\n4 4\n255\n" + b"\xfe" * 16,
                            "small.yaml": yaml.safe_dump({**MAP_YAML, "image": "small.pgm"})})
case("merge-output-under-a-file", ["merge", "{kit}/map.npz", "{kit}/map.npz", "-o", "{case}/afile/m.npz"],
     ["afile"], files={"afile": "x"})


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


# --------------------------------------------------------------------------------------- synth options
def synth(*extra, robot="{kit}/omni.yaml"):
    return ["synth", "{kit}/map.npz", "--robot", robot, *extra, "-o", "{case}/out.npz"]


for name, extra, names in [
    ("target-inf", ["--target", "0,inf,0,1"], ["--target", "finite"]),
    ("target-nan", ["--target", "nan,1,0,1"], ["--target", "finite"]),
    ("target-order", ["--target", "1,0,0,1"], ["--target", "xmin < xmax"]),
    ("target-text", ["--target", "a,b,c,d"], ["--target"]),
    ("target-count", ["--target", "0,1,0"], ["--target", "4"]),
    ("eta-zero", ["--target", "1.5,2,1,1.5", "--eta", "0,0.1"], ["--eta", "> 0"]),
    ("eta-nan", ["--target", "1.5,2,1,1.5", "--eta", "nan,0.1"], ["--eta", "finite"]),
    ("eta-negative", ["--target", "1.5,2,1,1.5", "--eta", "-0.1,0.1"], ["--eta", "> 0"]),
    ("eta-count", ["--target", "1.5,2,1,1.5", "--eta", "0.1,0.1,0.1"], ["--eta", "2 numbers"]),
    ("eta-tiny-budget", ["--target", "1.5,2,1,1.5", "--eta", "1e-4,1e-4"], ["--eta", "memory budget"]),
    ("start-nan", ["--target", "1.5,2,1,1.5", "--start", "nan,1"], ["--start", "finite"]),
    ("start-count", ["--target", "1.5,2,1,1.5", "--start", "1"], ["--start"]),
    ("rank-zero", ["--targets", "{kit}/targets.json", "--id", "R2", "--rank", "0"], ["--rank"]),
    ("both-targets", ["--target", "1,2,1,2", "--targets", "{kit}/targets.json", "--id", "R2"], ["--target"]),
    ("targets-no-id", ["--targets", "{kit}/targets.json"], ["--id"]),
    ("targets-unknown-id", ["--targets", "{kit}/targets.json", "--id", "R7"], ["targets.json", "R7"]),
]:
    case(f"synth-{name}", synth(*extra), names)
BAD_TARGETS = [
    ("rank-text", {"robots": {"R2": [{"rank": "abc", "T": [[1, 1], [2, 2]]}]}}, "rank"),
    ("box-not-list", {"robots": {"R2": [{"rank": 1, "T": "box"}]}}, "T"),
    ("box-nan", {"robots": {"R2": [{"rank": 1, "T": [[NAN, 1], [2, 2]]}]}}, "T"),
    ("box-order", {"robots": {"R2": [{"rank": 1, "T": [[2, 1], [1, 2]]}]}}, "T"),
    ("entry-not-mapping", {"robots": {"R2": [3]}}, "R2"),
    ("entries-not-list", {"robots": {"R2": {"rank": 1}}}, "R2"),
    ("digest", {"map_digest": "0" * 64, "robots": {"R2": [{"rank": 1, "T": [[1, 1], [2, 2]]}]}}, "map_digest"),
    ("no-rank-1", {"robots": {"R2": [{"rank": 2, "T": [[1, 1], [2, 2]]}]}}, "rank"),
]
for name, doc, key in BAD_TARGETS:
    text = json.dumps(doc)
    case(f"synth-targets-{name}", synth("--targets", "{case}/t.json", "--id", "R2"), ["t.json", key],
         files={"t.json": text})
    case(f"synth-stdin-{name}", synth("--targets", "-", "--id", "R2"), ["<stdin>", key], stdin=text.encode())
case("synth-stdin-binary", synth("--targets", "-", "--id", "R2"), ["<stdin>", "UTF-8"], stdin=b"\x00\xff\xfe")
case("synth-stdin-invalid", synth("--targets", "-", "--id", "R2"), ["<stdin>", "invalid JSON"], stdin=b"{")
case("synth-stdin-list", synth("--targets", "-", "--id", "R2"), ["<stdin>", "object"], stdin=b"[1, 2]")
case("synth-no-winning", synth("--target", "0.0,0.05,0.0,0.05"), ["no winning controller"], code=1)


# ---------------------------------------------------------------------------------------- controllers
def ctrl_mutation(change):
    def build(kit, case=None):
        with np.load(kit / "ctrl.npz") as f:
            arrays = {k: f[k] for k in f.files}
        change(arrays)
        return npz_bytes(**arrays)
    return build


def setter(key, value):
    def change(arrays):
        if value is DELETE:
            arrays.pop(key)
        else:
            arrays[key] = value(arrays[key]) if callable(value) else value
    return change


CONTROLLER_MUTATIONS = [
    ("value-shape", "value", lambda v: v.reshape(-1)), ("value-float", "value", lambda v: v.astype(float)),
    ("value-below", "value", lambda v: np.full_like(v, -5)), ("shape-negative", "shape", lambda s: -s),
    ("shape-long", "shape", lambda s: np.array([1, 2, 3, 4])), ("target-string", "target", np.array("box")),
    ("target-nan", "target", np.array([NAN, 1, 0, 1])), ("target-order", "target", np.array([1.0, 0, 0, 1])),
    ("model-list", "model", np.array("[1, 2]")), ("model-garbage", "model", np.array("{not json")),
    ("model-robot-invalid", "model", lambda m: np.array(json.dumps({**json.loads(str(m)), "radius": -1}))),
    ("eta-zero", "eta", lambda e: np.zeros_like(e)), ("eta-nan", "eta", lambda e: np.full_like(e, NAN)),
    ("lower-length", "lower", np.zeros(5)), ("periodic-length", "periodic", np.zeros(5, bool)),
    ("best-out-of-range", "best_input", lambda b: np.full_like(b, 10_000)),
    ("best-missing", "best_input", lambda b: np.full_like(b, -1)),
    ("inputs-nan", "inputs", lambda u: np.full_like(u, NAN)), ("inputs-1d", "inputs", np.zeros(3)),
    ("format", "format", np.array("symexp-controller/9")), ("value-missing", "value", DELETE),
    ("intersample-string", "intersample", np.array("yes")), ("window-missing", "window", DELETE),
    ("window-order", "window", np.array([1.0, 0.0, 0.0, 1.0])), ("window-nan", "window", np.full(4, NAN)),
]
for name, key, value in CONTROLLER_MUTATIONS:
    case(f"verify-{name}", ["verify", "{case}/c.npz", "--map", "{kit}/map.npz"], ["c.npz"],
         files={"c.npz": ctrl_mutation(setter(key, value))})
for name, key, value in CONTROLLER_MUTATIONS[:6]:
    case(f"compose-{name}", ["compose", "R2={case}/c.npz", "R1={case}/c.npz", "--team", "{kit}/team.yaml",
                             "--poses", "{kit}/poses.yaml", "--map", "{kit}/map.npz", "-o", "{case}/j.npz"],
         ["c.npz"],
         files={"c.npz": ctrl_mutation(setter(key, value))})
def joint_mutation(key, value):
    def build(kit, case=None):
        with np.load(kit / "joint.npz") as f:
            arrays = {k: f[k] for k in f.files}
        setter(key, value)(arrays)
        return npz_bytes(**arrays)
    return build


JOINT_MUTATIONS = [
    ("model-hovercraft", "r0_model", lambda m: np.array(json.dumps({**json.loads(str(m)), "model": "hovercraft"}))),
    ("model-list", "r0_model", np.array("[1]")), ("model-garbage", "r1_model", np.array("{x")),
    ("eta-length", "r0_eta", np.zeros(7)), ("shape-negative", "r1_shape", lambda v: -v),
    ("ids-missing", "ids", DELETE), ("d-shape", "d", np.zeros(3)), ("value-missing", "r0_value", DELETE),
    ("format", "format", np.array("symexp-joint/9")), ("target-string", "r0_target", np.array("box")),
]
for name, key, value in JOINT_MUTATIONS:
    case(f"verify-joint-{name}", ["verify", "{case}/j.npz", "--map", "{kit}/map.npz"], ["j.npz"],
         files={"j.npz": joint_mutation(key, value)})
case("verify-garbage", ["verify", "{case}/c.npz", "--map", "{kit}/map.npz"], ["c.npz"], files={"c.npz": b"xx"})
case("verify-missing", ["verify", "{case}/none.npz", "--map", "{kit}/map.npz"], ["none.npz"])
COMPOSE = ["compose", "R2={kit}/ctrl.npz", "--team", "{kit}/team.yaml", "--poses", "{kit}/poses.yaml",
           "-o", "{case}/j.npz"]
PAPER = [*COMPOSE, "--coordination", "paper", "--map", "{kit}/map.npz"]
case("compose-unknown-id", ["compose", "R9={kit}/ctrl.npz", *COMPOSE[2:]], ["team.yaml", "R9"])
case("compose-max-combinations-negative", [*COMPOSE, "--max-combinations", "-1"], ["--max-combinations"])
case("compose-max-combinations-zero", [*COMPOSE, "--max-combinations", "0"], ["--max-combinations"])
case("compose-max-states-zero", [*COMPOSE, "--max-states", "0"], ["--max-states"])
case("compose-first-speed-nan", [*COMPOSE, "--first-speed", "nan"], ["--first-speed"])
case("compose-max-wall-inf", [*COMPOSE, "--max-wall", "inf"], ["--max-wall"])
case("compose-targets-malformed", [*PAPER, "--targets", "{case}/t.json"],
     ["t.json", "rank"], files={"t.json": json.dumps({"robots": {"R2": [{"rank": "x", "T": [[1, 1], [2, 2]]}]}})})
case("compose-targets-other-map", [*PAPER, "--targets", "{case}/t.json"],
     ["t.json", "map_digest"], files={"t.json": json.dumps({"map_digest": "0" * 64, "robots": {}})})

# ---------------------------------------------------------------------------------------------- simulate
SIM = ["simulate", "{kit}/map.npz", "--team", "{kit}/team.yaml", "--planner", "frontier", "-o", "{case}/ep"]
for option, value in [("--max-time", "-5"), ("--max-time", "nan"), ("--max-time", "inf"), ("--max-time", "0"),
                      ("--stall-limit", "inf"), ("--stall-limit", "nan"), ("--stall-limit", "-1"),
                      ("--max-wall", "0"), ("--max-wall", "nan"), ("--max-wall", "-3")]:
    case(f"simulate{option}={value}", [*SIM, option, value], [option])
case("simulate-starts-too-close", [*SIM, "--starts", "{case}/s.yaml"], ["s.yaml", "R1-R2"],
     files={"s.yaml": "R1: [1, 1]\nR2: [1.1, 1]\n"})
case("simulate-output-is-a-file", [*SIM[:-1], "{case}/afile"], ["afile"], files={"afile": "x"})

# ----------------------------------------------------------------------------------------------- sweeps
SPEC = {"team": "TEAM", "max_time": 10, "planners": ["frontier"], "seeds": [0],
        "maps": [{"path": "MAP", "name": "rooms", "starts": [{"name": "a", "poses": {"R1": [1, 1], "R2": [3, 1]}}]}]}


def spec_text(key, value):
    def build(kit, case=None):
        spec = mutate(SPEC, key, value)
        text = yaml.safe_dump(spec).replace("TEAM", str(kit / "team.yaml")).replace("MAP", str(kit / "map.npz"))
        return text
    return build


SWEEP = ["sweep", "{case}/spec.yaml", "-o", "{case}/out"]
for key, value in [("max_time", -1), ("max_time", NAN), ("stall_limit", INF), ("seeds", -1), ("seeds", [1, 1]),
                   ("seeds", 10 ** 9), ("seeds", "x"), ("planners", []), ("planners", ["a b"]), ("extra", 1),
                   ("maps", []), ("maps.0.path", "/nonexistent.yaml"), ("maps.0.starts", []),
                   ("maps.0.starts.0", {"name": "r", "random": 1_000_000, "seed": 1}),
                   ("maps.0.starts.0", {"name": "r", "random": 2}),
                   ("maps.0.starts.0.poses", {"R1": [1, 1], "R2": [1.1, 1]}), ("team", DELETE)]:
    case(f"sweep-{key}={value if value is not DELETE else 'DELETE'!r}", SWEEP, ["spec.yaml"],
         files={"spec.yaml": spec_text(key, value)})
for address in ("tcp://", "http://host:8786", "tcp://host:99999", "tcp://host", "tcp://a b:1", "localhost:8786"):
    case(f"sweep-scheduler={address}", [*SWEEP, "--scheduler", address], ["--scheduler"],
         files={"spec.yaml": spec_text("extra_never", DELETE)})
case("sweep-tls-without-security", [*SWEEP, "--scheduler", "tls://host:8786"], ["--scheduler", "--security"],
     files={"spec.yaml": spec_text("x", DELETE)})
case("sweep-security-with-tcp", [*SWEEP, "--scheduler", "tcp://host:8786", "--security", "{case}/s.yaml"],
     ["--security"], files={"spec.yaml": spec_text("x", DELETE), "s.yaml": "ca_file: a\n"})
case("sweep-security-missing-key", [*SWEEP, "--scheduler", "tls://host:8786", "--security", "{case}/s.yaml"],
     ["s.yaml", "cert"], files={"spec.yaml": spec_text("x", DELETE), "s.yaml": "ca_file: s.yaml\n"})
case("sweep-security-unknown-key", [*SWEEP, "--scheduler", "tls://host:8786", "--security", "{case}/s.yaml"],
     ["s.yaml", "password"], files={"spec.yaml": spec_text("x", DELETE), "s.yaml": "password: x\n"})
case("sweep-workers-and-scheduler", [*SWEEP, "--scheduler", "tcp://h:1", "--workers", "2"], ["--workers"],
     files={"spec.yaml": spec_text("x", DELETE)})

# ------------------------------------------------------------------------------------- report, options
case("report-missing-path", ["report", "{case}/none", "-o", "{case}/r"], ["none", "not found"])
case("report-only-killed", ["report", "{case}/killed", "-o", "{case}/r"], ["no episodes"],
     files={"killed/decisions/0001/decision.json": "{}"})
for value in ("abc", "0", "-1G", "1K"):
    case(f"max-memory={value}", ["--max-memory", value, "info", "{kit}/map.npz"], ["--max-memory"])


# ---------------------------------------------------------------------------------------------- runner
def materialize(c: Case, kit: Path, folder: Path) -> None:
    for name, content in c.files.items():
        if callable(content):
            content = content(kit, folder)
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def check_one_line(stderr: str, code: int, names) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    line = lines[0]
    assert line.startswith("symexp: error:" if code == 2 else "symexp: failed:"), line
    assert "Traceback" not in stderr
    for name in names:
        assert name in line, (name, line)
    return line


def test_there_are_enough_cases():
    assert len(CASES) + len(MEMORY_CASES) >= 150, len(CASES) + len(MEMORY_CASES)
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_bad_input(c: Case, kit, tmp_path, monkeypatch):
    folder = tmp_path / "case"
    folder.mkdir()
    materialize(c, kit, folder)
    before, kit_before = files_under(folder), files_under(kit)
    spool = tmp_path / "tmpdir"
    spool.mkdir()
    monkeypatch.setenv("TMPDIR", str(spool))
    monkeypatch.setattr("tempfile.tempdir", None)
    args = [a.replace("{kit}", str(kit)).replace("{case}", str(folder)) for a in c.args]
    result = CliRunner().invoke(main, ["-q", *args], input=c.stdin)
    assert result.exit_code == c.code, (result.exit_code, result.stderr, result.exception)
    check_one_line(result.stderr, c.code, c.names)
    assert files_under(folder) == before, files_under(folder) - before  # nothing left behind
    assert files_under(kit) == kit_before
    assert not list(spool.iterdir())  # no temporary files outside the destination


# ------------------------------------------------------------------------------ memory, in a subprocess
def png_header(width: int, height: int) -> bytes:
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 1000)) + \
        chunk(b"IEND", b"")


def huge_npz(path: Path, shape) -> None:
    """An .npz whose occ array declares ``shape`` but holds no data (a decompression bomb in effect)."""
    header = {"descr": "|i1", "fortran_order": False, "shape": tuple(shape)}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("occ.npy", buf.getvalue())
        zf.writestr("resolution.npy", npz_member(np.array(0.05)))
        zf.writestr("origin.npy", npz_member(np.zeros(2)))
        zf.writestr("digest.npy", npz_member(np.array("0" * 64)))


def npz_member(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


MEMORY_CASES = {
    # id: (args, code, names)
    "png-30000-squared": (["info", "{m}/big_png.yaml"], 2, ["big.png", "memory budget"]),
    "npz-40000-squared": (["info", "{m}/big.npz"], 2, ["big.npz", "memory budget"]),
    "eta-1e-4": (["synth", "{m}/map.npz", "--robot", "{m}/fine.yaml", "--target", "1.5,2,1,1.5", "-o",
                  "{m}/o.npz"], 2, ["fine.yaml", "eta", "memory budget"]),
    "input-step-1e-7": (["synth", "{m}/map.npz", "--robot", "{m}/step.yaml", "--target", "1.5,2,1,1.5", "-o",
                         "{m}/o.npz"], 2, ["step.yaml", "inputs.vx.step"]),
    "alias-bomb": (["synth", "{m}/map.npz", "--robot", "{m}/bomb.yaml", "--target", "1.5,2,1,1.5", "-o",
                    "{m}/o.npz"], 2, ["bomb.yaml", "alias"]),
    "random-1e6": (["sweep", "{m}/random.yaml", "-o", "{m}/out"], 2, ["random.yaml", "random"]),
    "controller-huge-value": (["verify", "{m}/huge_ctrl.npz", "--map", "{m}/map.npz"], 2,
                              ["huge_ctrl.npz", "memory budget"]),
    "max-memory-refuses-synthesis": (["--max-memory", "2M", "synth", "{m}/map.npz", "--robot", "{m}/unicycle.yaml",
                                      "--target", "1.5,2,1,1.5", "-o", "{m}/o.npz"], 2,
                                     ["unicycle.yaml", "memory budget of 2.0 MiB"]),
    "sparse-pgm-6gb": (["info", "{m}/sparse.yaml"], 0, []),
}
DRIVER = textwrap.dedent("""
    import json, resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    from click.testing import CliRunner
    from symexp_cli.cli import main
    out = {}
    for name, args in json.loads(sys.argv[1]).items():
        r = CliRunner().invoke(main, ["-q", *args])
        out[name] = {"code": r.exit_code, "stderr": r.stderr, "exc": repr(r.exception)}
    print(json.dumps(out))
""")


@pytest.fixture(scope="module")
def memory_results(kit, tmp_path_factory):
    m = tmp_path_factory.mktemp("memory")
    shutil.copy(kit / "map.npz", m / "map.npz")
    shutil.copy(kit / "unicycle.yaml", m / "unicycle.yaml")
    (m / "big.png").write_bytes(png_header(30000, 30000))
    (m / "big_png.yaml").write_text(yaml.safe_dump({**MAP_YAML, "image": "big.png"}))
    huge_npz(m / "big.npz", (40000, 40000))
    (m / "fine.yaml").write_text(yaml.safe_dump({**OMNI, "eta": [1e-4, 1e-4]}))
    (m / "step.yaml").write_text(yaml.safe_dump(mutate(OMNI, "inputs.vx.step", 1e-7)))
    (m / "bomb.yaml").write_text(BOMB)
    (m / "random.yaml").write_text(spec_text("maps.0.starts.0", {"name": "r", "random": 1_000_000, "seed": 1})(kit))
    with np.load(kit / "ctrl.npz") as f:
        arrays = {k: f[k] for k in f.files}
    with zipfile.ZipFile(m / "huge_ctrl.npz", "w") as zf:
        for k, v in arrays.items():
            if k == "value":
                buf = io.BytesIO()
                np.lib.format.write_array_header_1_0(buf, {"descr": "<i4", "fortran_order": False,
                                                           "shape": (60000, 60000)})
                zf.writestr("value.npy", buf.getvalue())
            else:
                zf.writestr(f"{k}.npy", npz_member(v))
    pgm = m / "sparse.pgm"
    with open(pgm, "wb") as fh:
        fh.write(b"P5\n50 50\n255\n" + b"\xfe" * 2500)
        fh.truncate(6 * 1024 ** 3)  # sparse: 6 GB on paper, a few KB on disk
    (m / "sparse.yaml").write_text(yaml.safe_dump({**MAP_YAML, "image": "sparse.pgm"}))
    cases = {name: [a.replace("{m}", str(m)) for a in args] for name, (args, _, _) in MEMORY_CASES.items()}
    before = files_under(m)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(cases)], capture_output=True, text=True,
                          timeout=120, env={k: v for k, v in os.environ.items() if k != "SYMEXP_MAX_MEMORY"})
    assert proc.returncode == 0, proc.stderr
    results = json.loads(proc.stdout.strip().splitlines()[-1])
    return results, time.monotonic() - t0, before, m


@pytest.mark.parametrize("name", list(MEMORY_CASES))
def test_memory_case(name, memory_results):
    results, wall, before, m = memory_results
    _, code, names = MEMORY_CASES[name]
    r = results[name]
    assert r["code"] == code, r
    if code:
        check_one_line(r["stderr"], code, names)
    assert files_under(m) == before
    assert wall < 60


def test_memory_refusal_says_the_figure(memory_results):
    results, *_ = memory_results
    line = results["npz-40000-squared"]["stderr"]
    assert "needs about 28.3 GiB" in line and "GiB (set it with symexp --max-memory)" in line


# -------------------------------------------------------------------------------------- a killed sweep
def test_kill_9_of_a_sweep_takes_its_workers_along_and_a_rerun_completes(kit, tmp_path):
    spec = mutate(SPEC, "planners", ["symbolic"])
    spec["max_time"] = 20
    spec["maps"][0]["starts"].append({"name": "b", "poses": {"R1": [1, 1], "R2": [3.5, 2.5]}})
    text = yaml.safe_dump(spec).replace("TEAM", str(kit / "team.yaml")).replace("MAP", str(kit / "map.npz"))
    (tmp_path / "spec.yaml").write_text(text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "symexp_cli", "-q", "sweep", str(tmp_path / "spec.yaml"), "-o", str(out),
           "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 90
    pids = set()
    while time.monotonic() < deadline and proc.poll() is None:
        tmps = list((out / "episodes").glob(".tmp-*")) if (out / "episodes").is_dir() else []
        pids = {int(p.name.rsplit("-", 1)[1]) for p in tmps}
        if pids:
            break
        time.sleep(0.1)
    assert pids, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return not Path(f"/proc/{pid}/stat").exists() or Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"

    gone_by = time.monotonic() + 15
    while time.monotonic() < gone_by and any(alive(p) for p in pids):
        time.sleep(0.1)
    assert not any(alive(p) for p in pids), "orphaned sweep workers still running"
    json.loads((out / "sweep.json").read_text())  # consistent: a complete JSON document

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert rerun.returncode == 0, rerun.stderr
    data = json.loads((out / "sweep.json").read_text())
    assert data["counts"] == {"done": 2, "failed": 0, "pending": 0} and data["finished"]
    assert not list((out / "episodes").glob(".tmp-*"))
    assert len((out / "summary.csv").read_text().splitlines()) == 3


# ------------------------------------------------------------------------- nothing partial on a failure
def full_disk(*args, **kwargs):
    raise OSError(28, "No space left on device")


def test_simulate_on_a_full_disk_leaves_no_folder(kit, tmp_path, monkeypatch):
    monkeypatch.setattr("symexp_cli.sim.episode.write_episode", full_disk)
    out = tmp_path / "ep"
    result = CliRunner().invoke(main, ["-q", "simulate", str(kit / "map.npz"), "--team", str(kit / "team.yaml"),
                                       "--planner", "frontier", "--max-time", "5", "-o", str(out)])
    assert result.exit_code == 1, result.output
    check_one_line(result.stderr, 1, ["ep", "No space left"])
    assert not out.exists()


def test_report_on_a_full_disk_leaves_nothing(kit, tmp_path, monkeypatch):
    ep = tmp_path / "ep"
    ok = CliRunner().invoke(main, ["-q", "simulate", str(kit / "map.npz"), "--team", str(kit / "team.yaml"),
                                   "--planner", "frontier", "--max-time", "5", "-o", str(ep)])
    assert ok.exit_code == 0, ok.output
    from symexp_cli.experiments import report

    calls = {"n": 0}

    def late_failure(records):  # after summary.csv, stats.csv and two figures were written
        calls["n"] += 1
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(report, "figure_synthesis", late_failure)
    out = tmp_path / "deep" / "report"
    result = CliRunner().invoke(main, ["-q", "report", str(ep), "-o", str(out)])
    assert calls["n"] == 1 and result.exit_code == 1, result.output
    assert not (tmp_path / "deep").exists()


def test_targets_png_failure_leaves_no_targets_json(kit, tmp_path):
    (tmp_path / "afile").write_text("x")
    result = CliRunner().invoke(main, ["-q", "targets", str(kit / "map.npz"), "--team", str(kit / "team.yaml"),
                                       "-o", str(tmp_path / "t.json"), "--png", str(tmp_path / "afile" / "t.png")])
    assert result.exit_code == 2
    check_one_line(result.stderr, 2, ["afile", "not a folder"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_a_temporary_output_left_by_a_killed_process_is_removed_by_the_next_write(tmp_path):
    from symexp_cli.fileio import write_text

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".c.npz.{dead}.abc123.tmp"  # what a kill -9 between write and rename leaves
    stale.write_text("half")
    live = tmp_path / f".c.npz.{os.getppid()}.def456.tmp"  # a write in progress elsewhere: kept
    live.write_text("busy")
    write_text(tmp_path / "c.npz", "done")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["c.npz", live.name])
