"""Sweep specs: the paper's comparison written as data (paper section IV-B, Fig. 2).

Section IV compares three approaches (the symbolic planner, frontier-based and multi-robot RRT exploration) on
three arenas with five starting configurations each. A *sweep spec* (``configs/sweeps/*.yaml``) says exactly
that; ``load_sweep_spec`` validates it and ``SweepSpec.episodes`` enumerates its episodes (``experiments.sweep.run_sweep``
runs them).

.. code-block:: yaml

    team: ../teams/paper3.yaml          # paths are relative to the spec file
    max_time: 1800                      # simulated seconds per episode (required)
    stall_limit: 300                    # optional, simulated seconds without progress (default 300)
    min_frontier_m: 0.5                 # optional, the stopping rule (maps.completion; default: the team's)
    min_gain_m2: 0.1                    # optional, likewise
    planners: [symbolic, frontier, rrt] # names in planners.PLANNERS (checked when run)
    seeds: [0]                          # a list of seeds >= 0, or a count N meaning 0 .. N-1
    maps:
      - path: ../../maps/arena_rooms/arena_rooms.yaml
        name: arena_rooms               # optional, default: the file's stem (its folder for map.yaml)
        starts:                         # start sets: explicit poses per robot id ...
          - {name: west, poses: {R1: [0.5, 0.5, 0.0], R2: [1.0, 0.5], R3: [1.5, 0.5]}}
          - {name: r, random: 3, seed: 7}   # ... or N random ones: r1, r2, r3 (same seed, same poses)

A pose is ``[x, y]`` or ``[x, y, theta]`` (m, m, rad; theta defaults to the team file's start theta). Every
start set is validated against the map before anything runs (``sim.starts.check_start_set``: the simulator's own
rules, ``sim.starts.validate_starts``, plus mutual reachability through the free space inflated by each
robot's radius); random start sets are drawn with ``sim.starts.random_start_sets``. Numbers go through
``config``'s validators. Any problem is an ``InputError`` naming the spec file and the key, e.g.
``maps[0].starts[1].poses.R2``.

Planner names are checked only for their form here: a name that is not in the table fails when its
episodes run (recorded per episode), so a spec that names a planner still being written stays valid.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from ..config import check_keys, check_number, check_pose
from ..errors import InputError
from ..fileio import read_yaml
from ..maps.map_files import load_map
from ..robots.team import load_team
from ..sim.episode_files import arena_name
from ..sim.starts import FreeSpace, check_start_set, random_start_sets
from .results import episode_name

DEFAULT_STALL_LIMIT_S = 300.0
MAX_RANDOM_START_SETS = 1000   # per ``random:`` entry (each is drawn and checked when the spec is read)
MAX_EPISODES = 100_000         # in one sweep
SPEC_KEYS = ("description", "team", "max_time", "stall_limit", "min_frontier_m", "min_gain_m2", "planners", "seeds",
             "maps")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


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
    stopping_rule: dict = field(default_factory=dict)

    def task(self) -> dict:
        return {"name": self.name, "map": self.map, "start_set": self.start_set, "planner": self.planner,
                "seed": self.seed, "world": self.world, "team": self.team,
                "starts": {k: list(v) for k, v in self.starts.items()}, "max_time": self.max_time,
                "stall_limit": self.stall_limit, "spec": self.spec, "stopping_rule": dict(self.stopping_rule)}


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
    stopping_rule: dict = field(default_factory=dict)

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
                            stall_limit=self.stall_limit, spec=str(self.path), stopping_rule=self.stopping_rule))
        return out


def _check_name(value, path, key) -> str:
    if not isinstance(value, str) or not _NAME.match(value) or "__" in value:
        raise InputError(f"expected a name of letters, digits, '.', '-' or '_' (no '__', not starting with "
                         f"a '.', '-' or '_'), got {value!r}", path, key)
    return value


def _required(data: dict, key: str, path, where: str = "", hint: str = ""):
    """``data[key]``, else ``InputError`` "missing key" naming ``where.key`` (and why it is needed)."""
    if key not in data:
        raise InputError("missing key" + (f" ({hint})" if hint else ""), path, f"{where}.{key}" if where else key)
    return data[key]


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

    path = Path(path)
    data = read_yaml(path)
    text = path.read_text(encoding="utf-8")
    base = path.resolve().parent
    check_keys(data, SPEC_KEYS, path)
    team_path = _resolve(_required(data, "team", path, hint="the team YAML, relative to this file"), base, path,
                         "team")
    team = load_team(team_path)
    max_time = check_number(_required(data, "max_time", path), "max_time", path, positive=True)
    stall_limit = check_number(data.get("stall_limit", DEFAULT_STALL_LIMIT_S), "stall_limit", path, positive=True)
    rule = team.stopping_rule.to_json()
    for key in rule:
        rule[key] = check_number(data.get(key, rule[key]), key, path, nonnegative=True)
    planners = _planners(data.get("planners"), path)
    seeds = _seeds(data.get("seeds", [0]), path)
    maps = _maps(data.get("maps"), base, team, path)
    total = sum(len(m.start_sets) for m in maps) * len(planners) * len(seeds)
    if total > MAX_EPISODES:
        raise InputError(f"{total} episodes (maps x start sets x planners x seeds), at most {MAX_EPISODES}", path)
    return SweepSpec(path=path.resolve(), text=text, data=data, team_path=team_path, team=team, maps=tuple(maps),
                     planners=tuple(planners), seeds=tuple(seeds), max_time=max_time, stall_limit=stall_limit,
                     stopping_rule=rule)


def _planners(planners, path) -> list[str]:
    """``planners:``, a non-empty list of distinct names."""
    if not isinstance(planners, list) or not planners:
        raise InputError("expected a non-empty list of planner names, e.g. [symbolic, frontier, rrt]", path,
                         "planners")
    for q, name in enumerate(planners):
        _check_name(name, path, f"planners[{q}]")
    if len(set(planners)) != len(planners):
        raise InputError(f"duplicate planner names in {planners}", path, "planners")
    return planners


def _seeds(seeds, path) -> list[int]:
    """``seeds:``, a list of distinct whole numbers >= 0, or a count N meaning 0 .. N-1."""
    if not isinstance(seeds, list):
        return list(range(check_number(seeds, "seeds", path, integer=True, minimum=1, maximum=MAX_EPISODES)))
    if not seeds:
        raise InputError("expected a non-empty list of seeds or a count", path, "seeds")
    seeds = [check_number(s, f"seeds[{q}]", path, integer=True, minimum=0) for q, s in enumerate(seeds)]
    if len(set(seeds)) != len(seeds):
        raise InputError(f"duplicate seeds in {seeds}", path, "seeds")
    return seeds


def _maps(maps_spec, base: Path, team, path) -> list[MapEntry]:
    """``maps:``, each map loaded and its start sets checked against it; names are distinct."""
    if not isinstance(maps_spec, list) or not maps_spec:
        raise InputError("expected a non-empty list of {path, name, starts}", path, "maps")
    maps: list[MapEntry] = []
    for q, entry in enumerate(maps_spec):
        maps.append(_map_entry(entry, f"maps[{q}]", base, team, path, taken={m.name for m in maps}))
    return maps


def _map_entry(entry, key: str, base: Path, team, path, taken: set) -> MapEntry:
    if not isinstance(entry, dict):
        raise InputError("expected a mapping {path, name, starts}", path, key)
    check_keys(entry, ("path", "name", "starts"), path, key)
    map_path = _resolve(_required(entry, "path", path, key), base, path, f"{key}.path")
    name = _check_name(entry.get("name", arena_name(map_path)), path, f"{key}.name")
    if name in taken:
        raise InputError(f"duplicate map name {name!r} (give each map a distinct name)", path, f"{key}.name")
    try:
        world = load_map(map_path)
    except InputError as exc:
        raise InputError(f"cannot load the map: {exc}", path, f"{key}.path") from None
    start_sets = _start_sets(entry.get("starts"), world, team, path, key)
    return MapEntry(name=name, path=map_path, digest=world.digest, start_sets=tuple(start_sets))


def _start_sets(spec, world, team, path, key) -> list[StartSet]:
    """A map's ``starts:``: each entry explicit poses or random draws; names are distinct."""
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
            out.extend(_random_sets(entry, world, team, space, path, skey))
        elif "poses" in entry:
            out.append(_explicit_set(entry, q, world, team, space, path, skey))
        else:
            raise InputError("expected either 'poses' (explicit poses per robot id) or 'random: N' with a seed",
                             path, skey)
    seen = {}
    for s in out:
        if s.name in seen:
            raise InputError(f"start set name {s.name!r} is used twice (also at {seen[s.name]})", path, s.key)
        seen[s.name] = s.key
    return out


