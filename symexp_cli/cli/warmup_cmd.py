"""`symexp warmup`: the synthesis kernels compiled ahead of time, so that a first run is not a cold one
(library: ``aot``, ``aot_build``)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log


@click.command()
@click.option("--force", is_flag=True, help="Build again even when the build is current.")
@json_option
def warmup(force, as_json):
    """Compile the synthesis kernels ahead of time (`make` runs this after installing).

    numba's kernels of synthesis and of the geodesic fields are compiled into one extension module in the
    installed package (symexp_cli/aot_kernels/; it needs a C compiler), so `symexp synth` and every synthesis
    of an episode run them without numba's start-up (about half a second a process). Nothing is done while
    the build is current; after a change to a kernel, or without a build, runs use numba's own cache, with
    the same results.

    \b
      $ symexp warmup --json
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from .. import aot
    from ..errors import SymexpFailure
    from ..symbolic import domains, synthesis  # noqa: F401  (they register the kernels: synthesis, geodesics)

    def failed(exc):
        why = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return SymexpFailure(f"no kernels compiled ahead of time ({why}); runs use numba's cache")

    try:
        # lazy: numba.pycc, and setuptools under it, load only to build
        from .. import aot_build
    except ImportError as exc:  # numba.pycc needs setuptools at run time
        raise failed(exc) from None
    folder = aot.build_dir()
    summary = {"folder": str(folder), "kernels": sorted(aot.REGISTRY), "built": False}
    if force or not aot_build.is_current(folder):
        log(f"symexp warmup: compiling {len(aot.REGISTRY)} kernels ahead of time into {folder}", level=1)
        try:
            summary.update(aot_build.build(folder), built=True)
        except Exception as exc:  # no C compiler (distutils' CompileError, LinkError), a read-only install
            raise failed(exc) from None
    if as_json:
        emit_json(summary)
    else:
        log(f"symexp warmup: {len(aot.REGISTRY)} kernels compiled ahead of time in {folder}", level=1)
