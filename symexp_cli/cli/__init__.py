"""The ``symexp`` command: a click group with one small module per subcommand.

Only argument parsing, file reading and writing and error reporting live here; the logic is in the library.
Machine output goes to stdout, logs and progress to stderr. Exit codes: 0 success, 1 runtime failure
(no winning controller, ...), 2 bad usage or bad input.
"""

from __future__ import annotations

import gc
import sys

import click

from .. import __version__
from ..errors import InputError, SymexpFailure
from .animate_cmd import animate
from .common import Verbosity, verbosity, verbosity_options
from .compose_cmd import compose
from .export_cmd import export
from .maps_cmd import info, ingest, merge
from .report_cmd import report
from .run_cmd import run
from .simulate_cmd import simulate
from .sweep_cmd import sweep
from .synth_cmd import synth
from .targets_cmd import targets
from .verify_cmd import verify
from .warmup_cmd import warmup


class _SymexpGroup(click.Group):
    """Turn library errors into one-line messages and exit codes instead of tracebacks; the context object
    is the run's ``Verbosity``."""

    def make_context(self, info_name, args, parent=None, **extra):
        extra.setdefault("obj", Verbosity())
        return super().make_context(info_name, args, parent=parent, **extra)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except InputError as exc:
            click.echo(f"symexp: error: {exc}", err=True)
            sys.exit(2)
        except SymexpFailure as exc:
            click.echo(f"symexp: failed: {exc}", err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("symexp: interrupted", err=True)
            sys.exit(130)
        except click.UsageError as exc:  # one line, like every other error (the usage is in --help)
            command = f" {exc.ctx.info_name}" if exc.ctx is not None and exc.ctx.parent is not None else ""
            click.echo(f"symexp: error: {exc.format_message()} (see symexp{command} --help)", err=True)
            sys.exit(2)
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except OSError as exc:  # an output that cannot be written: a bad destination (2) or the disk (1)
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"symexp: error: {where}{exc.strerror or exc}", err=True)
            if verbosity() > 0:
                raise
            sys.exit(2 if isinstance(exc, (PermissionError, IsADirectoryError, NotADirectoryError,
                                           FileNotFoundError, FileExistsError)) else 1)
        except MemoryError:
            click.echo("symexp: failed: out of memory (lower --max-memory to refuse such jobs up front)", err=True)
            sys.exit(1)
        except Exception as exc:  # a bug: one line unless -v, which shows the traceback
            if verbosity() > 0:
                raise
            click.echo(f"symexp: internal error: {type(exc).__name__}: {exc} (rerun with -v for the traceback)",
                       err=True)
            sys.exit(1)


@click.group(cls=_SymexpGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="symexp")
@click.option("--max-memory", metavar="SIZE", envvar="SYMEXP_MAX_MEMORY",
              help="Memory budget (e.g. 2G): jobs estimated to need more are refused up front (exit 2). "
                   "Default: half of the physical memory, at most 80 % of ulimit -v.")
def main(max_memory) -> None:
    """Safe multi-robot exploration with symbolic control.

    Every stage reads and writes files, so stages compose in shell pipelines:

    \b
      $ symexp ingest maps/arena_rooms/partial.yaml -o map.npz
      $ symexp targets map.npz --team configs/teams/paper3.yaml -o targets.json
      $ symexp synth map.npz --robot configs/robots/r2_omni.yaml --targets targets.json --id R2 -o R2.npz
      $ symexp verify R2.npz --map map.npz

    -v (more) and -q (errors only) may be given before or after the subcommand.
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from .. import budget

    budget.set_limit(None if max_memory is None else budget.parse_size(max_memory))


main.params.extend(verbosity_options())
for _command in (ingest, info, merge, targets, synth, verify, compose, simulate, sweep, report, animate,
                 export, run, warmup):  # export and run: ROS interop (issue 17)
    # -v/-q after the subcommand too: they add to the same context verbosity as before it.
    _command.params.extend(verbosity_options())
    main.add_command(_command)


def program() -> None:
    """The ``symexp`` program (its console script and ``python -m symexp_cli``): ``main``, then an exit
    without the interpreter's last garbage collections. The process's objects need none, and with numba
    loaded they cost about 0.1 s of every run (``gc.freeze`` moves them out of the collector's sight; the
    atexit handlers and the flush of stdout still run)."""
    try:
        main()
    finally:
        gc.freeze()
