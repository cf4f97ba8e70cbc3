"""Episode and sweep folders as data: their layout, loading, summary rows and provenance (paper section IV-B).

An episode folder (``sim.episode.run_episode``) is complete once its ``episode.json`` exists (written last)
and does not say ``"partial": true``. A sweep folder (``experiments.sweep.run_sweep``) holds::

    OUT/sweep.json                   format SWEEP_FORMAT: the spec, every episode with its status
    OUT/summary.csv                  one row per complete episode (``summary_rows``)
    OUT/episodes/<map>__<startset>__<planner>__seed<N>/   episode folders (``episode_name``, ``EPISODE_NAME``)
    OUT/episodes/<name>.error.json   the error of a failed episode

Both ``experiments.sweep`` (which writes these folders) and ``experiments.report`` (which reads them) use this module, so the layout
has one owner. Labels: an episode of a sweep takes its map, start set, planner and seed from ``sweep.json``; a
lone episode folder from its name when it has the sweep's form, else from its ``episode.json`` (its
``inputs.name``, else ``sim.episode_files.arena_name`` of the world file, ``team`` or the starts file's stem, planner,
seed). Episodes with the same arena name but different world digests get the digest's first 8 characters
(``map@1a2b3c4d``), so they are never averaged together.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

from ..errors import InputError
from ..fileio import read_json, write_text
from ..sim.episode_files import arena_name

# The report's two headline tables (one name per metric: episode.json's key, shown as METRIC_LABELS says).
HEADLINE_TABLES = {
    "Exploration": ("exploration_time_s", "T90_s", "T99_s", "explored_fraction", "path_length_total_m",
                    "overlap_rate"),
    "Safety": ("robot_robot_collisions", "robot_obstacle_collisions", "robot_person_contacts",
               "robot_caused_person_contacts", "min_clearance_m", "min_separation_m", "rounds"),
}
HEADLINE_METRICS = tuple(m for ms in HEADLINE_TABLES.values() for m in ms)
# How a metric is shown: (label with its unit, factor from the stored value); fractions are shown in %.
METRIC_LABELS = {
    "exploration_time_s": ("exploration time [s]", 1), "steps": ("sampling instants", 1),
    "explored_fraction": ("explored [%]", 100), "explored_fraction_reachable": ("explored, reachable area [%]", 100),
    "explored_area_m2": ("explored area [m²]", 1), "robot_obstacle_collisions": ("robot-obstacle collisions", 1),
    "robot_robot_collisions": ("robot-robot collisions", 1), "min_clearance_m": ("min clearance [m]", 1),
    "min_separation_m": ("min separation [m]", 1), "min_separation_inf_m": ("min separation, inf-norm [m]", 1),
    "rounds": ("rounds or decisions", 1), "T90_s": ("T90 [s]", 1), "T99_s": ("T99 [s]", 1),
    "path_length_total_m": ("path length, all robots [m]", 1), "overlap_rate": ("sensing overlap [%]", 100),
    "reachable_frontier_m2": ("reachable frontier left [m²]", 1),
    "robot_person_contacts": ("robot-person contacts", 1),
    "robot_caused_person_contacts": ("robot-caused person contacts", 1),
    "min_person_clearance_m": ("min clearance to people [m]", 1),
    "synthesis_s_total": ("synthesis wall time [s]", 1), "synthesis_s_max": ("longest synthesis [s]", 1),
    "planning_s_total": ("planning wall time [s]", 1), "wall_s": ("episode wall time [s]", 1),
    "planning_wall_s": ("planner wall time [s]", 1), "partial": ("partial", 1),
}
_UNITS = (("_m2", "m²"), ("_s", "s"), ("_m", "m"))


def metric_label(metric: str) -> str:
    """``"exploration time [s]"`` for ``exploration_time_s`` (``METRIC_LABELS``, else from the key's unit
    suffix: ``path_length_m_R1`` -> ``path length R1 [m]``)."""
    if metric in METRIC_LABELS:
        return METRIC_LABELS[metric][0]
    for suffix, unit in _UNITS:
        if metric.endswith(suffix):
            return f"{metric[: -len(suffix)].replace('_', ' ')} [{unit}]"
        if f"{suffix}_" in metric:  # a per-robot column: path_length_m_R1
            head, _, rid = metric.partition(f"{suffix}_")
            return f"{head.replace('_', ' ')} {rid} [{unit}]"
    return metric.replace("_", " ")


def metric_scale(metric: str) -> float:
    """The factor from a stored value to the shown one (fractions are shown in %)."""
    return METRIC_LABELS.get(metric, ("", 1))[1]


def reports_synthesis(rec) -> bool:
    """Whether the episode's planner reported synthesis times of its own: the simulator records a planner's
    planning time as ``synthesis_s`` when it reports none (the baselines), so then the two lists are equal."""
    s, p = rec.metrics.get("synthesis_s"), rec.metrics.get("planning_s")
    if not isinstance(s, list) or not s:
        return False
    if not isinstance(p, list) or len(s) != len(p):
        return True
    return any(abs(float(a) - float(b)) > 1e-9 for a, b in zip(s, p))


# ----------------------------------------------------------------------------------------------- tables
def is_finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def groups(records) -> dict:
    """``{(map, planner): [records]}`` in the order first seen."""
    out: dict = {}
    for r in records:
        out.setdefault((r.map, r.planner), []).append(r)
    return out


def group_stats(records) -> list[dict]:
    """Mean/min/max of every numeric summary column (not the seed) per (map, planner):
    ``[{"metric", "map", "planner", "n", "mean", "min", "max"}]``, metrics in summary order."""
    columns, rows = summary_rows(records)
    by_group: dict = {}
    for rec, row in zip(records, rows):
        by_group.setdefault((rec.map, rec.planner), []).append(row)
    out = []
    for col in columns:
        if col in IDENTITY_COLUMNS:
            continue
        for (map_name, planner), members in by_group.items():
            values = [float(r[col]) for r in members if is_finite_number(r.get(col))]
            if not values:
                continue
            out.append({"metric": col, "map": map_name, "planner": planner, "n": len(values),
                        "mean": sum(values) / len(values), "min": min(values), "max": max(values)})
    return out


def termination_counts(records) -> str:
    """``"5 complete, 2 max_time"``: the episodes per termination, most frequent first."""
    counts: dict = {}
    for r in records:
        t = str(r.metrics.get("termination"))
        counts[t] = counts.get(t, 0) + 1
    return ", ".join(f"{v} {k}" for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def first_seen(records, attr) -> list:
    out = []
    for r in records:
        v = getattr(r, attr)
        if v not in out:
            out.append(v)
    return out


SWEEP_FORMAT = "symexp-sweep-1"
IDENTITY_COLUMNS = ("name", "map", "start_set", "planner", "seed")
# Columns that measure wall-clock time: they differ between two runs of the same episode.
WALL_TIME_COLUMNS = ("synthesis_s_total", "synthesis_s_max", "planning_s_total", "wall_s", "planning_wall_s")
EPISODE_NAME = re.compile(r"^(?P<map>.+?)__(?P<start_set>.+?)__(?P<planner>.+?)__seed(?P<seed>\d+)$")


# ------------------------------------------------------------------------------------------------ layout
def episode_name(map_name: str, start_set: str, planner: str, seed: int) -> str:
    """``<map>__<startset>__<planner>__seed<N>``: the episode's folder name in ``OUT/episodes/``."""
    return f"{map_name}__{start_set}__{planner}__seed{int(seed)}"