def _random_sets(entry: dict, world, team, space, path, skey: str) -> list[StartSet]:
    """``{name: r, random: N, seed: S}``: the start sets ``r1 .. rN`` drawn from ``seed``."""
    check_keys(entry, ("name", "random", "seed"), path, skey)
    prefix = _check_name(entry.get("name", "r"), path, f"{skey}.name")
    n = check_number(entry["random"], f"{skey}.random", path, integer=True, minimum=1,
                     maximum=MAX_RANDOM_START_SETS)
    seed = check_number(_required(entry, "seed", path, skey, "random start sets need a seed, so the sweep is "
                                  "repeatable"), f"{skey}.seed", path, integer=True, minimum=0)
    draws = random_start_sets(world, team, n, seed, space=space, path=path, key=skey)
    return [StartSet(name=f"{prefix}{k}", poses=poses, key=skey, random_seed=seed)
            for k, poses in enumerate(draws, start=1)]


def _explicit_set(entry: dict, q: int, world, team, space, path, skey: str) -> StartSet:
    """``{name, poses: {id: [x, y(, theta)]}}``: one pose per robot of the team, checked on the map."""
    check_keys(entry, ("name", "poses"), path, skey)
    name = _check_name(entry.get("name", f"s{q + 1}"), path, f"{skey}.name")
    raw = entry["poses"]
    if not isinstance(raw, dict):
        raise InputError("expected a mapping {robot id: [x, y(, theta)]}", path, f"{skey}.poses")
    poses = {}
    for rid, value in raw.items():
        if rid not in team.ids:
            raise InputError(f"robot id {rid!r} is not in the team {team.ids}", path, f"{skey}.poses.{rid}")
        poses[rid] = tuple(float(v) for v in check_pose(value, f"{skey}.poses.{rid}", path,
                                                      default_theta=float(team.entry(rid).start[2])))
    missing = [rid for rid in team.ids if rid not in poses]
    if missing:
        raise InputError(f"no pose for robot(s) {missing}", path, f"{skey}.poses")
    poses = {rid: poses[rid] for rid in team.ids}
    problem = check_start_set(world, team, poses, space)
    if problem is not None:
        where, message = problem
        raise InputError(message, path, f"{skey}.poses" + (f".{where}" if where else ""))
    return StartSet(name=name, poses=poses, key=skey)
