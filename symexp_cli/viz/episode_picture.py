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


def render_episode(world: OccupancyMap, merged: OccupancyMap, trails, radii, targets: dict, collisions, ids,
                   max_side: int = 900) -> np.ndarray:
    """The episode picture, BGR ``uint8``: the true map (obstacles not yet seen light grey), the explored free
    area light blue, what the team knows as occupied black, the merged map's frontier cells, each robot's
    trajectory in its colour from its start (circle) to its footprint at the end, its last target box,
    collisions as crosses; axes in metres, a scale bar and a legend, cropped to the known area plus a
    margin (``viz.pictures``). Without matplotlib: the plain OpenCV picture (``render_episode_cv2``)."""

    if not pictures.have_matplotlib():
        return render_episode_cv2(world, merged, trails, radii, targets, collisions, ids, max_side)

    res, origin = world.resolution, world.origin
    extent = pictures.crop_extent(merged.occ, res, origin)
    fig, ax = pictures.figure(extent, max_side_in=max_side / 110)
    pictures.draw_map(ax, pictures.map_rgb(merged.occ, world.occ), res, origin, extent)
    pictures.draw_frontiers(ax, frontier_cells(np.asarray(merged.occ)), res, origin)
    for i, trail in enumerate(trails):
        colour = pictures.ROBOT_COLOURS[i % len(pictures.ROBOT_COLOURS)]
        trail = np.asarray(trail)
        if len(trail) == 0:
            continue
        ax.plot(trail[:, 0], trail[:, 1], color=colour, lw=1.2, label=f"{ids[i]} trajectory")
        ax.plot(trail[0, 0], trail[0, 1], "o", mfc="none", mec=colour, ms=6, label="_start")
        pictures.draw_robot(ax, trail[-1], float(radii[i]), colour, label=f"{ids[i]} at the end")
        box = targets.get(ids[i]) if targets else None
        if box is not None and len(box) == 4:
            pictures.draw_box(ax, box, colour, label=f"{ids[i]} last target", ls="--")
    for xy, kind in collisions:
        ax.plot(xy[0], xy[1], "x", color="red" if kind == "obstacle" else "magenta", ms=8, mew=2,
                label=f"collision ({kind})")
    pictures.legend(ax)
    return pictures.to_bgr(fig)


def render_episode_cv2(world: OccupancyMap, merged: OccupancyMap, trails, radii, targets: dict, collisions, ids,
                       max_side: int = 900) -> np.ndarray:
    """The episode picture without matplotlib, BGR ``uint8`` (top row = highest y), cropped to the known area
    plus a margin: the true map in greys (occupied dark, free light, unknown mid), explored free area tinted
    blue, each robot's trajectory in its colour with a disc at its final pose, the last targets as boxes,
    collisions as red (obstacle) or magenta (robot) crosses. No axes (the matplotlib picture has them)."""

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
        colour = (0, 0, 255) if kind == "obstacle" else (255, 0, 255)
        cv2.drawMarker(img, c, colour, cv2.MARKER_TILTED_CROSS, max(6, scale * 2), 2)

    x0, x1, y0, y1 = crop_extent(merged.occ, res, world.origin)
    c0, c1 = int(round((x0 - ox) / res)) * scale, int(round((x1 - ox) / res)) * scale
    r0, r1 = int(round(rows - (y1 - oy) / res)) * scale, int(round(rows - (y0 - oy) / res)) * scale
    return np.ascontiguousarray(img[max(0, r0):r1, max(0, c0):c1])
