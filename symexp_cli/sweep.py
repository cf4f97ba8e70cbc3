"""The paper's comparison as one job: a sweep of exploration episodes (paper section IV-B, Fig. 2).

Section IV compares three approaches (the symbolic planner, frontier-based and multi-robot RRT exploration) on
three arenas with five starting configurations each. A *sweep spec* (``configs/sweeps/*.yaml``) says exactly
that as data; this module validates it, enumerates its episodes, runs them in parallel (a local process pool,
or an existing Dask distributed cluster) and keeps the output folder resumable.

Sweep spec
----------
.. code-block:: yaml

    team: ../teams/paper3.yaml          # paths are relative to the spec file
    max_time: 1800                      # simulated seconds per episode (required)
    stall_limit: 300                    # optional, simulated seconds without progress (default 300)
    planners: [symbolic, frontier, rrt] # names registered in simulation.PLANNERS (checked when run)
    seeds: [0]                          # a list of seeds >= 0, or a count N meaning 0 .. N-1
    maps:
      - path: ../../maps/arena_rooms/arena_rooms.yaml
        name: arena_rooms               # optional, default: the file's stem (its folder for map.yaml)
        starts:                         # start sets: explicit poses per robot id ...
          - {name: west, poses: {R1: [0.5, 0.5, 0.0], R2: [1.0, 0.5], R3: [1.5, 0.5]}}
          - {name: r, random: 3, seed: 7}   # ... or N random ones: r1, r2, r3 (same seed, same poses)

A pose is ``[x, y]`` or ``[x, y, theta]`` (m, m, rad; theta defaults to the team file's start theta). Every
start set is validated against the map before anything runs, with the simulator's own rules
(``simulation.validate_starts``: each footprint free on the map, every pair at least d_ij apart in the
infinity norm) and a reachability check: every robot must be able to reach every other robot's start through
the map's free cells inflated by its radius (the cell centres whose distance to any occupied or unknown cell,
or to the outside, exceeds the radius, 4-connected; a start joins the components of the free centres in its
3 x 3 cell neighbourhood). Random start sets are drawn from those cells, in the largest component, with
``numpy.random.default_rng(seed)`` and rejected until they pass the same checks. Any problem is an
``InputError`` naming the spec file and the key, e.g. ``maps[0].starts[1].poses.R2``.

Planner names are checked only for their form here: a name that no module registers fails when its
episodes run (recorded per episode), so a spec that names a planner still being written stays valid.

Output folder
-------------
::

    OUT/sweep.json                   spec copy (text and parsed), every episode with its status
    OUT/summary.csv                  one row per complete episode (``results.summary_rows``)
    OUT/episodes/<map>__<startset>__<planner>__seed<N>/   episode folders (``simulation.run_episode``)
    OUT/episodes/<name>.error.json   the error of a failed episode (removed when it later succeeds)
    OUT/.sweep.lock                  held while a sweep runs, so two sweeps never share one folder

Resumability: an episode folder is complete when its ``episode.json`` exists (the simulator writes it last),
and a complete episode is skipped. Each episode runs into ``OUT/episodes/.tmp-<name>-<pid>`` and is renamed
into place only when complete, so an interrupted sweep (Ctrl-C, a killed worker, a lost machine) keeps every
finished episode and never leaves a half-written one under its final name; leftover temporary folders are
removed when a sweep starts (and ends). A task renames its folder only if it still holds the token it wrote
there (``.sweep-task``), so a task that outlived its sweep (still running on a Dask worker after a Ctrl-C)
and whose folder a new sweep removed discards its result instead of renaming a recreated, partial folder.
A complete episode whose ``episode.json`` records different inputs than the spec asks for (map, team,
starts, planner, seed, time limits) is refused rather than silently kept.

Execution
---------
Locally, a ``ProcessPoolExecutor`` with the **spawn** start method (a fork after numba's threads have run can
hang the child), the workers started with ``NUMBA_NUM_THREADS=1`` (and one BLAS thread) in their environment,
so N workers use N cores, and ignoring SIGINT (Ctrl-C is handled once, by the parent, which stops them). A
worker that dies breaks the pool, which then terminates the others: the episode whose worker died gets one
more try in a fresh pool (the others that were running are simply rerun), and a second death records it as
failed. With ``scheduler=ADDRESS`` the episodes go to an existing Dask
distributed cluster (``pip install 'symexp[cluster]'``; dask is imported only then); Ctrl-C cancels the
tasks, but those already running finish on their workers (Python cannot stop them) and rename their episodes
into place. A task carries only file paths and scalars (the map and team paths, the start poses, the episode
folder), never arrays, so the workers must see the same filesystem; start them with one thread each
(``NUMBA_NUM_THREADS=1 dask worker ADDRESS --nthreads 1``).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import re
import shutil
import signal
import socket
import sys
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .errors import InputError
from .fileio import read_json, write_json
from .results import SWEEP_FORMAT, episode_name, is_complete, read_sweep, versions
from .team import parse_pose

DEFAULT_STALL_LIMIT_S = 300.0
RANDOM_START_TRIES = 2000
MAX_RANDOM_START_SETS = 1000   # per ``random:`` entry (each is drawn and checked when the spec is read)
MAX_EPISODES = 100_000         # in one sweep
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_TMP_PREFIX = ".tmp-"
_OWNER_FILE = ".sweep-task"  # in a temporary episode folder: the token of the task that made it
# Environment of the local workers: one numba thread and one BLAS thread per worker process.
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}


# ----------------------------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class StartSet:
    """One starting configuration: ``poses`` ``{id: (x, y, theta)}``; ``key`` is where the spec defines it."""

    name: str
    poses: dict
    key: str
    random_seed: int | None = None


@dataclass(frozen=True)
class MapEntry:
    """A map of the sweep: its ``name`` (in episode names), resolved ``path`` and its start sets."""

    name: str
    path: Path
    digest: str
    start_sets: tuple


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of a sweep: which map, start set, planner and seed, and everything a worker needs.

    ``task()`` is what travels to a worker: plain JSON (paths, scalars, the start poses), never arrays.
    """

    name: str
    map: str
    start_set: str
    planner: str
    seed: int
    world: str
    world_digest: str
    team: str
    starts: dict
    max_time: float
    stall_limit: float
    spec: str

    def task(self) -> dict:
        return {"name": self.name, "map": self.map, "start_set": self.start_set, "planner": self.planner,
                "seed": self.seed, "world": self.world, "team": self.team,
                "starts": {k: list(v) for k, v in self.starts.items()}, "max_time": self.max_time,
                "stall_limit": self.stall_limit, "spec": self.spec}


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring); ``data`` and ``text`` are the file as written."""

    path: Path
    text: str
    data: dict
    team_path: Path
    team: object = field(compare=False)
    maps: tuple = ()
    planners: tuple = ()
    seeds: tuple = ()
    max_time: float = 0.0
    stall_limit: float = DEFAULT_STALL_LIMIT_S

    def episodes(self) -> list[EpisodeSpec]:
        """Every episode, in the order map x start set x planner x seed."""
        out = []
        for m in self.maps:
            for s in m.start_sets:
                for planner in self.planners:
                    for seed in self.seeds:
                        out.append(EpisodeSpec(
                            name=episode_name(m.name, s.name, planner, seed), map=m.name, start_set=s.name,
                            planner=planner, seed=seed, world=str(m.path), world_digest=m.digest,
                            team=str(self.team_path), starts=dict(s.poses), max_time=self.max_time,
                            stall_limit=self.stall_limit, spec=str(self.path)))
        return out


def _check_name(value, path, key) -> str:
    if not isinstance(value, str) or not _NAME.match(value) or "__" in value:
        raise InputError(f"expected a name of letters, digits, '.', '-' or '_' (no '__', not starting with "
                         f"a '.', '-' or '_'), got {value!r}", path, key)
    return value


def _number(data: dict, key: str, path, *, default=None, positive=True):
    from .config import check_number

    if key not in data:
        if default is None:
            raise InputError("missing key", path, key)
        return float(default)
    return check_number(data[key], key, path, positive=positive)


def _whole(value, path, key, minimum=0, maximum=None) -> int:
    if (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
            or value != int(value) or value < minimum):
        raise InputError(f"expected a whole number >= {minimum}, got {value!r}", path, key)
    if maximum is not None and value > maximum:
        raise InputError(f"at most {maximum}, got {value!r}", path, key)
    return int(value)


def _unknown_keys(data: dict, allowed, path, where: str) -> None:
    unknown = sorted(set(data) - set(allowed), key=str)
    if unknown:
        prefix = f"{where}." if where else ""
        raise InputError(f"unknown key(s) {unknown} (allowed: {sorted(allowed)})", path, f"{prefix}{unknown[0]}")


def _resolve(ref, base: Path, path, key) -> Path:
    if not isinstance(ref, str) or not ref:
        raise InputError(f"expected a file path, got {ref!r}", path, key)
    p = Path(ref).expanduser()
    if not p.is_absolute():
        p = base / p
    p = p.resolve()
    if not p.is_file():
        raise InputError(f"file {ref!r} not found (looked for {p})", path, key)
    return p


def load_sweep_spec(path) -> SweepSpec:
    """Read and validate a sweep spec (module docstring); every problem is an ``InputError`` naming the file
    and the key. Loads the team and every map and checks every start set against its map."""
    from .fileio import read_yaml
    from .maps import load_map
    from .team import load_team

    path = Path(path)
    data = read_yaml(path)
    text = path.read_text(encoding="utf-8")
    base = path.resolve().parent
    _unknown_keys(data, {"description", "team", "max_time", "stall_limit", "planners", "seeds", "maps"}, path, "")
    if "team" not in data:
        raise InputError("missing key (the team YAML, relative to this file)", path, "team")
    team_path = _resolve(data["team"], base, path, "team")
    team = load_team(team_path)
    max_time = _number(data, "max_time", path)
    stall_limit = _number(data, "stall_limit", path, default=DEFAULT_STALL_LIMIT_S)

    planners = data.get("planners")
    if not isinstance(planners, list) or not planners:
        raise InputError("expected a non-empty list of planner names, e.g. [symbolic, frontier, rrt]", path,
                         "planners")
    for q, name in enumerate(planners):
        _check_name(name, path, f"planners[{q}]")
    if len(set(planners)) != len(planners):
        raise InputError(f"duplicate planner names in {planners}", path, "planners")

    seeds = data.get("seeds", [0])
    if isinstance(seeds, list):
        if not seeds:
            raise InputError("expected a non-empty list of seeds or a count", path, "seeds")
        seeds = [_whole(s, path, f"seeds[{q}]") for q, s in enumerate(seeds)]
        if len(set(seeds)) != len(seeds):
            raise InputError(f"duplicate seeds in {seeds}", path, "seeds")
    else:
        seeds = list(range(_whole(seeds, path, "seeds", minimum=1, maximum=MAX_EPISODES)))

    maps_spec = data.get("maps")
    if not isinstance(maps_spec, list) or not maps_spec:
        raise InputError("expected a non-empty list of {path, name, starts}", path, "maps")
    maps = []
    for q, entry in enumerate(maps_spec):
        key = f"maps[{q}]"
        if not isinstance(entry, dict):
            raise InputError("expected a mapping {path, name, starts}", path, key)
        _unknown_keys(entry, {"path", "name", "starts"}, path, key)
        if "path" not in entry:
            raise InputError("missing key", path, f"{key}.path")
        map_path = _resolve(entry["path"], base, path, f"{key}.path")
        from .names import arena_name

        name = _check_name(entry.get("name", arena_name(map_path)), path, f"{key}.name")
        if name in {m.name for m in maps}:
            raise InputError(f"duplicate map name {name!r} (give each map a distinct name)", path, f"{key}.name")
        try:
            world = load_map(map_path)
        except InputError as exc:
            raise InputError(f"cannot load the map: {exc}", path, f"{key}.path") from None
        start_sets = _start_sets(entry.get("starts"), world, team, path, key)
        maps.append(MapEntry(name=name, path=map_path, digest=world.digest, start_sets=tuple(start_sets)))
    total = sum(len(m.start_sets) for m in maps) * len(planners) * len(seeds)
    if total > MAX_EPISODES:
        raise InputError(f"{total} episodes (maps x start sets x planners x seeds), at most {MAX_EPISODES}", path)
    return SweepSpec(path=path.resolve(), text=text, data=data, team_path=team_path, team=team, maps=tuple(maps),
                     planners=tuple(planners), seeds=tuple(seeds), max_time=max_time, stall_limit=stall_limit)


def _start_sets(spec, world, team, path, key) -> list[StartSet]:
    if not isinstance(spec, list) or not spec:
        raise InputError("expected a non-empty list of start sets ({name, poses} or {name, random, seed})",
                         path, f"{key}.starts")
    space = FreeSpace(world)
    out: list[StartSet] = []
    for q, entry in enumerate(spec):
        skey = f"{key}.starts[{q}]"
        if not isinstance(entry, dict):
            raise InputError("expected a mapping {name, poses} or {name, random, seed}", path, skey)
        if "random" in entry:
            _unknown_keys(entry, {"name", "random", "seed"}, path, skey)
            prefix = _check_name(entry.get("name", "r"), path, f"{skey}.name")
            n = _whole(entry["random"], path, f"{skey}.random", minimum=1, maximum=MAX_RANDOM_START_SETS)
            if "seed" not in entry:
                raise InputError("missing key (random start sets need a seed, so the sweep is repeatable)",
                                 path, f"{skey}.seed")
            seed = _whole(entry["seed"], path, f"{skey}.seed")
            for k, poses in enumerate(random_start_sets(world, team, n, seed, space=space, path=path,
                                                        key=skey), start=1):
                out.append(StartSet(name=f"{prefix}{k}", poses=poses, key=skey, random_seed=seed))
        elif "poses" in entry:
            _unknown_keys(entry, {"name", "poses"}, path, skey)
            name = _check_name(entry.get("name", f"s{q + 1}"), path, f"{skey}.name")
            raw = entry["poses"]
            if not isinstance(raw, dict):
                raise InputError("expected a mapping {robot id: [x, y(, theta)]}", path, f"{skey}.poses")
            poses = {}
            for rid, value in raw.items():
                if rid not in team.ids:
                    raise InputError(f"robot id {rid!r} is not in the team {team.ids}", path, f"{skey}.poses.{rid}")
                poses[rid] = tuple(float(v) for v in parse_pose(value, path, f"{skey}.poses.{rid}",
                                                              default_theta=float(team.entry(rid).start[2])))
            missing = [rid for rid in team.ids if rid not in poses]
            if missing:
                raise InputError(f"no pose for robot(s) {missing}", path, f"{skey}.poses")
            poses = {rid: poses[rid] for rid in team.ids}
            problem = check_start_set(world, team, poses, space)
            if problem is not None:
                where, message = problem
                raise InputError(message, path, f"{skey}.poses" + (f".{where}" if where else ""))
            out.append(StartSet(name=name, poses=poses, key=skey))
        else:
            raise InputError("expected either 'poses' (explicit poses per robot id) or 'random: N' with a seed",
                             path, skey)
    seen = {}
    for s in out:
        if s.name in seen:
            raise InputError(f"start set name {s.name!r} is used twice (also at {seen[s.name]})", path, s.key)
        seen[s.name] = s.key
    return out


# ------------------------------------------------------------------------------------ start set checks
class FreeSpace:
    """The map's free cells inflated by a robot radius, as 4-connected components of cell centres.

    A cell centre is free for radius r when its distance to every occupied or unknown cell (closed squares)
    and to the outside of the grid exceeds r (``simulation.distance_to_obstacles``, the simulator's own
    collision geometry). ``labels(r)`` is an ``int32`` ``(rows, cols)`` array, 0 where not free, computed once
    per radius.
    """

    def __init__(self, world):
        self.world = world
        self._labels: dict = {}

    def labels(self, radius: float):
        import numpy as np
        from scipy import ndimage

        from .sensing import obstacle_mask
        from .simulation import distance_to_obstacles

        radius = float(radius)
        if radius not in self._labels:
            w = self.world
            xs, ys = w.cell_centers()
            pts = np.stack([np.ravel(xs), np.ravel(ys)], axis=1)
            d = distance_to_obstacles(obstacle_mask(w.occ), w.resolution, w.origin, pts,
                                      window=radius + 2 * w.resolution).reshape(w.shape)
            labels, _ = ndimage.label(d > radius)
            self._labels[radius] = labels.astype(np.int32)
        return self._labels[radius]

    def components_near(self, radius: float, x: float, y: float) -> set:
        """Labels of the free components among the 3 x 3 cells around the point (x, y)."""
        labels = self.labels(radius)
        r, c = self.world.cell_of(x, y)
        rows, cols = labels.shape
        r, c = int(r), int(c)
        window = labels[max(0, r - 1):min(rows, r + 2), max(0, c - 1):min(cols, c + 2)]
        return {int(v) for v in window.ravel() if v > 0}


def check_start_set(world, team, poses: dict, space: FreeSpace | None = None):
    """``None`` when the start poses are valid on ``world``, else ``(where, message)``: ``where`` is a robot
    id, a pair ``Ri-Rj`` or ``""``. Valid: ``simulation.validate_starts`` accepts them (footprints free, pairs
    at least d_ij apart in the infinity norm) and every robot reaches every other robot's start through the
    free space inflated by its own radius (``FreeSpace``)."""
    import numpy as np

    from .simulation import validate_starts

    arrays = {rid: np.asarray(p, dtype=float) for rid, p in poses.items()}
    try:
        validate_starts(world, team, arrays, None)
    except InputError as exc:
        message = str(exc)
        if exc.key and message.startswith(f"{exc.key}: "):
            message = message[len(exc.key) + 2:]
        if exc.path:  # about the team file itself (e.g. mixed sampling times): name it
            message = f"{exc.path}: {message}"
        return (exc.key or "", message)
    space = space or FreeSpace(world)
    for a in team.robots:
        radius = a.radius
        home = space.components_near(radius, *arrays[a.id][:2])
        if not home:
            return (a.id, f"start ({arrays[a.id][0]:g}, {arrays[a.id][1]:g}) has no free room to move: no cell "
                          f"centre next to it is farther than the radius {radius:g} m from every obstacle")
        for b in team.robots:
            if b.id != a.id and not home & space.components_near(radius, *arrays[b.id][:2]):
                return (f"{a.id}", f"{a.id} cannot reach the start of {b.id} ({arrays[b.id][0]:g}, "
                                   f"{arrays[b.id][1]:g}) through the map's free space inflated by its radius "
                                   f"{radius:g} m: the starts are not mutually reachable")
    return None


def random_start_sets(world, team, n: int, seed: int, *, space: FreeSpace | None = None, path=None,
                      key="random") -> list[dict]:
    """``n`` random start configurations ``{id: (x, y, theta)}`` that pass ``check_start_set``.

    Each robot is placed on a cell centre drawn uniformly from the largest component of the free space
    inflated by its radius, its heading uniformly in [-pi, pi) (rounded to 1e-3 rad); a draw that fails the
    checks is redrawn, up to ``RANDOM_START_TRIES`` times per configuration (``InputError`` naming
    ``path`` and ``key`` when that is not enough). Deterministic for a given seed.
    """
    import numpy as np

    space = space or FreeSpace(world)
    rng = np.random.default_rng(int(seed))
    candidates = {}
    for entry in team.robots:
        labels = space.labels(entry.radius)
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        if sizes.max() == 0:
            raise InputError(f"the map has no free room for robot {entry.id} (radius {entry.radius:g} m)",
                             path, f"{key}.random")
        candidates[entry.id] = np.flatnonzero(labels.ravel() == int(sizes.argmax()))
    cols = world.shape[1]
    out = []
    for _ in range(int(n)):
        for _attempt in range(RANDOM_START_TRIES):
            poses = {}
            for entry in team.robots:
                cell = int(rng.choice(candidates[entry.id]))
                x, y = world.cell_center(cell // cols, cell % cols)
                theta = round(float(rng.uniform(-math.pi, math.pi)), 3)
                poses[entry.id] = (round(float(x), 6), round(float(y), 6), max(-math.pi, theta))
            if check_start_set(world, team, poses, space) is None:
                out.append(poses)
                break
        else:
            raise InputError(f"could not draw a valid start configuration in {RANDOM_START_TRIES} tries (the "
                             f"free space is too small for the team at its prescribed distances)", path,
                             f"{key}.random")
    return out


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
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:
        import threading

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
        import numpy as np

        from .maps import load_map
        from .simulation import get_planner, prepare_episode_dir, run_episode
        from .team import load_team

        world = load_map(task["world"])
        team = load_team(task["team"])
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
    from . import budget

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
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _run_local(tasks: list[dict], episodes_dir: Path, workers: int, on_result, log) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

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
    from .config import check_keys, check_str
    from .fileio import read_yaml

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
        from distributed.security import Security
    except ImportError:
        raise InputError("running on a Dask cluster needs dask[distributed] (pip install 'symexp[cluster]')",
                         key="--scheduler") from None
    return Security(tls_ca_file=files["ca_file"], tls_client_cert=files["cert"], tls_client_key=files["key"],
                    require_encryption=True)


def _run_dask(tasks: list[dict], episodes_dir: Path, address: str, on_result, log, security=None) -> None:
    try:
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


# ---------------------------------------------------------------------------------------------- sweep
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
    import numpy as np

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
    ``out/summary.csv`` (module docstring: layout, resumability, execution).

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
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", out)
    episodes_dir = out / "episodes"
    try:
        episodes_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder: {exc.strerror or exc}", out) from None
    episodes = spec.episodes()
    names = [ep.name for ep in episodes]
    with _lock(out):
        stale = clean_temporary(episodes_dir)
        if stale:
            log(f"sweep: removed {stale} leftover temporary folder(s) of an interrupted sweep")
        status: dict = {}
        errors: dict = {}
        workers_seen = _previous_workers(out)
        result = SweepResult(out=out, total=len(episodes))
        for ep in episodes:
            folder = episodes_dir / ep.name
            error_file = episodes_dir / f"{ep.name}.error.json"
            if is_complete(folder):
                _check_existing(ep, folder, spec.team)
                status[ep.name] = "done"
                result.skipped.append(ep.name)
                error_file.unlink(missing_ok=True)
            else:
                if folder.exists():  # not made by a sweep (those are renamed in complete): not ours to keep
                    shutil.rmtree(folder)
                status[ep.name] = "pending"
        to_run = [ep.task() for ep in episodes if status[ep.name] == "pending"]
        started = _now()
        if not to_run:
            where = "none (every episode was complete)"
        elif scheduler:
            where = f"Dask scheduler {scheduler}"
        else:
            where = f"{min(workers or default_workers(), len(to_run))} local worker process(es)"

        def write_state(finished: str | None = None) -> None:
            entries = []
            for ep in episodes:
                entry = {"name": ep.name, "map": ep.map, "start_set": ep.start_set, "planner": ep.planner,
                         "seed": ep.seed, "status": status[ep.name], "folder": f"episodes/{ep.name}",
                         "world": ep.world, "starts": {k: list(v) for k, v in ep.starts.items()}}
                if ep.name in workers_seen and status[ep.name] == "done":
                    entry["worker"] = workers_seen[ep.name]
                if ep.name in errors:
                    entry["error"] = errors[ep.name]
                    entry["error_file"] = f"episodes/{ep.name}.error.json"
                entries.append(entry)
            counts = {s: sum(1 for v in status.values() if v == s) for s in ("done", "failed", "pending")}
            write_json(out / "sweep.json", {
                "format": SWEEP_FORMAT, "spec_path": str(spec.path), "spec": spec.data, "spec_text": spec.text,
                "team": str(spec.team_path), "planners": list(spec.planners), "seeds": list(spec.seeds),
                "maps": [{"name": m.name, "path": str(m.path), "digest": m.digest,
                          "start_sets": [s.name for s in m.start_sets]} for m in spec.maps],
                "max_time_s": spec.max_time, "stall_limit_s": spec.stall_limit, "executor": where,
                "started": started, "finished": finished, "counts": counts, "versions": versions(),
                "episodes": entries})

        write_state()
        if on_start:
            on_start(len(to_run), len(result.skipped))
        counts = {"done": 0, "failed": 0, "to_run": len(to_run)}
        by_name = {t["name"]: t for t in to_run}

        def record(res: dict) -> None:
            name = res["name"]
            error_file = episodes_dir / f"{name}.error.json"
            if res["status"] == "done" and is_complete(episodes_dir / name):
                status[name] = "done"
                workers_seen[name] = {k: res.get(k) for k in ("host", "pid", "wall_s", "numba_threads")}
                errors.pop(name, None)
                error_file.unlink(missing_ok=True)
                result.ran.append(name)
                counts["done"] += 1
            else:
                error = res.get("error") or {"type": "Unknown", "message": "the episode did not complete",
                                             "traceback": None}
                status[name] = "failed"
                errors[name] = f"{error['type']}: {error['message']}"
                write_json(error_file, {"name": name, "task": by_name.get(name), "error": error,
                                        "host": res.get("host"), "pid": res.get("pid"), "time": _now()})
                result.failed.append(name)
                counts["failed"] += 1
            write_state()
            if on_result:
                on_result(res, dict(counts))

        interrupted = False
        try:
            if to_run:
                if scheduler:
                    _run_dask(to_run, episodes_dir.resolve(), scheduler, record, log, security)
                else:
                    _run_local(to_run, episodes_dir.resolve(), workers or default_workers(), record, log)
        except BaseException:
            interrupted = True
            raise
        finally:
            # Tasks cancelled on a Dask cluster may still be running there (they finish and rename their
            # episode into place); their temporary folders are left to the next sweep's start.
            if not (interrupted and scheduler):
                clean_temporary(episodes_dir)
            result.pending = [n for n in names if status[n] == "pending"]
            write_state(finished=_now())
            write_summary(out, [episodes_dir / n for n in names if status[n] == "done"])
    return result


def write_summary(out: Path, folders) -> None:
    """``out/summary.csv`` of the complete episodes (``results.summary_rows``, labels from ``sweep.json``)."""
    from .results import load_episodes, write_summary_csv

    records = load_episodes([out], require=False) if list(folders) else []
    write_summary_csv(out / "summary.csv", records)
