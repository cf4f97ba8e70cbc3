"""Numba kernels compiled ahead of time, so that a short run does not pay numba's start-up (beyond the paper).

A kernel loaded from numba's cache still costs a process about half a second the first time one is called:
numba builds its typing and target registries and imports ``scipy.linalg`` for its BLAS check, for a kernel
that needs neither (issue 25 profiles it; a second and third kernel then load in milliseconds, so fewer,
larger kernels would not help). ``ahead_of_time(signature)`` registers an ``njit`` kernel for one extension
module that ``symexp warmup`` (run by ``make``; ``aot_build``) compiles with ``numba.pycc`` into the installed
package (``build_dir``). A call then runs the compiled function, without numba's dispatcher.

The kernel stays an ordinary ``njit`` function and the fallback is always there: a call whose argument types
are not exactly the signature's, a kernel whose digest (its source file, the files of the ``njit`` functions
it calls, the constants it reads, the signature and the versions of Python, numba and numpy) differs from the
build's, or no build at all, runs the ``njit`` dispatcher, which gives the same results. A registered kernel
is called from Python only, never from another kernel.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import platform
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np
from numba.core import sigutils

MANIFEST = "manifest.json"
REGISTRY: dict[str, "AheadOfTime"] = {}
"""Every registered kernel by its qualified name (``module.function``), in registration order."""


class AheadOfTime:
    """An ``njit`` kernel with one signature that may be compiled ahead of time (``ahead_of_time``)."""

    def __init__(self, dispatcher, signature: str):
        self.dispatcher = dispatcher
        self.signature = signature
        self.arg_types, _ = sigutils.normalize_signature(signature)
        self.name = f"{dispatcher.py_func.__module__}.{dispatcher.py_func.__qualname__}"
        self.__doc__ = dispatcher.py_func.__doc__
        self._compiled = None  # None: not looked up yet; False: no current build

    def __call__(self, *args):
        compiled = self.compiled()
        if compiled and len(args) == len(self.arg_types) and all(
                nb.typeof(a) == t for a, t in zip(args, self.arg_types)):
            return compiled(*args)  # exact types only: the compiled wrapper does not check them
        return self.dispatcher(*args)

    def compiled(self):
        """The function of the current ahead-of-time build, or ``False`` where there is none."""
        if self._compiled is None:
            self._compiled = _load(self) or False
        return self._compiled

    def digest(self) -> str:
        """What the compiled code depends on; a build is used only while this is unchanged."""
        files, constants = dependencies(self.dispatcher.py_func)
        h = hashlib.sha256()
        h.update(f"{self.name}|{self.signature}|python {sys.version}|{platform.machine()}|numba {nb.__version__}|"
                 f"numpy {np.__version__}|{sorted(constants.items())}".encode())
        for path in sorted(files):
            h.update(Path(path).read_bytes())
        return h.hexdigest()

    def prepare(self) -> float:
        """Make the kernel ready to run and return the seconds it took: the build's function looked up, or
        else the ``njit`` dispatcher compiled (or loaded from numba's cache) for the signature. A caller
        times this as start-up, apart from its own work."""
        t0 = time.perf_counter()
        if not self.compiled():
            self.dispatcher.compile(self.signature)
        return time.perf_counter() - t0


def ahead_of_time(signature: str):
    """Decorator over ``numba.njit``: register the kernel for the ahead-of-time build with ``signature``
    (numba's notation, e.g. ``"b1[:, ::1](i4[:, :, ::1], i8)"``; arrays C-contiguous as the callers pass
    them)."""

    def register(dispatcher):
        kernel = AheadOfTime(dispatcher, signature)
        REGISTRY[kernel.name] = kernel
        return kernel

    return register


def prepare(package: str) -> float:
    """``AheadOfTime.prepare`` for every registered kernel of ``package`` (a module name prefix, e.g.
    ``symexp_cli.symbolic``): the seconds it took in all."""
    return sum(k.prepare() for name, k in REGISTRY.items() if name.startswith(package + "."))


def build_dir() -> Path:
    """Where the build lives: ``aot_kernels/<interpreter>-<machine>/`` beside this file, in the installed
    package, so that every process of the installation finds it, whatever its NUMBA_CACHE_DIR (``make`` sets
    one for its own runs; a shell has another)."""
    return Path(__file__).parent / "aot_kernels" / f"{sys.implementation.cache_tag}-{platform.machine()}"


def read_manifest(folder: Path) -> dict:
    """The build's manifest: ``{"module": file name, "kernels": {name: {"export", "digest"}}}`` (empty
    without a build)."""
    try:
        return json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}


_MODULES: dict[str, object] = {}  # the loaded build's extension module, by file path


def _load(kernel: AheadOfTime):
    """The current build's function for ``kernel``, or None (always None under ``SYMEXP_NO_AOT=1``, which
    the benchmark uses to time the njit kernels alone)."""
    if os.environ.get("SYMEXP_NO_AOT"):
        return None
    folder = build_dir()
    manifest = read_manifest(folder)
    entry = manifest.get("kernels", {}).get(kernel.name)
    if not entry or entry.get("digest") != kernel.digest():
        return None
    path = folder / manifest["module"]
    module = _MODULES.get(str(path))
    if module is None:
        spec = importlib.util.spec_from_file_location(path.name.split(".")[0], path)
        try:
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        except (ImportError, OSError):
            return None
        _MODULES[str(path)] = module
    return getattr(module, entry["export"], None)


def dependencies(func) -> tuple[set, dict]:
    """``(files, constants)`` that the compiled code of the Python function ``func`` depends on: the source
    files of ``func`` and, recursively, of the ``njit`` functions it calls, and the scalar globals they read
    (``{"module.NAME": repr}``), which numba freezes into the code."""
    files, constants, todo, seen = set(), {}, [func], set()
    while todo:
        f = todo.pop()
        if id(f) in seen:
            continue
        seen.add(id(f))
        files.add(f.__code__.co_filename)
        codes = [f.__code__]
        while codes:
            code = codes.pop()
            codes.extend(c for c in code.co_consts if hasattr(c, "co_names"))
            for name in code.co_names:
                value = f.__globals__.get(name)
                value = value.dispatcher if isinstance(value, AheadOfTime) else value
                if hasattr(value, "py_func"):
                    todo.append(value.py_func)
                elif isinstance(value, (bool, int, float, str, tuple, np.generic)):
                    constants[f"{f.__module__}.{name}"] = repr(value)
    return files, constants
