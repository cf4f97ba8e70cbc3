"""``symexp animate``: an episode folder as a GIF or MP4.

Every frame shows, at one simulated time: the team's merged map then (``map_history.npz``), the robots with
their footprints (disc of their radius, heading tick) and trajectories so far, each in its colour, the
targets chosen at the last decision with their T (solid), S (dashed) and F (dotted) windows in their robot's
colour (a baseline's goals, from the ``targets`` events, as its T), the events so far where they happened
(collisions, person contacts, ``no_plan``), the people at that time with their paths so far (``people.csv``,
when the episode has people), and the coverage so far (explored fraction over simulated time, from
``episode.json``'s ``coverage_over_time``). The title names the arena, the planner and the time; axes in
metres, scale bar and a legend whose entries and order are the same in every frame (``viz.pictures``).

The merged map over time is ``map_history.npz`` (``maps.map_history``). Episodes written before it take the
map of the episode's per-decision folders, preferred when present::

    decisions/NNNN/map.npz        the merged map at that decision
    decisions/NNNN/decision.json  {"decision", "step", "t", "robots", "chosen": {id: {"rank", "target",
                                   "T", "S", "F"}}}: the robots decided then; the others keep their last choice

else from the per-round folders ``rounds/NNN/map.npz`` + ``round.json`` (``chosen: {id: {rank, target}}``;
the windows are looked up by rank in ``rounds/NNN/targets.json``) with each round's start time from the
first ``{"type": "round"}`` event of ``events.jsonl``. Poses come from ``trajectory.csv`` (t, robot, x, y,
theta, v, omega). Before the first decision the final map is not shown: the frame shows the first decision's
map. Needs matplotlib (the ``plot`` extra); MP4 is written with OpenCV (mp4v), GIF with Pillow.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..maps.frontiers import frontier_cells
from ..maps.map_files import load_map
from ..maps.map_history import history_of
from ..maps.occupancy import FREE, OccupancyMap
from . import pictures
from .episode_picture import CUT_OFF

FORMATS = (".gif", ".mp4")


@dataclass
class Keyframe:
    """The merged map and chosen targets from simulated time ``t`` on."""

    t: float
    map_path: Path
    chosen: dict = field(default_factory=dict)  # id -> {"target": [x0, x1, y0, y1], "T"/"S"/"F": [[..], [..]]}


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read: {exc}", path) from None


def keyframes(folder) -> list[Keyframe]:
    """The episode's decisions (``decisions/``) or rounds (``rounds/``) in time order (module docstring)."""
    folder = Path(folder)
    out = []
    decisions = sorted(p for p in (folder / "decisions").glob("*") if (p / "decision.json").is_file()
                       and (p / "map.npz").is_file())
    if decisions:
        decided = [(_read_json(d / "decision.json"), d) for d in decisions]
        chosen: dict = {}  # a decision names the robots it re-planned: the others keep their last choice
        for data, d in sorted(decided, key=lambda x: (float(x[0].get("t", 0.0)), x[0].get("decision", 0))):
            chosen = {**chosen, **(data.get("chosen") or {})}
            out.append(Keyframe(float(data.get("t", 0.0)), d / "map.npz", dict(chosen)))
        return out
    starts = {}
    events = folder / "events.jsonl"
    if events.is_file():
        for line in events.read_text(encoding="utf-8").splitlines():
            if not line.strip():
                continue
            ev = json.loads(line)
            if ev.get("type") == "round" and "round" in ev:
                starts.setdefault(int(ev["round"]), float(ev["t"]))
    for d in sorted((folder / "rounds").glob("*")):
        if not (d / "map.npz").is_file() or not d.name.isdigit():
            continue
        number = int(d.name)
        chosen = {}
        if (d / "round.json").is_file():
            windows = _read_json(d / "targets.json").get("robots", {}) if (d / "targets.json").is_file() else {}
            for rid, c in (_read_json(d / "round.json").get("chosen") or {}).items():
                entry = {"target": c.get("target"), "rank": c.get("rank")}
                match = next((t for t in windows.get(rid, []) if t.get("rank") == c.get("rank")), None)
                if match is not None:
                    entry.update({w: match[w] for w in ("T", "S", "F") if w in match})
                chosen[rid] = entry
        out.append(Keyframe(starts.get(number, float("nan")), d / "map.npz", chosen))
    if any(np.isnan(k.t) for k in out):  # rounds without a start event: spread them in folder order
        out = [Keyframe(float(i) if np.isnan(k.t) else k.t, k.map_path, k.chosen) for i, k in enumerate(out)]
    return sorted(out, key=lambda k: k.t)


