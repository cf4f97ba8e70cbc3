"""Options, logging and progress shared by the subcommands."""

from __future__ import annotations

import contextlib
import json
import sys
from dataclasses import dataclass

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


def emit_json(obj) -> None:
    """The ``--json`` summary: one line of JSON on stdout."""
    sys.stdout.write(json.dumps(obj, sort_keys=False) + "\n")
    sys.stdout.flush()


json_option = click.option("--json", "as_json", is_flag=True, help="Print a machine-readable summary line on stdout.")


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
