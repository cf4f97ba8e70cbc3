"""The paper's comparison as one job: a sweep of exploration episodes (paper section IV-B, Fig. 2).

``run_sweep`` runs every episode of a sweep spec (``experiments.sweep_spec``) that its output folder does not hold
complete yet, in parallel (``experiments.executors``: a local process pool or an existing Dask distributed cluster), and
keeps the folder resumable.

Output folder
-------------
::

    OUT/sweep.json                   spec copy (text and parsed), every episode with its status
    OUT/summary.csv                  one row per complete episode (``experiments.results.summary_rows``)
    OUT/episodes/<map>__<startset>__<planner>__seed<N>/   episode folders (``sim.episode.run_episode``)
    OUT/episodes/<name>.error.json   the error of a failed episode (removed when it later succeeds)
    OUT/.sweep.lock                  held while a sweep runs, so two sweeps never share one folder

Resumability: an episode folder is complete when its ``episode.json`` exists (``experiments.results.is_complete``), and a
complete episode is skipped; episodes run into temporary folders renamed into place when complete
(``experiments.executors``), and leftover temporary folders are removed when a sweep starts (and ends). A complete
episode whose ``episode.json`` records different inputs than the spec asks for (map, team, starts, planner,
seed, time limits) is refused rather than silently kept.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from ..fileio import read_json, write_json
from ..provenance import versions
from .executors import check_scheduler, clean_temporary, default_workers, run_dask, run_local
from .results import SWEEP_FORMAT, is_complete, load_episodes, read_sweep, write_summary_csv
from .sweep_spec import EpisodeSpec, SweepSpec


@dataclass
class SweepResult:
    """What ``run_sweep`` did: names of the episodes it ``ran`` (done now), ``skipped`` (complete before)
    and ``failed``; ``pending`` ones did not run (an interrupted sweep)."""

    out: Path
    total: int
    ran: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    pending: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failed and not self.pending

    def as_dict(self) -> dict:
        return {"out": str(self.out), "episodes": self.total, "ran": len(self.ran), "skipped": len(self.skipped),
                "failed": len(self.failed), "pending": len(self.pending)}


@contextlib.contextmanager
def _lock(out: Path):
    """Hold ``OUT/.sweep.lock`` so two sweeps never run into one folder (no-op without fcntl)."""
    try:
        # lazy: POSIX only
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    fh = open(out / ".sweep.lock", "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError("another sweep is running into this folder", out) from None
        yield
    finally:
        fh.close()


def _check_existing(ep: EpisodeSpec, folder: Path, team) -> None:
    """Refuse a complete episode that the spec would now make differently."""

    episode_json = folder / "episode.json"
    inputs = read_json(episode_json).get("inputs") or {}
    expect = {"planner": ep.planner, "seed": ep.seed, "max_time_s": ep.max_time, "stall_limit_s": ep.stall_limit}
    for k, v in expect.items():
        if inputs.get(k) != v:
            raise InputError(f"this complete episode has {k} = {inputs.get(k)!r} but the spec asks for {v!r}; "
                             f"give a new output folder (or delete the episode to rerun it)", episode_json, k)
    if (inputs.get("world") or {}).get("digest") != ep.world_digest:
        raise InputError(f"this complete episode was made on another map than {ep.world}; give a new output "
                         f"folder (or delete the episode to rerun it)", episode_json, "world")
    old_team = inputs.get("team") or {}
    new_robots = {e.id: e.robot.source for e in team.robots}
    if (old_team.get("contents") != json.loads(json.dumps(team.source, default=str))
            or old_team.get("robots") != json.loads(json.dumps(new_robots, default=str))):
        raise InputError(f"this complete episode was made with another team than {ep.team}; give a new output "
                         f"folder (or delete the episode to rerun it)", episode_json, "team")
    starts = inputs.get("starts") or {}
    if set(starts) != set(ep.starts) or any(
            not np.allclose(starts[k], ep.starts[k], rtol=0, atol=1e-9) for k in ep.starts):
        raise InputError("this complete episode started from other poses than the spec's; give a new output "
                         "folder (or delete the episode to rerun it)", episode_json, "starts")


def _previous_workers(out: Path) -> dict:
    """``{name: worker}`` from an earlier ``sweep.json`` (where its episodes ran), so a resumed sweep keeps it."""
    try:
        data = read_sweep(out)
    except InputError:
        return {}
    return {e["name"]: e["worker"] for e in data["episodes"] if isinstance(e, dict) and "worker" in e}


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def run_sweep(spec: SweepSpec, out, *, workers: int | None = None, scheduler: str | None = None,
              security=None,
              on_start: Callable[[int, int], None] | None = None,
              on_result: Callable[[dict, dict], None] | None = None,
              log: Callable[[str], None] | None = None) -> SweepResult:
    """Run every episode of ``spec`` that ``out`` does not hold complete yet; write ``out/sweep.json`` and
    ``out/summary.csv`` (module docstring: layout, resumability; ``experiments.executors``: execution).

    ``workers``: local processes (default: the CPUs this process may use); ``scheduler``: a Dask scheduler
    address such as ``tcp://10.0.0.5:8786`` instead of the local pool. ``on_start(to_run, skipped)`` is
    called once before running, ``on_result(result, counts)`` after each episode (``counts``: done, failed,
    to_run). Failed episodes do not stop the others; check ``SweepResult.ok``. On Ctrl-C the workers are
    stopped, finished episodes are kept, ``sweep.json``/``summary.csv`` are written, and
    ``KeyboardInterrupt`` propagates.
    """
    log = log or (lambda message: None)
    out = Path(out)
    if workers is not None and workers < 1:
        raise InputError(f"must be >= 1, got {workers}", key="--workers")
    if scheduler and security is None:
        security = check_scheduler(scheduler)
    episodes_dir = _make_folders(out)
    with _lock(out):
        stale = clean_temporary(episodes_dir)
        if stale:
            log(f"sweep: removed {stale} leftover temporary folder(s) of an interrupted sweep")
        state = _SweepState(spec, out)
        to_run = state.pending_tasks()
        state.executor = _executor_text(to_run, scheduler, workers)
        state.write()
        if on_start:
            on_start(len(to_run), len(state.result.skipped))
        state.expect(to_run, on_result)
        interrupted = False
        try:
            if scheduler and to_run:
                run_dask(to_run, episodes_dir.resolve(), scheduler, state.record, log, security)
            elif to_run:
                run_local(to_run, episodes_dir.resolve(), workers or default_workers(), state.record, log)
        except BaseException:
            interrupted = True
            raise
        finally:
            # Tasks cancelled on a Dask cluster may still be running there (they finish and rename their
            # episode into place); their temporary folders are left to the next sweep's start.
            if not (interrupted and scheduler):
                clean_temporary(episodes_dir)
            state.finish()
    return state.result


def _make_folders(out: Path) -> Path:
    """Create ``out/episodes`` (``InputError`` naming ``out`` when that is not possible); returns it."""
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", out)
    episodes_dir = out / "episodes"
    try:
        episodes_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder: {exc.strerror or exc}", out) from None
    return episodes_dir


def _executor_text(to_run: list, scheduler: str | None, workers: int | None) -> str:
    """Where the episodes run, as ``sweep.json`` records it."""
    if not to_run:
        return "none (every episode was complete)"
    if scheduler:
        return f"Dask scheduler {scheduler}"
    return f"{min(workers or default_workers(), len(to_run))} local worker process(es)"


class _SweepState:
    """Every episode's status in a running sweep, with what ``sweep.json`` and the caller are told of it.

    ``status[name]`` is done, failed or pending; ``errors[name]`` the one-line error of a failed episode;
    ``workers_seen[name]`` where a done episode ran (kept from an earlier ``sweep.json`` on a resume).
    """

    def __init__(self, spec: SweepSpec, out: Path):
        self.spec = spec
        self.out = out
        self.episodes_dir = out / "episodes"
        self.episodes = spec.episodes()
        self.status: dict = {}
        self.errors: dict = {}
        self.workers_seen = _previous_workers(out)
        self.result = SweepResult(out=out, total=len(self.episodes))
        self.executor = ""
        self.started = None
        self.tasks: dict = {}
        self.counts: dict = {}
        self.on_result = None

    def pending_tasks(self) -> list[dict]:
        """Mark complete episodes done (refusing ones the spec would now make differently) and the others
        pending, removing a folder of theirs that no sweep made; returns the tasks of the pending ones."""
        for ep in self.episodes:
            folder = self.episodes_dir / ep.name
            if is_complete(folder):
                _check_existing(ep, folder, self.spec.team)
                self.status[ep.name] = "done"
                self.result.skipped.append(ep.name)
                (self.episodes_dir / f"{ep.name}.error.json").unlink(missing_ok=True)
            else:
                if folder.exists():  # not made by a sweep (those are renamed in complete): not ours to keep
                    shutil.rmtree(folder)
                self.status[ep.name] = "pending"
        to_run = [ep.task() for ep in self.episodes if self.status[ep.name] == "pending"]
        self.started = _now()
        return to_run

    def expect(self, to_run: list[dict], on_result) -> None:
        """Start counting results of ``to_run``; ``on_result(result, counts)`` is told of each."""
        self.tasks = {t["name"]: t for t in to_run}
        self.counts = {"done": 0, "failed": 0, "to_run": len(to_run)}
        self.on_result = on_result

    def record(self, res: dict) -> None:
        """One episode's result (``experiments.executors.run_episode_task``): its status, error file and ``sweep.json``."""
        name = res["name"]
        error_file = self.episodes_dir / f"{name}.error.json"
        if res["status"] == "done" and is_complete(self.episodes_dir / name):
            self.status[name] = "done"
            self.workers_seen[name] = {k: res.get(k) for k in ("host", "pid", "wall_s", "numba_threads")}
            self.errors.pop(name, None)
            error_file.unlink(missing_ok=True)
            self.result.ran.append(name)
            self.counts["done"] += 1
        else:
            error = res.get("error") or {"type": "Unknown", "message": "the episode did not complete",
                                         "traceback": None}
            self.status[name] = "failed"
            self.errors[name] = f"{error['type']}: {error['message']}"
            write_json(error_file, {"name": name, "task": self.tasks.get(name), "error": error,
                                    "host": res.get("host"), "pid": res.get("pid"), "time": _now()})
            self.result.failed.append(name)
            self.counts["failed"] += 1
        self.write()
        if self.on_result:
            self.on_result(res, dict(self.counts))

    def write(self, finished: str | None = None) -> None:
        """``sweep.json``: the spec, every episode with its status, counts, executor and versions."""
        spec = self.spec
        entries = []
        for ep in self.episodes:
            entry = {"name": ep.name, "map": ep.map, "start_set": ep.start_set, "planner": ep.planner,
                     "seed": ep.seed, "status": self.status[ep.name], "folder": f"episodes/{ep.name}",
                     "world": ep.world, "starts": {k: list(v) for k, v in ep.starts.items()}}
            if ep.name in self.workers_seen and self.status[ep.name] == "done":
                entry["worker"] = self.workers_seen[ep.name]
            if ep.name in self.errors:
                entry["error"] = self.errors[ep.name]
                entry["error_file"] = f"episodes/{ep.name}.error.json"
            entries.append(entry)
        counts = {s: sum(1 for v in self.status.values() if v == s) for s in ("done", "failed", "pending")}
        write_json(self.out / "sweep.json", {
            "format": SWEEP_FORMAT, "spec_path": str(spec.path), "spec": spec.data, "spec_text": spec.text,
            "team": str(spec.team_path), "planners": list(spec.planners), "seeds": list(spec.seeds),
            "maps": [{"name": m.name, "path": str(m.path), "digest": m.digest,
                      "start_sets": [s.name for s in m.start_sets]} for m in spec.maps],
            "max_time_s": spec.max_time, "stall_limit_s": spec.stall_limit, "executor": self.executor,
            "started": self.started, "finished": finished, "counts": counts, "versions": versions(),
            "episodes": entries})

    def finish(self) -> None:
        """The final ``sweep.json`` and ``summary.csv`` (also after an interruption)."""
        names = [ep.name for ep in self.episodes]
        self.result.pending = [n for n in names if self.status[n] == "pending"]
        self.write(finished=_now())
        write_summary(self.out, [self.episodes_dir / n for n in names if self.status[n] == "done"])


def write_summary(out: Path, folders) -> None:
    """``out/summary.csv`` of the complete episodes (``experiments.results.summary_rows``, labels from ``sweep.json``)."""

    records = load_episodes([out], require=False) if list(folders) else []
    write_summary_csv(out / "summary.csv", records)