def read_trajectory(folder) -> dict:
    """``{id: (t (K,), poses (K, 3))}`` from ``trajectory.csv``."""
    path = Path(folder) / "trajectory.csv"
    rows: dict = {}
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            for r in csv.DictReader(fh):
                rows.setdefault(r["robot"], []).append((float(r["t"]), float(r["x"]), float(r["y"]),
                                                        float(r["theta"])))
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"cannot read the trajectory: {exc}", path) from None
    return {rid: (np.array([v[0] for v in vals]), np.array([v[1:] for v in vals])) for rid, vals in rows.items()}


def read_people(folder) -> dict:
    """``{id: (t (K,), positions (K, 2))}`` from ``people.csv`` (empty when the episode has no people)."""
    path = Path(folder) / "people.csv"
    if not path.is_file():
        return {}
    rows: dict = {}
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            for r in csv.DictReader(fh):
                rows.setdefault(r["person"], []).append((float(r["t"]), float(r["x"]), float(r["y"])))
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"cannot read the people: {exc}", path) from None
    return {pid: (np.array([v[0] for v in vals]), np.array([v[1:] for v in vals])) for pid, vals in rows.items()}


def frame_times(traj: dict, max_frames: int) -> np.ndarray:
    times = np.unique(np.concatenate([t for t, _ in traj.values()])) if traj else np.zeros(1)
    if len(times) > max_frames:
        times = times[np.unique(np.round(np.linspace(0, len(times) - 1, max_frames)).astype(int))]
    return times


def read_events(folder) -> list[dict]:
    """The events of ``events.jsonl`` (none when it is missing)."""
    path = Path(folder) / "events.jsonl"
    if not path.is_file():
        return []
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except ValueError:
                raise InputError(f"line {n}: invalid JSON", path) from None
    return out


