"""Every example of the `--help` texts and of the README (the `$ ` lines) runs verbatim, in order, against the
bundled maps and configs, in a fresh working folder per help text that holds the inputs the examples name
(map.npz = maps/arena_rooms/partial.yaml, targets.json, poses.yaml/json, ctrl/R*.npz, R1.npz, R2.npz, joint.npz, an
episode folder live/ and its rosbag2 export slam_run/).

A line that is one plain `symexp` command (no pipe, redirection, loop, `&&` or glob) runs in this process through
click with the same argv, in the same working folder: the shell and a process add nothing to check there, and
each process would load numba's kernels again. Every other line runs through bash, where the installed `symexp`
entry point is first on PATH (the pipes and loops run it as a process).

Only what needs a ROS installation or a live robot is not run, and it is named here: the parts of a line
(split at `&&`) that start with one of ``EXTERNAL`` and the `symexp run --rosbridge` lines (they need a
rosbridge server; live/ stands for what they write). The test checks that nothing else is left out."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from symexp_cli.cli import main

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
EXTERNAL = ("ros2", "foxglove-studio")
NEEDS_SERVER = "symexp run --rosbridge "
SHELL_SYNTAX = re.compile(r"[|&;<>()$`*?\[\]{}~]|\bfor\b")  # what only a shell can run
POSES = {"R1": [1.0, 1.0, 0.0], "R2": [3.0, 1.0], "R3": [3.0, 3.0]}  # configs/teams/paper3.yaml's starts


def examples(text: str) -> list[str]:
    """The `$ ` lines of ``text``, each joined with its backslash continuation lines."""
    out, current = [], None
    for raw in text.splitlines():
        line = raw.strip()
        if current is not None:
            current += " " + line.rstrip("\\").strip()
            if not line.endswith("\\"):
                out.append(current)
                current = None
            continue
        if line.startswith("$ "):
            body = line[2:]
            if body.endswith("\\"):
                current = body.rstrip("\\").strip()
            else:
                out.append(body)
    return out


def help_texts() -> dict:
    texts = {"symexp": main.help or ""}
    for name, cmd in sorted(main.commands.items()):
        texts[name] = cmd.help or ""
    return texts


def readme_examples() -> list[str]:
    blocks = re.findall(r"```(?:[a-z]*)\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)
    return [e for b in blocks for e in examples(b)]


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
    return env


def sh(cwd: Path, command: str) -> tuple[int, str, str]:
    """Run one example line in ``cwd`` (module docstring): ``(exit code, stdout, stderr)``."""
    argv = None if SHELL_SYNTAX.search(command) else shlex.split(command, comments=True)
    if argv and argv[0] == "symexp":
        with pytest.MonkeyPatch.context() as mp:
            mp.chdir(cwd)
            res = CliRunner().invoke(main, argv[1:])
        error = "" if res.exception is None or isinstance(res.exception, SystemExit) else repr(res.exception)
        return res.exit_code, res.stdout, res.stderr + error
    res = subprocess.run(["bash", "-c", "set -eo pipefail; " + command], cwd=cwd, env=_env(),
                         capture_output=True, text=True, timeout=600)
    return res.returncode, res.stdout, res.stderr


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The files the examples name, made by symexp itself from the bundled map and team."""
    import json

    import yaml

    d = tmp_path_factory.mktemp("example_inputs")
    (d / "poses.yaml").write_text(yaml.safe_dump(POSES))
    (d / "poses.json").write_text(json.dumps(POSES))
    (d / "ctrl").mkdir()
    _link(d)
    setup = [
        "symexp ingest maps/arena_rooms/partial.yaml -o map.npz -q",
        "symexp targets map.npz --team configs/teams/paper3.yaml -o targets.json -q",
        *(f"symexp synth map.npz --robot configs/robots/{r}.yaml --targets targets.json --id {i} -o ctrl/{i}.npz -q"
          for i, r in (("R1", "r1_unicycle"), ("R2", "r2_omni"), ("R3", "r3_omni"))),
        "symexp compose ctrl/R1.npz ctrl/R2.npz ctrl/R3.npz --team configs/teams/paper3.yaml --poses poses.json "
        "--map map.npz --targets targets.json -o joint.npz -q",
        "symexp synth maps/arena_blocks/arena_blocks.yaml --robot configs/robots/r1_unicycle.yaml "
        "--target 5.0,5.6,0.4,1.0 --start 0.5,0.5,0 -o R1.npz -q",
        "symexp synth map.npz --robot configs/robots/r2_omni.yaml --targets targets.json --id R2 -o R2.npz -q",
        "symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/duo.yaml --planner frontier "
        "--max-time 10 -o live -q",
        "symexp export live -o slam_run/ -q",
    ]
    for command in setup:
        code, _, stderr = sh(d, command)
        assert code == 0, f"{command}\n{stderr}"
    return d


