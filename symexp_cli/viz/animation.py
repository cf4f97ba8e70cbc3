"""``symexp animate``: an episode folder as a GIF or MP4.

Every frame shows, at one simulated time: the team's merged map then, the robots with their footprints (disc of
their radius, heading tick), their trajectories so far, the targets chosen at the last decision with their
T (brown), S (green) and F (red) windows, and the coverage so far (explored fraction over simulated time, from
``metrics.coverage_over_time``). Axes in metres, scale bar and legend as in ``episode.png`` (``viz.pictures``).

The merged map over time comes from the episode's per-decision folders, preferred when present::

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
from ..maps.occupancy import FREE
from . import pictures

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


def frame_times(traj: dict, max_frames: int) -> np.ndarray:
    times = np.unique(np.concatenate([t for t, _ in traj.values()])) if traj else np.zeros(1)
    if len(times) > max_frames:
        times = times[np.unique(np.round(np.linspace(0, len(times) - 1, max_frames)).astype(int))]
    return times


def render_frames(folder, max_frames: int = 200, max_side_in: float = 6.0):
    """Yield the frames (RGB ``uint8``, all one size) of the episode in ``folder``."""

    folder = Path(folder)
    if not (folder / "episode.json").is_file():
        raise InputError("not an episode folder (no episode.json)", folder)
    episode = _read_json(folder / "episode.json")
    inputs = episode.get("inputs") or {}
    robots = ((inputs.get("team") or {}).get("robots")) or {}
    radii = {rid: float((spec or {}).get("radius", 0.1)) if isinstance(spec, dict) else 0.1
             for rid, spec in robots.items()}
    traj = read_trajectory(folder)
    ids = [rid for rid in robots if rid in traj] + [rid for rid in traj if rid not in robots]
    keys = keyframes(folder)
    final = load_map(folder / "final_map.yaml") if (folder / "final_map.yaml").is_file() else None
    if not keys and final is None:
        raise InputError("the episode has neither decisions/, rounds/ nor final_map.yaml", folder)
    maps = {}

    def map_at(t):
        k = None
        for cand in keys:
            if cand.t <= t + 1e-9:
                k = cand
        k = k or (keys[0] if keys else None)
        if k is None:
            return final, {}
        if k.map_path not in maps:
            maps[k.map_path] = load_map(k.map_path)
        return maps[k.map_path], k.chosen

    ref = final if final is not None else map_at(float("inf"))[0]
    res, origin = ref.resolution, ref.origin
    extent = pictures.crop_extent(ref.occ, res, origin)
    coverage = np.asarray((episode.get("metrics") or {}).get("coverage_over_time") or [[0.0, 0.0]], dtype=float)
    t_end = float(max(coverage[-1, 0], max((t[-1] for t, _ in traj.values()), default=0.0), 1e-9))
    plt = pictures.pyplot()
    w, h = extent[1] - extent[0], extent[3] - extent[2]
    scale = max_side_in / max(w, h, 1e-3)
    fig = plt.figure(figsize=(w * scale + 2.4, h * scale + 2.2), dpi=90)
    ax = fig.add_axes([0.1, 0.3, 0.62, 0.65])
    cax = fig.add_axes([0.1, 0.07, 0.62, 0.14])
    for t in frame_times(traj, max_frames):
        m, chosen = map_at(float(t))
        ax.clear()
        cax.clear()
        pictures.draw_map(ax, pictures.map_rgb(m.occ), res, origin, extent)
        pictures.draw_frontiers(ax, frontier_cells(np.asarray(m.occ)), res, origin)
        for i, rid in enumerate(ids):
            colour = pictures.ROBOT_COLOURS[i % len(pictures.ROBOT_COLOURS)]
            times, poses = traj[rid]
            upto = poses[times <= t + 1e-9]
            if len(upto) == 0:
                continue
            ax.plot(upto[:, 0], upto[:, 1], color=colour, lw=1.0, label=f"{rid} trajectory")
            pictures.draw_robot(ax, upto[-1], radii.get(rid, 0.1), colour, label=f"robot {rid}")
            c = chosen.get(rid) or {}
            for win in ("F", "S", "T"):
                if c.get(win) is not None:
                    pictures.draw_box(ax, c[win], pictures.WINDOW_COLOURS[win], lw=1.0, label=f"{win} window")
            if c.get("target") is not None and c.get("T") is None:
                pictures.draw_box(ax, c["target"], pictures.WINDOW_COLOURS["T"], lw=1.0, label="T window")
        known_free = float(np.count_nonzero(np.asarray(m.occ) == FREE)) * res * res
        ax.set_title(f"t = {float(t):g} s, merged map knows {known_free:.1f} m$^2$ free", fontsize=10)
        pictures.legend(ax)
        shown = coverage[coverage[:, 0] <= t + 1e-9]
        cax.plot(coverage[:, 0], 100 * coverage[:, 1], color="0.8", lw=1)
        if len(shown):
            cax.plot(shown[:, 0], 100 * shown[:, 1], color="black", lw=1.5)
        cax.set_xlim(0, t_end)
        cax.set_ylim(0, 101)
        cax.set_xlabel("simulated time [s]", fontsize=8)
        cax.set_ylabel("explored %", fontsize=8)
        cax.tick_params(labelsize=7)
        fig.canvas.draw()
        yield np.array(np.asarray(fig.canvas.buffer_rgba())[:, :, :3])
    plt.close(fig)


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