class Animator:
    """Draws the frames of one episode folder on one figure (``frame(t)``; module docstring)."""

    def __init__(self, folder, max_side_in: float = 6.0):
        folder = Path(folder)
        if not (folder / "episode.json").is_file():
            raise InputError("not an episode folder (no episode.json)", folder)
        episode = _read_json(folder / "episode.json")
        inputs = episode.get("inputs") or {}
        robots = ((inputs.get("team") or {}).get("robots")) or {}
        self.radii = {rid: float((spec or {}).get("radius", 0.1)) if isinstance(spec, dict) else 0.1
                      for rid, spec in robots.items()}
        self.traj = read_trajectory(folder)
        self.people = read_people(folder)
        self.people_radii = {str(p.get("id")): float(p.get("radius", 0.25))
                             for p in ((inputs.get("people") or {}).get("contents") or []) if isinstance(p, dict)}
        self.ids = [rid for rid in robots if rid in self.traj] + [rid for rid in self.traj if rid not in robots]
        self.keys = keyframes(folder)
        self.history = history_of(folder)
        self.final = load_map(folder / "final_map.yaml") if (folder / "final_map.yaml").is_file() else None
        if not self.keys and self.final is None and self.history is None:
            raise InputError("the episode has neither map_history.npz, decisions/, rounds/ nor final_map.yaml",
                             folder)
        self.tau = float(inputs.get("sampling_time_s") or 1.0)
        metrics = episode.get("metrics") or {}
        termination = metrics.get("termination")
        self.label = (f"{inputs.get('name', folder.name)}: {inputs.get('planner', 'planner')}"
                      + (f" (ends {termination}{', cut off' if termination in CUT_OFF else ''})" if termination
                         else ""))
        self.events = read_events(folder)
        self._maps: dict = {}
        ref = self.final if self.final is not None else self._map_at(float("inf"))
        self.res, self.origin = ref.resolution, ref.origin
        self.bounds = pictures.map_bounds(ref.shape, self.res, self.origin)
        self.extent = pictures.crop_extent(ref.occ, self.res, self.origin)
        self.coverage = np.asarray(metrics.get("coverage_over_time") or [[0.0, 0.0]], dtype=float)
        self.t_end = float(max(self.coverage[-1, 0], max((t[-1] for t, _ in self.traj.values()), default=0.0),
                               1e-9))
        plt = pictures.pyplot()
        w, h = self.extent[1] - self.extent[0], self.extent[3] - self.extent[2]
        scale = max_side_in / max(w, h, 1e-3)
        width, height = w * scale + 3.8, h * scale + 2.4
        self.fig = plt.figure(figsize=(width, height), dpi=90)
        left, right = 0.75 / width, 3.0 / width
        self.ax = self.fig.add_axes([left, 1.7 / height, 1 - left - right, (h * scale) / height])
        self.cax = self.fig.add_axes([left, 0.45 / height, 1 - left - right, 0.8 / height])
        self.legend_entries = self._legend()

    def _map_at(self, t: float) -> OccupancyMap:
        """The merged map at ``t``: ``map_history.npz``, else the last keyframe's (the first before it)."""
        if self.history is not None:
            k = int(np.floor(t / self.tau + 1e-9)) if np.isfinite(t) else 1 << 40
            if k not in self._maps:
                self._maps = {k: self.history.occupancy_map(next(self.history.maps_at([k]))[1])}
            return self._maps[k]
        k = None
        for cand in self.keys:
            if cand.t <= t + 1e-9:
                k = cand
        k = k or (self.keys[0] if self.keys else None)
        if k is None:
            return self.final
        if k.map_path not in self._maps:
            self._maps[k.map_path] = load_map(k.map_path)
        return self._maps[k.map_path]

    def _chosen_at(self, t: float) -> dict:
        """``{id: {"T"|"S"|"F"|"target": box}}``: the decisions' choices at ``t``, else the ``targets`` events'
        goals (the baselines report their goals only)."""
        chosen: dict = {}
        for k in self.keys:
            if k.t <= t + 1e-9:
                chosen = k.chosen
        if self.keys:
            return chosen
        for ev in self.events:
            if ev.get("type") == "targets" and float(ev.get("t", 0.0)) <= t + 1e-9:
                chosen = {rid: {"target": box} for rid, box in (ev.get("targets") or {}).items()}
        return chosen

    def _marks_at(self, t: float) -> list:
        out = []
        for ev in self.events:
            if float(ev.get("t", 0.0)) > t + 1e-9:
                continue
            if ev.get("type") == "collision" and "x" in ev:
                out.append(pictures.Mark(str(ev.get("kind")), float(ev["x"]), float(ev["y"])))
            elif ev.get("type") == "no_plan" and ev.get("robot") in self.traj:
                times, poses = self.traj[ev["robot"]]
                k = int(np.clip(np.searchsorted(times, float(ev["t"]) - 1e-9), 0, len(times) - 1))
                out.append(pictures.Mark("no_plan", float(poses[k, 0]), float(poses[k, 1])))
        return [m for m in out if m.kind in pictures.MARK_STYLES]

    def _legend(self) -> list:
        """The same entries in every frame: robots, windows, the events this episode has, frontiers, map."""
        tracks = [pictures.Track(rid, pictures.robot_colour(i), self.radii.get(rid, 0.1), np.zeros((0, 2)))
                  for i, rid in enumerate(self.ids)]
        kinds = {m.kind for m in self._marks_at(float("inf"))}
        people = [pictures.person_legend()] if self.people else []
        return (pictures.track_legend(tracks) + people + pictures.window_legend() + pictures.mark_legend(kinds)
                + [pictures.frontier_legend()] + pictures.map_legend())

    def frame(self, t: float):
        """Draw the frame at simulated time ``t`` and return the figure."""
        ax, cax = self.ax, self.cax
        m = self._map_at(float(t))
        ax.clear()
        cax.clear()
        pictures.draw_map(ax, pictures.map_rgb(m.occ), self.res, self.origin, self.extent)
        pictures.draw_frontiers(ax, frontier_cells(np.asarray(m.occ)), self.res, self.origin)
        tracks = []
        for i, rid in enumerate(self.ids):
            times, poses = self.traj[rid]
            tracks.append(pictures.Track(rid, pictures.robot_colour(i), self.radii.get(rid, 0.1),
                                         poses[times <= t + 1e-9]))
        chosen = self._chosen_at(float(t))
        for tr in tracks:
            c = chosen.get(tr.label) or {}
            windows = {w: c.get(w) for w in "TSF"}
            if windows["T"] is None and c.get("target") is not None:
                windows["T"] = c["target"]
            pictures.draw_windows(ax, windows, tr.colour, self.bounds)
        pictures.draw_tracks(ax, pictures.person_tracks(
            {pid: xy[times <= t + 1e-9] for pid, (times, xy) in self.people.items()}, self.people_radii) + tracks)
        pictures.draw_marks(ax, self._marks_at(float(t)))
        known_free = float(np.count_nonzero(np.asarray(m.occ) == FREE)) * self.res * self.res
        ax.set_title(f"{self.label}; t = {float(t):g} s of {self.t_end:g} s, {known_free:.1f} m$^2$ known free",
                     fontsize=10)
        pictures.legend(ax, self.legend_entries)
        shown = self.coverage[self.coverage[:, 0] <= t + 1e-9]
        cax.plot(self.coverage[:, 0], 100 * self.coverage[:, 1], color="0.8", lw=1)
        if len(shown):
            cax.plot(shown[:, 0], 100 * shown[:, 1], color="black", lw=1.5)
        cax.set_xlim(0, self.t_end)
        cax.set_ylim(0, 101)
        cax.set_xlabel("simulated time [s]", fontsize=8)
        cax.set_ylabel("explored [%]", fontsize=8)
        cax.tick_params(labelsize=7)
        return self.fig

    def close(self) -> None:
        pictures.pyplot().close(self.fig)


