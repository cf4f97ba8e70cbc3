"""The episode picture ``episode.png``: the true map, what the team explored, trajectories, targets and
collisions (README, "Pictures and animations")."""

from __future__ import annotations

import cv2
import numpy as np

from ..maps.frontiers import frontier_cells
from ..maps.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap
from . import pictures
from .pictures import crop_extent

# ------------------------------------------------------------------------------------------------ picture
ROBOT_COLOURS_BGR = [(40, 40, 220), (200, 120, 20), (30, 160, 30), (160, 40, 160), (0, 140, 230),
                     (140, 140, 0), (90, 60, 20), (60, 0, 120)]
PERSON_COLOUR_BGR = (75, 86, 140)
COLLISION_KINDS = {"obstacle": "robot_obstacle", "robot": "robot_robot", "person": "robot_person"}
# terminations that cut an episode off before it was done exploring (its times are lower bounds)
CUT_OFF = ("max_time", "wall_budget", "interrupted", "stalled")


def episode_title(episode: dict) -> str:
    """``"arena_rooms: symbolic, complete at 99 s, explored 100.0 %"`` from an ``episode.json`` dict
    (``"max_time (cut off) at 60 s"`` for the ``CUT_OFF`` terminations)."""
    inputs, m = episode.get("inputs") or {}, episode.get("metrics") or {}
    explored = m.get("explored_fraction")
    pct = f", explored {100 * float(explored):.1f} %" if isinstance(explored, (int, float)) else ""
    cut = " (cut off)" if m.get("termination") in CUT_OFF else ""
    return (f"{inputs.get('name', 'map')}: {inputs.get('planner', 'planner')}, {m.get('termination')}{cut} at "
            f"{float(m.get('exploration_time_s') or 0.0):g} s{pct}")


def no_plan_marks(events, trails, ids) -> list:
    """A ``Mark`` where each robot stood when it got no plan (``events.jsonl``'s ``no_plan`` events; ``trails``:
    per robot ``(K, 2)`` positions, one per sampling instant)."""
    out = []
    for ev in events:
        if ev.get("type") == "no_plan" and ev.get("robot") in ids:
            trail = np.asarray(trails[ids.index(ev["robot"])])
            k = min(int(ev.get("step", 0)), len(trail) - 1)
            if k >= 0:
                out.append(pictures.Mark("no_plan", float(trail[k, 0]), float(trail[k, 1])))
    return out


def episode_figure(world: OccupancyMap, merged: OccupancyMap, tracks, targets: dict, marks, title: str,
                   max_side: int = 900, people=()):
    """``(fig, ax)`` of the episode picture (``render_episode``); ``people``: ``pictures.person_tracks``."""
    res, origin = world.resolution, world.origin
    bounds = pictures.map_bounds(world.shape, res, origin)
    extent = pictures.crop_extent(merged.occ, res, origin)
    fig, ax = pictures.figure(extent, max_side_in=max_side / 110)
    pictures.draw_map(ax, pictures.map_rgb(merged.occ, world.occ), res, origin, extent)
    frontiers = pictures.draw_frontiers(ax, frontier_cells(np.asarray(merged.occ)), res, origin)
    pictures.draw_tracks(ax, list(people) + list(tracks))
    boxes = False
    for tr in tracks:
        box = (targets or {}).get(tr.label)
        if box is not None:
            pictures.draw_box(ax, box, tr.colour, bounds, lw=1.5, ls="--")
            boxes = True
    kinds = pictures.draw_marks(ax, marks)
    ax.set_title(title, fontsize=10)
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    entries = pictures.track_legend(tracks, "trajectory, footprint at the end")
    if boxes:
        entries.append((Line2D([], [], color="black", ls="--", lw=1.5), "last target (robot's colour)"))
    if people:
        entries.append(pictures.person_legend())
    entries += pictures.mark_legend(kinds)
    if frontiers:
        entries.append(pictures.frontier_legend())
    entries += pictures.map_legend(truth=True)
    pictures.legend(ax, entries)
    return fig, ax


