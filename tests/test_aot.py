"""Kernels compiled ahead of time (``aot``, ``aot_build``, ``symexp warmup``): the same controllers as before,
bit for bit, and the njit kernels wherever the build does not apply."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import symexp_cli
from symexp_cli import aot, aot_build
from symexp_cli.cli import main
from symexp_cli.maps.map_files import load_map
from symexp_cli.robots.robot import load_robot
from symexp_cli.symbolic.synthesis import synthesize

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "fixtures" / "reference_controller" / "r1_eta0.1.npz"  # SOURCE.txt: made before aot
SYNTHESIS = [k for name, k in aot.REGISTRY.items() if name.startswith("symexp_cli.symbolic.")]


@pytest.fixture(autouse=True)
def build_in_use(monkeypatch):
    monkeypatch.delenv("SYMEXP_NO_AOT", raising=False)


@pytest.fixture(scope="module")
def built():
    """The installation's build (made here where `make`'s warm-up did not)."""
    folder = aot.build_dir()
    if not aot_build.is_current(folder):
        aot_build.build(folder)
    return folder


def reference_problem():
    """bench/bench_synth.py's case r1_eta0.1, as REFERENCE was made."""
    return synthesize(load_map(ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"),
                      load_robot(ROOT / "bench" / "r1_reference.yaml"), (5.0, 5.6, 0.4, 1.0))


def refuse(*args):
    raise AssertionError("the njit dispatcher ran where the build applies")


def test_the_reference_controller_is_unchanged_ahead_of_time_and_with_njit(built, monkeypatch):
    assert len(SYNTHESIS) == 3
    for kernel in SYNTHESIS:
        monkeypatch.setattr(kernel, "_compiled", None)  # look the build up again
        assert kernel.compiled()
        monkeypatch.setattr(kernel, "dispatcher", refuse)
    ahead = reference_problem()
    monkeypatch.undo()
    for kernel in SYNTHESIS:
        monkeypatch.setattr(kernel, "_compiled", False)
    jit = reference_problem()
    with np.load(REFERENCE) as ref:
        for ctrl in (ahead, jit):
            assert np.array_equal(ctrl.grid.lower, ref["lower"]) and list(ctrl.grid.shape) == list(ref["shape"])
            assert np.array_equal(ctrl.value, ref["value"]) and np.array_equal(ctrl.best_input, ref["best_input"])
    assert ahead.stats["startup_s"] < 0.05  # a lookup; numba's cache load is about half a second


def test_a_build_of_other_code_is_not_run(built, tmp_path, monkeypatch):
    copy = tmp_path / "aot_kernels"
    shutil.copytree(built, copy)
    manifest = json.loads((copy / aot.MANIFEST).read_text())
    changed = "symexp_cli.symbolic.synthesis._reach_fixed_point"
    manifest["kernels"][changed]["digest"] = "0" * 64  # as if the kernel's source had changed since the build
    (copy / aot.MANIFEST).write_text(json.dumps(manifest))
    monkeypatch.setattr(aot, "build_dir", lambda: copy)
    for kernel in SYNTHESIS:
        monkeypatch.setattr(kernel, "_compiled", None)
    assert {k.name: bool(k.compiled()) for k in SYNTHESIS} == {k.name: k.name != changed for k in SYNTHESIS}
    assert not aot_build.is_current(copy) and aot_build.is_current(built)
    monkeypatch.setenv("SYMEXP_NO_AOT", "1")
    for kernel in SYNTHESIS:
        monkeypatch.setattr(kernel, "_compiled", None)
    assert not any(k.compiled() for k in SYNTHESIS)


def test_the_digest_covers_the_kernels_callees_and_constants():
    kernel = aot.REGISTRY["symexp_cli.symbolic.synthesis._init_counters"]
    files, constants = aot.dependencies(kernel.dispatcher.py_func)
    assert {Path(f).name for f in files} == {"synthesis.py", "raster.py"}  # box_sum lives in maps.raster
    assert constants == {"symexp_cli.symbolic.synthesis._SENTINEL": "65535"}


def test_arguments_of_other_types_run_the_njit_kernel(built):
    kernel = aot.REGISTRY["symexp_cli.symbolic.abstraction._dominated"]
    assert kernel.compiled()
    rng = np.random.default_rng(0)
    succ = np.sort(rng.integers(-3, 4, size=(5, 40, 6)), axis=-1).astype(np.int32)
    check = np.sort(rng.integers(-3, 4, size=(5, 40, 4)), axis=-1).astype(np.int32)
    expected = kernel.dispatcher(succ, check, 5)
    assert np.array_equal(kernel(succ, check, 5), expected)
    # the compiled wrapper does not check types (it would crash): these go to the dispatcher
    for args in ((succ.astype(np.int64), check, 5), (np.asfortranarray(succ), check, 5), (succ, check, 5.0)):
        assert np.array_equal(kernel(*args), expected)


def test_warmup_without_a_compiler_fails_in_one_line(tmp_path, monkeypatch):
    def no_compiler(folder):
        raise OSError("command 'gcc' failed: No such file or directory")

    monkeypatch.setattr(aot, "build_dir", lambda: tmp_path)  # no build there
    monkeypatch.setattr(aot_build, "build", no_compiler)
    result = CliRunner().invoke(main, ["warmup", "--json"])
    assert result.exit_code == 1 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "gcc" in result.stderr and "numba's cache" in result.stderr


def test_warmup_without_setuptools_fails_in_one_line(monkeypatch):
    monkeypatch.delattr(symexp_cli, "aot_build")
    monkeypatch.setitem(sys.modules, "symexp_cli.aot_build", None)  # as where numba.pycc cannot import
    result = CliRunner().invoke(main, ["warmup"])
    assert result.exit_code == 1 and result.stderr.count("\n") == 1 and "no kernels compiled" in result.stderr


def test_a_synth_process_loads_no_numba_dispatcher_and_no_scipy(built, tmp_path):
    """What the start-up profile of issue 25 found: numba's registries (with numba.np.arraymath, which imports
    scipy.linalg for a BLAS check) load with the first njit kernel, and scipy.ndimage takes as long as numba's
    import. With the build current, a synth process needs neither (the benchmark times it)."""
    code = ("import sys\nfrom symexp_cli.cli import main\ntry:\n    main()\nexcept SystemExit as e:\n"
            "    assert not e.code\nprint(' '.join(m for m in sys.modules if m.startswith(('scipy.', 'numba.np.'))))")
    args = ["synth", str(ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"), "--robot",
            str(ROOT / "bench" / "r1_reference.yaml"), "--target", "5.0,5.6,0.4,1.0", "-o", str(tmp_path / "c.npz")]
    proc = subprocess.run([sys.executable, "-c", code, *args, "-q"], capture_output=True, text=True, timeout=300,
                          env={k: v for k, v in os.environ.items() if k != "SYMEXP_NO_AOT"})
    assert proc.returncode == 0, proc.stderr
    loaded = set(proc.stdout.split())
    assert not loaded & {"scipy.linalg", "scipy.ndimage", "numba.np.arraymath"}, sorted(loaded)