def is_complete(folder) -> bool:
    """An episode folder is complete once its ``episode.json`` exists (the simulator writes it last) and does
    not say ``"partial": true`` (an episode cut short by a wall budget or a signal is run again)."""
    path = Path(folder) / "episode.json"
    if not path.is_file():
        return False
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("partial") is not True
    except (OSError, ValueError, AttributeError):
        return False


def read_sweep(out) -> dict:
    """The ``sweep.json`` of a sweep folder (``InputError`` when it is missing or not a sweep)."""
    out = Path(out)
    data = read_json(out / "sweep.json")
    if data.get("format") != SWEEP_FORMAT or not isinstance(data.get("episodes"), list):
        raise InputError(f"not a symexp sweep file (format {data.get('format')!r})", out / "sweep.json")
    return data


# ----------------------------------------------------------------------------------------------- loading
@dataclass(frozen=True)
class EpisodeRecord:
    """An episode with an ``episode.json``: its labels, its folder and the parsed file. ``partial``: the
    episode was cut short from outside (``--max-wall``, a signal) and its metrics stop there."""

    name: str
    map: str
    start_set: str
    planner: str
    seed: int
    folder: Path
    episode: dict

    @property
    def metrics(self) -> dict:
        return self.episode.get("metrics") or {}

    @property
    def partial(self) -> bool:
        return self.episode.get("partial") is True