def render_episode(world: OccupancyMap, merged: OccupancyMap, trails, radii, targets: dict, collisions, ids,
                   max_side: int = 900, title: str = "", marks=(), people=None) -> np.ndarray:
    """The episode picture, BGR ``uint8``: the true map (what the team has not seen in greys), the explored
    free area light blue, the known obstacles black, the merged map's frontier cells, each robot's trajectory
    in its colour from its start (hollow circle) to its footprint at the end, its last target box, events
    where they happened (``collisions`` ``[(xy, "obstacle"|"robot"|"person")]`` and ``marks``, e.g.
    ``no_plan_marks``); ``people`` ``(trails {id: (K, 2)}, radii {id: m})``: each person's path and its disc at
    the end;
    the ``title``, axes in metres, a scale bar and a complete legend, cropped to the known area plus a margin
    (``viz.pictures``). Without matplotlib: the plain OpenCV picture (``render_episode_cv2``)."""

    people_trails, people_radii = people or ({}, {})
    if not pictures.have_matplotlib():
        return render_episode_cv2(world, merged, trails, radii, targets, collisions, ids, max_side, people)
    tracks = [pictures.Track(rid, pictures.robot_colour(i), float(radii[i]), np.asarray(trails[i]))
              for i, rid in enumerate(ids)]
    marks = [pictures.Mark(COLLISION_KINDS[kind], float(xy[0]), float(xy[1])) for xy, kind in collisions] + list(marks)
    fig, _ = episode_figure(world, merged, tracks, targets, marks, title, max_side,
                            pictures.person_tracks(people_trails, people_radii))
    return pictures.to_bgr(fig)


def render_episode_cv2(world: OccupancyMap, merged: OccupancyMap, trails, radii, targets: dict, collisions, ids,
                       max_side: int = 900, people=None) -> np.ndarray:
    """The episode picture without matplotlib, BGR ``uint8`` (top row = highest y), cropped to the known area
    plus a margin: the true map in greys (occupied dark, free light, unknown mid), explored free area tinted
    blue, each robot's trajectory in its colour with a disc at its final pose, the last targets as boxes,
    collisions as red (obstacle), magenta (robot) or orange (person) crosses, people's paths and final discs
    in brown. No axes (the matplotlib picture has them)."""

    rows, cols = world.shape
    scale = max(1, min(12, max_side // max(rows, cols)))
    occ = np.asarray(world.occ)
    known = np.asarray(merged.occ)
    img = np.empty((rows, cols, 3), dtype=np.uint8)
    img[occ == FREE] = (235, 235, 235)
    img[occ == OCCUPIED] = (60, 60, 60)
    img[occ == UNKNOWN] = (150, 150, 150)
    tint = (known == FREE) & (occ == FREE)
    img[tint] = (250, 215, 170)
    img[(known == OCCUPIED) & (occ != FREE)] = (25, 25, 25)
    img = cv2.resize(img[::-1], (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)
    ox, oy = world.origin
    res = world.resolution

    def px(xy):
        x = (xy[..., 0] - ox) / res * scale
        y = (rows - (xy[..., 1] - oy) / res) * scale
        return np.stack([x, y], axis=-1)

    people_trails, people_radii = people or ({}, {})
    for pid, trail in people_trails.items():
        pts = np.round(px(np.asarray(trail, dtype=float).reshape(-1, 2))).astype(np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, PERSON_COLOUR_BGR, 1, cv2.LINE_AA)
        if len(pts):
            radius = max(2, int(round(float(people_radii.get(pid, 0.25)) / res * scale)))
            cv2.circle(img, tuple(int(v) for v in pts[-1]), radius, PERSON_COLOUR_BGR, max(1, scale // 4), cv2.LINE_AA)
    for i, trail in enumerate(trails):
        colour = ROBOT_COLOURS_BGR[i % len(ROBOT_COLOURS_BGR)]
        if len(trail) == 0:
            continue
        pts = np.round(px(trail)).astype(np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, colour, max(1, scale // 4), cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[0]), max(2, scale // 2), colour, -1, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[-1]), max(2, int(round(radii[i] / res * scale))), colour,
                   max(1, scale // 4), cv2.LINE_AA)
        box = targets.get(ids[i]) if targets else None
        if box is not None and len(box) == 4:
            corners = px(np.array([[box[0], box[3]], [box[1], box[2]]]))
            a, b = np.round(corners).astype(int)
            cv2.rectangle(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), colour, max(1, scale // 4))
        label_at = tuple(int(v) for v in pts[-1] + np.array([4, -4]))
        cv2.putText(img, ids[i], label_at, cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
    for xy, kind in collisions:
        c = tuple(int(v) for v in np.round(px(np.asarray(xy))))
        colour = {"obstacle": (0, 0, 255), "person": (14, 127, 255)}.get(kind, (255, 0, 255))
        cv2.drawMarker(img, c, colour, cv2.MARKER_TILTED_CROSS, max(6, scale * 2), 2)

    x0, x1, y0, y1 = crop_extent(merged.occ, res, world.origin)
    c0, c1 = int(round((x0 - ox) / res)) * scale, int(round((x1 - ox) / res)) * scale
    r0, r1 = int(round(rows - (y1 - oy) / res)) * scale, int(round(rows - (y0 - oy) / res)) * scale
    return np.ascontiguousarray(img[max(0, r0):r1, max(0, c0):c1])
