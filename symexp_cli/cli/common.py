"""Options, logging and progress shared by the subcommands.

The output convention of every command that writes (README, "Conventions"): an output that exists already
is refused (exit 2, one line naming it) unless ``--overwrite`` is given, checked before any work starts;
``-o -`` (stdout) is never refused. A folder output counts as existing when it is not empty. ``sweep`` is the
one exception by design: its folder is resumable, so a rerun continues it instead of replacing it.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import click


@dataclass
class Verbosity:
    """The ``-v`` count and the ``-q`` flag of one run of ``symexp``: the click context object, made with
    the group's context (``_SymexpGroup.make_context``) and shared by the subcommand's, so options given
    before and after the subcommand add to the same one."""

    verbose: int = 0
    quiet: bool = False

    @property
    def level(self) -> int:
        """-1 under ``-q``, else the number of ``-v``."""
        return -1 if self.quiet else self.verbose


def verbosity() -> int:
    """The verbosity of the running command (``Verbosity.level``); 0 outside a command (library use,
    workers)."""
    ctx = click.get_current_context(silent=True)
    obj = None if ctx is None else ctx.obj
    return obj.level if isinstance(obj, Verbosity) else 0


def _add_verbose(ctx, _param, value) -> None:
    if value:
        ctx.ensure_object(Verbosity).verbose += int(value)


def _add_quiet(ctx, _param, value) -> None:
    if value:
        ctx.ensure_object(Verbosity).quiet = True


def verbosity_options():
    """``-v``/``-q`` as options that add to the context's ``Verbosity`` (on the group and on every
    subcommand)."""
    return [
        click.Option(["-v", "--verbose"], count=True, expose_value=False, callback=_add_verbose,
                     help="More log output on stderr (repeatable)."),
        click.Option(["-q", "--quiet"], is_flag=True, expose_value=False, callback=_add_quiet,
                     help="No progress or log output; errors only."),
    ]


def log(message: str, level: int = 0) -> None:
    """Log to stderr unless ``-q`` (level 0 = normal, 1 = ``-v``)."""
    if verbosity() >= level:
        click.echo(message, err=True)


JSON_DIGITS = 15  # significant digits of a float in --json output: 5.1000000000000005 prints as 5.1, a time
# since 1970 keeps its milliseconds


def rounded(obj):
    """``obj`` with every float rounded to ``JSON_DIGITS`` significant digits (non-finite ones as null),
    through dicts, lists and tuples."""
    if isinstance(obj, float):
        return float(f"{obj:.{JSON_DIGITS}g}") if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v) for v in obj]
    return obj


def emit_json(obj) -> None:
    """The ``--json`` summary: one line of JSON on stdout, floats ``rounded``."""
    sys.stdout.write(json.dumps(rounded(obj), sort_keys=False) + "\n")
    sys.stdout.flush()


json_option = click.option("--json", "as_json", is_flag=True, help="Print a machine-readable summary line on stdout.")
overwrite_option = click.option("--overwrite", is_flag=True,
                                help="Replace an existing output (without it an existing output is refused).")


def refuse_existing(overwrite: bool, **outputs) -> None:
    """The output convention (module docstring): ``outputs`` maps an option name (``output`` for ``-o``) to
    its path, or to a list of the files it writes (a ROS map's .yaml and .pgm); a path that exists (a
    non-empty folder) is an ``InputError`` naming the option and the path unless ``overwrite``. None and
    ``-`` are skipped."""
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..errors import InputError

    if overwrite:
        return
    for option, paths in outputs.items():
        for path in paths if isinstance(paths, (list, tuple)) else [paths]:
            if path is None or str(path) == "-":
                continue
            p = Path(path)
            if p.is_dir() and not any(p.iterdir()):
                continue
            if p.exists() or p.is_symlink():
                flag = "-o" if option == "output" else "--" + option.replace("_", "-")
                raise InputError(f"{flag}: {p} exists already (give --overwrite to replace it, or a new name)")


@contextlib.contextmanager
def progress_callback(label: str):
    """A ``report(done, total)`` callback drawing a progress bar on stderr (terminal only, not under ``-q``)."""
    if verbosity() < 0 or not sys.stderr.isatty():
        yield None
        return
    state = {"bar": None, "done": 0}
    try:
        def report(done, total):
            if state["bar"] is None:
                state["bar"] = click.progressbar(length=max(int(total), 1), label=label, file=sys.stderr)
                state["bar"].__enter__()
            state["bar"].update(max(0, int(done) - state["done"]))
            state["done"] = int(done)

        yield report
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)
