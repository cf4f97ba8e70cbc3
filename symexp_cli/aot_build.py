"""Build the ahead-of-time kernels of ``aot``: every registered kernel in one extension module, compiled with
``numba.pycc`` (it needs a C compiler) into ``aot.build_dir()``, beside a manifest of the kernels' digests.

``symexp warmup`` (run by ``make``) builds after importing the modules that register kernels. The build is
written to a temporary folder and moved into place, and the manifest is written last and atomically, so a
process loading kernels meanwhile sees the old build or the new one, never half of one. The module's name
carries a hash of the digests, so a new build never overwrites a file that a process has loaded; removing
the old one does not disturb such a process, and one that has not loaded it yet runs the njit kernels.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from numba.core.errors import NumbaPendingDeprecationWarning

from . import aot
from .fileio import write_json

# numba.pycc is "pending deprecation" since numba 0.57 with no replacement yet; it warns once, on import.
warnings.filterwarnings("ignore", category=NumbaPendingDeprecationWarning, message="The 'pycc' module")
from numba.pycc import CC  # noqa: E402


class _OverlappedCC(CC):
    """numba.pycc's compiler with its C helpers (about 3 s of C compiler on one core) compiled while numba
    compiles the kernels: the two are independent, and ``CC.compile`` runs one after the other."""

    def _compile_object_files(self, build_dir):
        with ThreadPoolExecutor(1) as pool:
            self._helpers = pool.submit(super()._compile_mixins, build_dir)
            objects = super()._compile_object_files(build_dir)
            self._helpers.result()  # wait, and raise the C compiler's error here
        return objects

    def _compile_mixins(self, build_dir):
        return self._helpers.result()


def is_current(folder: Path) -> bool:
    """Does ``folder`` hold a build of every registered kernel, each with its current digest?"""
    entries = aot.read_manifest(folder).get("kernels", {})
    return all(entries.get(name, {}).get("digest") == kernel.digest() for name, kernel in aot.REGISTRY.items())


def build(folder: Path) -> dict:
    """Compile every registered kernel into ``folder``; returns ``{"module", "kernels", "build_s"}``.

    Raises ``OSError`` or the toolchain's error (``distutils`` ``CompileError``/``LinkError``, both
    ``Exception``) when there is no C compiler; the folder is then left as it was.
    """
    t0 = time.perf_counter()
    kernels = list(aot.REGISTRY.values())
    digests = {k.name: k.digest() for k in kernels}
    name = "symexp_kernels_" + hashlib.sha256("".join(sorted(digests.values())).encode()).hexdigest()[:16]
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
        cc = _OverlappedCC(name)
        cc.output_dir = tmp
        exports = {}
        for n, kernel in enumerate(kernels):
            exports[kernel.name] = f"k{n}"
            cc.export(f"k{n}", kernel.signature)(kernel.dispatcher.py_func)
        cc.compile()
        shutil.move(str(Path(tmp) / cc.output_file), folder / cc.output_file)
    write_json(folder / aot.MANIFEST, {
        "module": cc.output_file,
        "kernels": {k: {"export": exports[k], "digest": digests[k]} for k in exports},
    })
    for old in folder.glob("symexp_kernels_*"):
        if old.name != cc.output_file:
            old.unlink(missing_ok=True)
    return {"module": str(folder / cc.output_file), "kernels": sorted(exports),
            "build_s": round(time.perf_counter() - t0, 2)}
