"""Running a sweep's episodes: a local process pool or a Dask cluster, safe against kills (paper section IV-B).

Each episode (``run_episode_task``, in a worker) runs into ``OUT/episodes/.tmp-<name>-<pid>`` and is renamed
into place only when complete, so an interrupted sweep (Ctrl-C, a killed worker, a lost machine) keeps every
finished episode and never leaves a half-written one under its final name (``clean_temporary`` removes the
leftovers). A task renames its folder only if it still holds the token it wrote there (``.sweep-task``), so a
task that outlived its sweep (still running on a Dask worker after a Ctrl-C) and whose folder a new sweep
removed discards its result instead of renaming a recreated, partial folder.

Locally (``run_local``), a ``ProcessPoolExecutor`` with the **spawn** start method (a fork after numba's
threads have run can hang the child), the workers started with ``NUMBA_NUM_THREADS=1`` (and one BLAS thread)
in their environment, so N workers use N cores, and ignoring SIGINT (Ctrl-C is handled once, by the parent,
which stops them); a worker dies with its parent. A worker that dies breaks the pool, which then terminates
the others: the episode whose worker died gets one more try in a fresh pool (the others that were running are
simply rerun), and a second death records it as failed. With a scheduler address (``run_dask``) the episodes
go to an existing Dask distributed cluster (``pip install 'symexp[cluster]'``; dask is imported only then);
Ctrl-C cancels the tasks, but those already running finish on their workers (Python cannot stop them) and
rename their episodes into place. A task carries only file paths and scalars (the map and team paths, the
start poses, the episode folder), never arrays, so the workers must see the same filesystem; start them with
one thread each (``NUMBA_NUM_THREADS=1 dask worker ADDRESS --nthreads 1``).
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import re
import shutil
import signal
import socket
import sys
import threading
import time
import traceback
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import budget
from ..config import check_keys, check_str
from ..errors import InputError
from ..fileio import read_yaml
from ..maps.map_files import load_map
from ..robots.team import load_team
from ..sim.episode import run_episode
from ..sim.episode_files import prepare_episode_dir
from .planners import get_planner
from .results import is_complete

_TMP_PREFIX = ".tmp-"
_OWNER_FILE = ".sweep-task"  # in a temporary episode folder: the token of the task that made it
# Environment of the local workers: one numba thread and one BLAS thread per worker process.
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}


# ---------------------------------------------------------------------------------------------- workers
def _limit_threads() -> None:
    """One numba thread per worker, where numba is not loaded yet in this process."""
    if "numba" not in sys.modules:
        os.environ["NUMBA_NUM_THREADS"] = "1"


def _init_local_worker(parent_pid: int | None = None) -> None:
    """Initializer of the local pool's processes: Ctrl-C is handled by the parent, which stops them, and a
    worker dies with its parent (Linux parent-death signal, plus a watchdog thread elsewhere), so a
    ``kill -9`` of the sweep never leaves orphans running episodes."""
    _limit_threads()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        _die_with_parent(parent_pid)


PR_SET_PDEATHSIG = 1
WATCHDOG_PERIOD_S = 2.0


def _die_with_parent(parent_pid: int) -> None:
    """Ask the kernel for SIGKILL when the parent dies (Linux); elsewhere (or if that fails) a daemon thread
    polls the parent and exits the process once it is gone. Either way a parent that died before this ran
    is noticed at once."""
    armed = False
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:
        def watch():
            while True:
                time.sleep(WATCHDOG_PERIOD_S)
                if os.getppid() != parent_pid:
                    os._exit(1)

        threading.Thread(target=watch, name="symexp-parent-watchdog", daemon=True).start()


def run_episode_task(task: dict, episodes_dir: str) -> dict:
    """Run one episode of a sweep (in a worker process); never raises for an error of the episode.

    ``task``: ``EpisodeSpec.task()``; ``episodes_dir``: ``OUT/episodes``, which must exist on this machine.
    The episode runs into ``.tmp-<name>-<pid>`` beside its final folder and is renamed into place when
    complete. Returns ``{"name", "status": "done"|"failed", "wall_s", "host", "pid", "error"?}`` where
    ``error`` is ``{"type", "message", "traceback"}``.
    """
    _limit_threads()
    t0 = time.perf_counter()
    name = task["name"]
    episodes = Path(episodes_dir)
    final = episodes / name
    tmp = episodes / f"{_TMP_PREFIX}{name}-{os.getpid()}"
    result = {"name": name, "status": "failed", "host": socket.gethostname(), "pid": os.getpid()}
    token = None
    try:
        if not episodes.is_dir():
            raise InputError("episodes folder not found on this worker (Dask workers need a filesystem "
                             "shared with the client)", episodes)
        if is_complete(final):
            result["status"] = "done"
            return result


        world = load_map(task["world"])
        team = replace(load_team(task["team"]), **task.get("stopping_rule", {}))
        planner = get_planner(task["planner"])
        if tmp.exists():
            shutil.rmtree(tmp)
        prepare_episode_dir(tmp)
        token = uuid.uuid4().hex
        (tmp / _OWNER_FILE).write_text(token)
        starts = {rid: np.asarray(p, dtype=float) for rid, p in task["starts"].items()}
        run_episode(world, team, planner, tmp, seed=int(task["seed"]), max_time=float(task["max_time"]),
                    starts=starts, world_path=task["world"], starts_path=task.get("spec"),
                    stall_limit=float(task["stall_limit"]), planner_name=task["planner"], name=task["map"])
        _move_into_place(tmp, final, token)
        result["status"] = "done"
        numba = sys.modules.get("numba")
        if numba is not None:
            result["numba_threads"] = int(numba.config.NUMBA_NUM_THREADS)
    except Exception as exc:
        result["error"] = {"type": type(exc).__name__, "message": str(exc), "traceback": traceback.format_exc()}
    finally:
        if token is not None and _owned(tmp, token):  # never another task's folder of the same name
            shutil.rmtree(tmp, ignore_errors=True)
        result["wall_s"] = round(time.perf_counter() - t0, 6)
    return result


def _owned(tmp: Path, token: str) -> bool:
    try:
        return (tmp / _OWNER_FILE).read_text() == token
    except OSError:
        return False


def _move_into_place(tmp: Path, final: Path, token: str) -> None:
    """Rename the finished ``tmp`` folder onto ``final``, unless ``tmp`` is no longer the folder this task
    made: a sweep that started meanwhile removes leftover temporary folders, and the episode's own writes
    may have recreated it half-full (a task still running on a Dask worker after its client was stopped)."""
    if not _owned(tmp, token):
        raise RuntimeError(f"the temporary folder {tmp.name} was removed while the episode ran (another sweep "
                           "started into this folder); the episode was discarded")
    (tmp / _OWNER_FILE).unlink()
    if final.exists():
        if is_complete(final):  # another run finished it meanwhile: keep that one
            shutil.rmtree(tmp, ignore_errors=True)
            return
        shutil.rmtree(final)
    os.rename(tmp, final)


def _failure(task: dict, exc: BaseException | str) -> dict:
    message = exc if isinstance(exc, str) else (str(exc) or type(exc).__name__)
    kind = "WorkerDied" if isinstance(exc, str) else type(exc).__name__
    return {"name": task["name"], "status": "failed", "wall_s": None,
            "error": {"type": kind, "message": message, "traceback": None}}


# ------------------------------------------------------------------------------------------ execution
@contextlib.contextmanager
def _worker_environment(workers: int = 1):
    """Set ``WORKER_ENV`` and each worker's memory budget (``SYMEXP_MAX_MEMORY``: an equal share of this
    process's budget, so ``workers`` episodes at their limits still fit) while the local workers are spawned
    (they copy the environment at spawn), then restore it, so the parent's own settings are untouched."""

    saved = {k: os.environ.get(k) for k in (*WORKER_ENV, "SYMEXP_MAX_MEMORY")}
    os.environ["NUMBA_NUM_THREADS"] = WORKER_ENV["NUMBA_NUM_THREADS"]
    for k, v in WORKER_ENV.items():
        os.environ.setdefault(k, v)
    os.environ["SYMEXP_MAX_MEMORY"] = str(max(budget.limit() // max(1, workers), 1024 ** 2))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _temporary_owners(episodes_dir: Path) -> dict:
    """``{episode name: pid}`` of the ``.tmp-<name>-<pid>`` folders in ``episodes_dir``."""
    out = {}
    for p in Path(episodes_dir).iterdir():
        if p.name.startswith(_TMP_PREFIX) and p.is_dir():
            name, _, pid = p.name[len(_TMP_PREFIX):].rpartition("-")
            if name and pid.isdigit():
                out[name] = int(pid)
    return out


def _died_by_itself(process) -> bool:
    """A pool worker that exited other than by the pool's SIGTERM (killed, crashed); unknown counts as such."""
    if process is None:
        return True
    with contextlib.suppress(Exception):
        process.join(timeout=5)
    code = getattr(process, "exitcode", None)
    return code is None or code != -signal.SIGTERM


def clean_temporary(episodes_dir) -> int:
    """Remove every leftover ``.tmp-*`` folder in ``episodes_dir``; returns how many there were."""
    episodes_dir = Path(episodes_dir)
    if not episodes_dir.is_dir():
        return 0
    stale = [p for p in episodes_dir.iterdir() if p.name.startswith(_TMP_PREFIX) and p.is_dir()]
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)
    return len(stale)


def default_workers() -> int:
    """The CPUs this process may use (at least 1): the local pool's default size."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_local(tasks: list[dict], episodes_dir: Path, workers: int, on_result, log) -> None:
    """Run ``tasks`` (``EpisodeSpec.task()``) in a spawn pool of ``workers`` processes, calling
    ``on_result(result)`` for each (``run_episode_task``); a worker that dies costs its episode one retry
    (module docstring). On any exception (Ctrl-C) the pool is stopped and temporary folders removed."""

    ctx = multiprocessing.get_context("spawn")
    pending = {t["name"]: t for t in tasks}
    deaths: dict = {}
    while pending:
        executor = None
        broken = []
        try:
            n_workers = max(1, min(workers, len(pending)))
            with _worker_environment(n_workers):
                executor = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                                               initializer=_init_local_worker, initargs=(os.getpid(),))
                futures = {executor.submit(run_episode_task, t, str(episodes_dir)): name
                           for name, t in pending.items()}
                processes = dict(getattr(executor, "_processes", None) or {})  # pid -> Process
            for fut in as_completed(futures):
                name = futures[fut]
                try:
                    res = fut.result()
                except BrokenProcessPool:
                    broken.append(name)
                    continue
                except Exception as exc:  # the task could not even be sent or its result not returned
                    res = _failure(pending[name], exc)
                pending.pop(name)
                on_result(res)
        except BaseException:
            _stop_pool(executor)
            clean_temporary(episodes_dir)
            raise
        executor.shutdown(wait=True)  # joins the workers, so their exit codes are known
        if not broken:
            continue
        processes.update(getattr(executor, "_processes", None) or {})
        running = {name: pid for name, pid in _temporary_owners(episodes_dir).items() if name in broken}
        clean_temporary(episodes_dir)
        # The pool terminates (SIGTERM) the other workers when one dies: blame only the episode whose worker
        # died otherwise; without a sign of who ran, everyone that was pending shares the blame.
        culprits = {name for name, pid in running.items() if _died_by_itself(processes.get(pid))}
        blamed = culprits or set(running) or set(broken)
        log(f"sweep: a worker process died while running {', '.join(sorted(blamed))}; restarting the pool "
            f"({len(pending)} episode(s) left)")
        for name in sorted(blamed):
            deaths[name] = deaths.get(name, 0) + 1
            if deaths[name] >= 2:
                task = pending.pop(name)
                on_result(_failure(task, "the worker process running this episode died (twice); "
                                         "it was killed or crashed"))


def _stop_pool(executor) -> None:
    """Stop a local pool at once (Ctrl-C): its workers ignore SIGINT, so terminate them."""
    if executor is None:
        return
    processes = list(getattr(executor, "_processes", {}).values())
    for p in processes:
        with contextlib.suppress(Exception):
            p.terminate()
    with contextlib.suppress(Exception):
        executor.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(timeout=5)


SCHEDULER_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):([0-9]{1,5})$")
SECURITY_KEYS = ("ca_file", "cert", "key")
CONNECT_TIMEOUT_S = 15


def check_scheduler(address: str, security_path=None):
    """Validate a scheduler address (``tcp://HOST:PORT`` or ``tls://HOST:PORT``) and, for ``tls://``, the
    security file (YAML ``{ca_file, cert, key}``, paths relative to it) before anything is created or
    contacted; returns the ``distributed.Security`` to use, or None for ``tcp://``. ``InputError`` naming
    the option or the file."""
    m = SCHEDULER_ADDRESS.match(str(address))
    if not m or not 0 < int(m.group(3)) < 65536:
        raise InputError(f"expected tcp://HOST:PORT or tls://HOST:PORT, got {address!r}", key="--scheduler")
    if m.group(1) == "tcp":
        if security_path is not None:
            raise InputError("a security file needs a tls:// scheduler address", key="--security")
        return None
    if security_path is None:
        raise InputError("a tls:// scheduler needs --security FILE (YAML: ca_file, cert, key)", key="--scheduler")

    data = read_yaml(security_path)
    check_keys(data, SECURITY_KEYS, security_path)
    files = {}
    for key in SECURITY_KEYS:
        if key not in data:
            raise InputError("missing key", security_path, key)
        p = Path(check_str(data[key], key, security_path))
        p = p if p.is_absolute() else Path(security_path).parent / p
        if not p.is_file():
            raise InputError(f"file {data[key]!r} not found (looked for {p})", security_path, key)
        files[key] = str(p)
    try:
        # lazy: optional (the cluster extra)
        from distributed.security import Security
    except ImportError:
        raise InputError("running on a Dask cluster needs dask[distributed] (pip install 'symexp[cluster]')",
                         key="--scheduler") from None
    return Security(tls_ca_file=files["ca_file"], tls_client_cert=files["cert"], tls_client_key=files["key"],
                    require_encryption=True)


def run_dask(tasks: list[dict], episodes_dir: Path, address: str, on_result, log, security=None) -> None:
    """Run ``tasks`` on the Dask scheduler at ``address`` (``security`` from ``check_scheduler``), calling
    ``on_result(result)`` for each; on any exception the tasks are cancelled (running ones finish)."""
    try:
        # lazy: optional (the cluster extra)
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("running on a Dask cluster needs dask[distributed] (pip install 'symexp[cluster]')",
                         key="--scheduler") from None
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False, security=security)
    except Exception as exc:  # OSError, TimeoutError, ValueError for a malformed address
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {exc}", key="--scheduler") from None
    futures = {}
    try:
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        log(f"sweep: Dask scheduler {address}, {n_workers} worker(s)")
        futures = {}
        for t in tasks:  # a readable, unique key per task (the dashboard shows it)
            key = f"symexp-{t['name']}-{uuid.uuid4().hex[:8]}"
            futures[client.submit(run_episode_task, t, str(episodes_dir), key=key)] = t
        for fut in as_completed(futures, loop=client.loop):
            task = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # KilledWorker, CancelledError, a lost connection
                res = _failure(task, exc)
            on_result(res)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(futures), force=True)
        raise
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=10)
