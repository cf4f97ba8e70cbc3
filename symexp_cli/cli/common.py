"""Options, logging and progress shared by the subcommands."""

from __future__ import annotations

import contextlib
import json
import sys

import click

_VERBOSITY = 0


def set_verbosity(level: int) -> None:
    global _VERBOSITY
    _VERBOSITY = level


def verbosity() -> int:
    return _VERBOSITY


def log(message: str, level: int = 0) -> None:
    """Log to stderr unless ``-q`` (level 0 = normal, 1 = ``-v``)."""
    if _VERBOSITY >= level:
        click.echo(message, err=True)


def emit_json(obj) -> None:
    """The ``--json`` summary: one line of JSON on stdout."""
    sys.stdout.write(json.dumps(obj, sort_keys=False) + "\n")
    sys.stdout.flush()


@contextlib.contextmanager
def progress(length: int, label: str):
    """A progress bar on stderr when it is a terminal, silent in pipes and under ``-q``.

    Yields a callable ``advance(n=1)``.
    """
    if _VERBOSITY < 0 or not sys.stderr.isatty():
        yield lambda n=1: None
        return
    with click.progressbar(length=length, label=label, file=sys.stderr) as bar:
        yield bar.update


json_option = click.option("--json", "as_json", is_flag=True, help="Print a machine-readable summary line on stdout.")


@contextlib.contextmanager
def progress_callback(label: str):
    """A ``report(done, total)`` callback drawing a progress bar on stderr (terminal only, not under ``-q``)."""
    if _VERBOSITY < 0 or not sys.stderr.isatty():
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