def render_frames(folder, max_frames: int = 200, max_side_in: float = 6.0):
    """Yield the frames (RGB ``uint8``, all one size) of the episode in ``folder``."""
    anim = Animator(folder, max_side_in)
    try:
        for t in frame_times(anim.traj, max_frames):
            fig = anim.frame(float(t))
            fig.canvas.draw()
            yield np.array(np.asarray(fig.canvas.buffer_rgba())[:, :, :3])
    finally:
        anim.close()


def write_animation(folder, output, fps: float = 8.0, max_frames: int = 200) -> dict:
    """Write the animation of the episode in ``folder`` to ``output`` (.gif or .mp4); returns
    ``{"output", "frames", "fps"}``. ``InputError`` for another suffix or without matplotlib."""
    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"the animation must be a .gif or .mp4 file, got {output.name!r}", output)

    if not pictures.have_matplotlib():
        raise InputError("symexp animate needs matplotlib: pip install 'symexp[plot]'")
    frames = list(render_frames(folder, max_frames=max_frames))
    if not frames:
        raise InputError("the episode has no trajectory rows to animate", folder)
    tmp = output.with_name(f".{output.name}.tmp{suffix}")
    try:
        if suffix == ".gif":
            # lazy: Pillow comes with the optional matplotlib (the plot extra)
            from PIL import Image

            images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames]
            images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
        else:
            h, w = frames[0].shape[:2]
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
            if not writer.isOpened():
                raise InputError("OpenCV cannot write MP4 here (no mp4v encoder); write a .gif instead", output)
            for f in frames:
                writer.write(np.ascontiguousarray(f[:, :, ::-1]))
            writer.release()
        tmp.replace(output)
    except OSError as exc:
        raise InputError(f"cannot write the animation: {exc.strerror or exc}", output) from None
    finally:
        tmp.unlink(missing_ok=True)
    return {"output": str(output), "frames": len(frames), "fps": fps}