@dataclass(frozen=True)
class MissingEpisode:
    """An episode without a usable ``episode.json``: one a sweep lists that failed or did not run, or a
    folder given (or listed) whose ``episode.json`` is absent (a killed run leaves only ``decisions/``) or
    unreadable. ``experiments.sweep``: the sweep or folder it was found through."""

    name: str
    status: str
    error: str | None
    sweep: Path


def _read_episode(folder: Path) -> dict:
    path = folder / "episode.json"
    data = read_json(path)
    if not isinstance(data.get("metrics"), dict) or not isinstance(data.get("inputs"), dict):
        raise InputError("not a symexp episode file (no 'metrics' or 'inputs')", path)
    return data


def _labels_from_episode(folder: Path, episode: dict) -> tuple:
    inputs = episode["inputs"]
    planner = str(inputs.get("planner") or "unknown")
    seed = int(inputs.get("seed") or 0)
    match = EPISODE_NAME.match(folder.name)
    if match and match["planner"] == planner and int(match["seed"]) == seed:
        return match["map"], match["start_set"], planner, seed
    world = (inputs.get("world") or {}).get("path")
    starts_path = inputs.get("starts_path")
    name = inputs.get("name") or arena_name(world)
    return (str(name), Path(starts_path).stem if starts_path else "team", planner, seed)


def _separate_maps(records: list) -> list:
    """Relabel records whose arena name is shared by different worlds (by digest) as ``name@digest8``."""
    digests: dict = {}
    for r in records:
        digests.setdefault(r.map, set()).add(((r.episode.get("inputs") or {}).get("world") or {}).get("digest"))
    out = []
    for r in records:
        if len(digests[r.map]) > 1:
            digest = ((r.episode.get("inputs") or {}).get("world") or {}).get("digest") or "unknown"
            r = replace(r, map=f"{r.map}@{str(digest)[:8]}")
        out.append(r)
    return out


def _sweep_entry(folder: Path):
    """The ``sweep.json`` entry of an episode folder that lies in a sweep's ``episodes/`` folder."""
    sweep_dir = folder.parent.parent
    if folder.parent.name != "episodes" or not (sweep_dir / "sweep.json").is_file():
        return None
    try:
        data = read_sweep(sweep_dir)
    except InputError:
        return None
    return next((e for e in data["episodes"] if e.get("name") == folder.name), None)


def collect(paths) -> tuple[list[EpisodeRecord], list[MissingEpisode]]:
    """Episodes of the given episode and sweep folders (or their ``episode.json``/``sweep.json``), each once,
    in the order given (a sweep in its spec's order), and the episodes that have no usable ``episode.json``
    (``MissingEpisode``): a sweep's episodes that failed or did not run, and folders without an episode.json
    or with an unreadable one. Such a folder never fails the whole report; a path that does not exist is an
    ``InputError`` naming it.
    """
    records: list[EpisodeRecord] = []
    missing: list[MissingEpisode] = []
    seen = set()

    def add(folder: Path, labels=None, source=None):
        key = folder.resolve()
        if key in seen:
            return
        seen.add(key)
        try:
            episode = _read_episode(folder)
        except InputError as exc:
            missing.append(MissingEpisode(folder.name, "unreadable", str(exc), source or folder))
            return
        if labels is None:
            entry = _sweep_entry(folder)
            if entry is not None:
                labels = (entry["map"], entry["start_set"], entry["planner"], int(entry["seed"]))
            else:
                labels = _labels_from_episode(folder, episode)
        records.append(EpisodeRecord(folder.name, *labels, folder=folder, episode=episode))

    for raw in paths:
        p = Path(raw)
        if p.is_file() and p.name in ("episode.json", "sweep.json"):
            p = p.parent
        if not p.exists():
            raise InputError("not found", p)
        if (p / "sweep.json").is_file():
            data = read_sweep(p)
            for entry in data["episodes"]:
                folder = p / entry.get("folder", f"episodes/{entry['name']}")
                if (folder / "episode.json").is_file():  # complete or partial
                    add(folder, (entry["map"], entry["start_set"], entry["planner"], int(entry["seed"])), p)
                else:
                    missing.append(MissingEpisode(entry["name"], entry.get("status", "pending"),
                                                  entry.get("error"), p))
        elif (p / "episode.json").is_file():
            add(p)
        elif p.is_dir():
            started = [d for d in ("decisions", "rounds") if (p / d).is_dir()]
            what = (f"an episode that did not finish ({started[0]}/ but no episode.json)" if started
                    else "neither an episode folder (no episode.json) nor a sweep folder (no sweep.json)")
            missing.append(MissingEpisode(p.name, "missing", what, p))
        else:
            raise InputError("neither an episode folder nor a sweep folder", p)
    return _separate_maps(records), missing


