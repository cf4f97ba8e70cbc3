"""`symexp sweep`: many episodes in parallel, resumable (library: ``experiments.sweep``)."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

import click

from .common import emit_json, json_option, log, verbosity


@contextlib.contextmanager
def _sweep_progress():
    """A progress bar on stderr (terminal only, not under -q): episodes done, failed, time remaining."""
    state = {"bar": None}

    def on_start(to_run, skipped):
        if skipped:
            log(f"sweep: {skipped} episode(s) already complete, skipped")
        if to_run and verbosity() >= 0 and sys.stderr.isatty():
            state["bar"] = click.progressbar(length=to_run, label="sweep", file=sys.stderr, show_eta=True,
                                             item_show_func=lambda text: text)
            state["bar"].__enter__()

    def on_result(result, counts):
        if result["status"] != "done":
            error = result.get("error") or {}
            message = f"sweep: {result['name']} failed: {error.get('type')}: {error.get('message')}"
            if state["bar"] is not None:  # keep the bar on its own line
                click.echo("", err=True)
            log(message)
        else:
            log(f"sweep: {result['name']} done ({result.get('wall_s') or 0:.1f} s)", level=1)
        if state["bar"] is not None:
            remaining = counts["to_run"] - counts["done"] - counts["failed"]
            state["bar"].update(1, f"{counts['done']} done, {counts['failed']} failed, {remaining} left")

    try:
        yield on_start, on_result
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)


@contextlib.contextmanager
def _terminate_as_interrupt():

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@click.command("sweep")
@click.argument("spec_path", metavar="SPEC", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="Sweep folder to write.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: the CPUs available).")
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run on this Dask distributed scheduler instead of local processes (needs symexp[cluster]; "
                   "the workers must see the same files). tcp:// only on a trusted network; tls:// with "
                   "--security.")
@click.option("--security", "security_path", type=click.Path(dir_okay=False), default=None,
              help="For a tls:// scheduler: YAML {ca_file, cert, key} (PEM files, relative to it).")
@json_option
def sweep(spec_path, output, workers, scheduler, security_path, as_json):
    """Run every episode of a sweep SPEC (maps x start sets x planners x seeds, configs/sweeps/*.yaml) in
    parallel and write OUT/: episodes/<map>__<startset>__<planner>__seed<N>/ (episode folders),
    sweep.json (spec copy, every episode with its status) and summary.csv.

    Resumable: complete episodes are skipped, so rerunning after a Ctrl-C or a failure runs only what is
    missing. A failed episode is recorded in episodes/<name>.error.json and does not stop the others; the
    exit status is then 1.

    \b
      $ symexp sweep configs/sweeps/tiny.yaml -o out/tiny --workers 2
      $ symexp report out/tiny -o out/tiny/report

    On a Dask cluster (pip install 'symexp[cluster]'): start `dask scheduler --port 8786` and on every node
    `NUMBA_NUM_THREADS=1 dask worker HOST:8786 --nthreads 1`, then run
    `symexp sweep configs/sweeps/paper.yaml -o /shared/paper --scheduler tcp://HOST:8786` with -o on a
    filesystem every worker shares.
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..errors import InputError, SymexpFailure
    from ..experiments.executors import check_scheduler
    from ..experiments.sweep import run_sweep
    from ..experiments.sweep_spec import load_sweep_spec

    if scheduler and workers is not None:
        raise InputError("--workers sets the local pool; a Dask cluster has its own workers", key="--workers")
    if security_path and not scheduler:
        raise InputError("--security is for a tls:// --scheduler", key="--security")
    security = check_scheduler(scheduler, security_path) if scheduler else None  # fail fast, before any work
    # SIGTERM stops the sweep like Ctrl-C: workers stopped, sweep.json and summary.csv written, exit 130
    click.get_current_context().with_resource(_terminate_as_interrupt())
    spec = load_sweep_spec(spec_path)
    episodes = spec.episodes()
    log(f"sweep: {len(episodes)} episode(s): {len(spec.maps)} map(s) x "
        f"{sum(len(m.start_sets) for m in spec.maps)} start set(s) x {len(spec.planners)} planner(s) x "
        f"{len(spec.seeds)} seed(s)")
    with _sweep_progress() as (on_start, on_result):
        result = run_sweep(spec, output, workers=workers, scheduler=scheduler, security=security,
                           on_start=on_start, on_result=on_result, log=log)
    log(f"sweep: {len(result.ran)} ran, {len(result.skipped)} skipped, {len(result.failed)} failed; wrote {output}")
    if as_json:
        emit_json(result.as_dict())
    if result.failed:
        raise SymexpFailure(f"{len(result.failed)} episode(s) failed (see {output}/episodes/*.error.json); "
                            f"rerun the same command to retry them")