def _link(d: Path) -> None:
    for name in ("maps", "configs"):
        if not (d / name).exists():
            (d / name).symlink_to(REPO / name)


def runnable(command: str) -> tuple[str | None, list[str]]:
    """``(what to run, the parts left out)`` of an example line (module docstring)."""
    if command.startswith(NEEDS_SERVER):
        return None, [command]
    parts = [p.strip() for p in command.split(" && ")]
    keep = [p for p in parts if p.split()[0] not in EXTERNAL]
    return (" && ".join(keep) if keep else None), [p for p in parts if p not in keep]


def test_only_ros_tools_and_live_servers_are_left_out():
    assert runnable("symexp export ep/ -o ep.mcap && foxglove-studio ep.mcap") == \
        ("symexp export ep/ -o ep.mcap", ["foxglove-studio ep.mcap"])
    assert runnable("symexp info m.npz && echo ok") == ("symexp info m.npz && echo ok", [])
    left = [p for t in [*help_texts().values()] for c in examples(t) for p in runnable(c)[1]]
    left += [p for c in readme_examples() for p in runnable(c)[1]]
    assert all(p.split()[0] in EXTERNAL or p.startswith(NEEDS_SERVER) for p in left), left


OUTPUT = re.compile(r"(?:^|\s)(?:-o|--output|--png|--ros)\s+(\S+)")


def _run_all(commands, inputs: Path, work: Path) -> None:
    """Run ``commands`` in a copy of ``inputs`` without the files they write themselves: an existing output is
    refused without --overwrite (README, "Conventions"), and the examples make their own."""
    shutil.copytree(inputs, work, symlinks=True)
    for name in {m for c in commands for m in OUTPUT.findall(runnable(c)[0] or "") if m != "-"}:
        target = work / name
        if target.is_file() or target.is_symlink():
            target.unlink()
        elif target.is_dir():
            shutil.rmtree(target)
    for command in commands:
        command, _ = runnable(command)
        if command is None:
            continue
        code, stdout, stderr = sh(work, command)
        assert code == 0, f"example failed: $ {command}\nstdout: {stdout[-2000:]}\nstderr: {stderr[-2000:]}"


def test_examples_are_found():
    texts = help_texts()
    assert len(texts) == len(main.commands) + 1 >= 12 and all(examples(t) for t in texts.values()), \
        [k for k, t in texts.items() if not examples(t)]
    assert examples("  $ a \\\n      b\n  $ c\n") == ["a b", "c"]
    assert readme_examples()


@pytest.mark.parametrize("command", sorted(help_texts()))
def test_help_examples_run_verbatim(command, inputs, tmp_path):
    _run_all(examples(help_texts()[command]), inputs, tmp_path / "work")


def test_readme_examples_run_verbatim(inputs, tmp_path):
    _run_all(readme_examples(), inputs, tmp_path / "work")


def test_no_reference_to_documents_that_are_not_shipped():
    for name, text in help_texts().items():
        assert "DESIGN" not in text, name