def load_episodes(paths, require: bool = True) -> list[EpisodeRecord]:
    """The episodes of ``paths`` with an ``episode.json`` (``collect``; partial ones included); ``InputError``
    when there are none and ``require``."""
    records, _ = collect(paths)
    if require and not records:
        raise InputError("no complete episodes to report in " + ", ".join(str(p) for p in paths))
    return records


# ---------------------------------------------------------------------------------------------- summary
def _scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


def summary_row(rec: EpisodeRecord) -> dict:
    """One flat row: the labels, every scalar metric, the per-robot path lengths (``path_length_m_<id>``;
    their sum is the metric ``path_length_total_m``), totals of the per-round lists (``synthesis_s_total`` and
    ``_max`` only for planners that report synthesis, ``reports_synthesis``; ``planning_s_total``), the mean
    time breakdown per robot (``time_driving_s``, ``time_waiting_s``, ...) and the wall times."""
    row = {"name": rec.name, "map": rec.map, "start_set": rec.start_set, "planner": rec.planner, "seed": rec.seed,
           "partial": rec.partial}
    m = rec.metrics
    for k, v in m.items():
        if _scalar(v) and k not in row:
            row[k] = v
    lengths = m.get("path_length_m")
    if isinstance(lengths, dict):
        row.setdefault("path_length_total_m", round(sum(float(x) for x in lengths.values()), 6))
        for rid, x in lengths.items():
            row[f"path_length_m_{rid}"] = x
    breakdown = m.get("time_breakdown_mean_s")
    if isinstance(breakdown, dict):
        for cls, seconds in breakdown.items():
            row[f"time_{cls}_s"] = seconds
    synth = m.get("synthesis_s")
    if isinstance(synth, list) and reports_synthesis(rec):
        row["synthesis_s_total"] = round(sum(float(x) for x in synth), 6)
        row["synthesis_s_max"] = round(max((float(x) for x in synth), default=0.0), 6)
    planning = m.get("planning_s")
    if isinstance(planning, list):
        row["planning_s_total"] = round(sum(float(x) for x in planning), 6)
    timing = rec.episode.get("timing") or {}
    for k in ("wall_s", "planning_wall_s"):
        if k in timing and _scalar(timing[k]):
            row[k] = timing[k]
    return row


def summary_rows(records) -> tuple[list[str], list[dict]]:
    """``(columns, rows)`` for ``summary.csv``: identity columns, then metrics in the order first seen, the
    wall-time columns last."""
    rows = [summary_row(r) for r in records]
    columns = list(IDENTITY_COLUMNS)
    for row in rows:
        for k in row:
            if k not in columns and k not in WALL_TIME_COLUMNS:
                columns.append(k)
    columns += [k for k in WALL_TIME_COLUMNS if any(k in row for row in rows)]
    return columns, rows


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def write_summary_csv(path, records, outputs=None) -> None:
    """``summary.csv``: one row per episode (``summary_rows``); missing values are empty. ``outputs``: an
    ``fileio.OutputSet`` to add it to (default: written atomically at once)."""
    columns, rows = summary_rows(records)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    (outputs.write_text if outputs is not None else write_text)(path, buf.getvalue())
