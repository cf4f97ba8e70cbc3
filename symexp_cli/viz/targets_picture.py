"""The targets picture of ``symexp targets --png`` (paper section III-A, Fig. 1): submaps, frontier cells and
the targets' T, S and F windows, in each robot's colour (``viz.pictures``)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from . import pictures

# ------------------------------------------------------------------------------------------ drawing
# Robot tints (BGR) for the OpenCV fallback's submaps and poses; the paper's Fig. 1 colours for its windows.
_TINTS = [(200, 120, 40), (40, 160, 220), (150, 60, 170), (60, 170, 60), (40, 60, 200), (160, 160, 40)]
_BROWN, _GREEN, _RED = (30, 70, 140), (40, 170, 40), (40, 40, 220)
SUBMAP_TINT = 0.3        # how much of its robot's colour a submap cell takes
LABEL_SPACING_M = 0.25   # rank labels closer than this to one already drawn are left out (they would overlap)


def _rgb(colour: str) -> np.ndarray:
    return np.array([int(colour[k:k + 2], 16) / 255.0 for k in (1, 3, 5)])


def targets_figure(occ_map, result, poses: dict | None = None, radii: dict | None = None, title: str = "",
                   max_side: int = 1600):
    """``(fig, ax)`` of the targets picture (``render_targets``)."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    res, origin = occ_map.resolution, occ_map.origin
    bounds = pictures.map_bounds(occ_map.shape, res, origin)
    img = pictures.map_rgb(occ_map.occ)
    colours = [pictures.robot_colour(k) for k in range(len(result.ids))]
    for k, colour in enumerate(colours):
        mask = result.owner == k
        img[mask] = (1 - SUBMAP_TINT) * img[mask] + SUBMAP_TINT * _rgb(colour)
    extent = pictures.crop_extent(occ_map.occ, res, origin)
    fig, ax = pictures.figure(extent, max_side_in=min(9.0, max_side / 110), legend_in=3.1)
    pictures.draw_map(ax, img, res, origin, extent)
    frontiers = pictures.draw_frontiers(ax, result.frontier, res, origin)
    labelled: list = []
    others = False
    for k, rid in enumerate(result.ids):
        for t in reversed(result.targets[rid]):
            if t.rank == 1:
                pictures.draw_windows(ax, {w: getattr(t, w) for w in "TSF"}, colours[k], bounds)
                continue
            others = True
            pictures.draw_box(ax, t.T, colours[k], bounds, lw=0.8, alpha=0.8)
            cx, cy = (float(v) for v in t.center[:2])
            if all(max(abs(cx - x), abs(cy - y)) >= LABEL_SPACING_M for x, y in labelled):
                labelled.append((cx, cy))
                ax.annotate(str(t.rank), (cx, cy), ha="center", va="center", fontsize=8, color=colours[k],
                            fontweight="bold", annotation_clip=True)
        if poses is not None and rid in poses:
            pictures.draw_robot(ax, [float(v) for v in poses[rid][:3]], (radii or {}).get(rid, 0.1), colours[k])
    n = sum(len(result.targets[rid]) for rid in result.ids)
    ax.set_title(title or f"{n} safe frontier target(s) for {len(result.ids)} robot(s)", fontsize=10)
    entries = []
    for k, rid in enumerate(result.ids):
        entries.append((Line2D([], [], ls="none", marker="o", ms=8, mfc=colours[k], mec="black"),
                        f"{rid}: robot and its rank-1 windows"))
        entries.append((Patch(facecolor=(1 - SUBMAP_TINT) + SUBMAP_TINT * _rgb(colours[k]), edgecolor="0.4",
                              lw=0.5), f"{rid}'s submap"))
    entries += pictures.window_legend()
    if others:
        entries.append((Line2D([], [], color="black", lw=0.8), "T of a lower rank (its number)"))
    if frontiers:
        entries.append(pictures.frontier_legend())
    entries += pictures.map_legend()
    pictures.legend(ax, entries)
    return fig, ax


def render_targets(occ_map, result, poses: dict | None = None, radii: dict | None = None,
                   max_side: int = 1600, title: str = "") -> np.ndarray:
    """The targets picture of ``result`` (a ``targets.sftd.SFTDResult``), BGR ``uint8``: the map (free white,
    occupied black, unknown grey) with each robot's submap tinted in its colour, frontier cells, each
    robot's rank-1 target with its T (solid), S (dashed) and F (dotted) windows and the T windows of its
    lower-ranked targets (thin, with their rank), all in the robot's colour and clipped to the map, and the
    robots' footprints; the ``title``, axes in metres, a scale bar and a complete legend, cropped to the
    known area plus a margin (``viz.pictures``). Without matplotlib: the plain OpenCV picture
    (``render_targets_cv2``)."""

    if not pictures.have_matplotlib():
        return render_targets_cv2(occ_map, result, poses, radii, max_side)
    fig, _ = targets_figure(occ_map, result, poses, radii, title, max_side)
    return pictures.to_bgr(fig)


def render_targets_cv2(occ_map, result, poses: dict | None = None, radii: dict | None = None,
                       max_side: int = 1600) -> np.ndarray:
    """A BGR ``uint8`` picture ``(rows * s, cols * s, 3)`` of the map (north up) with each robot's submap
    tinted, frontier cells dark, and every target's ``F`` (red), ``S`` (green) and ``T`` (brown) boxes as in
    the paper's Fig. 1 (rank 1 drawn thicker); ``poses`` (id -> pose) and ``radii`` (id -> m) draw the
    robots. Small maps are scaled up by an integer factor ``s`` (at most 8) so boxes stay visible."""

    occ = np.asarray(occ_map.occ)
    rows, cols = occ.shape
    scale = int(max(1, min(8, max_side // max(rows, cols))))
    grey = np.where(occ == 0, 254, np.where(occ == 1, 0, 205)).astype(np.uint8)
    img = np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)
    for k in range(len(result.ids)):
        tint = np.asarray(_TINTS[k % len(_TINTS)], dtype=np.float32)
        mask = result.owner == k
        img[mask] = 0.75 * img[mask] + 0.25 * tint
    img[result.frontier] = 0.4 * img[result.frontier]
    img = np.flipud(img.astype(np.uint8))
    img = np.ascontiguousarray(cv2.resize(img, (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST))
    res = occ_map.resolution
    ox, oy = occ_map.origin

    def px(x, y):
        return int(round((x - ox) / res * scale)), int(round((rows - (y - oy) / res) * scale))

    def rect(box, colour, width):
        cv2.rectangle(img, px(box[0, 0], box[1, 1]), px(box[1, 0], box[0, 1]), colour, width, cv2.LINE_AA)

    for k, rid in enumerate(result.ids):
        for t in reversed(result.targets[rid]):
            width = 2 if t.rank == 1 else 1
            rect(t.F, _RED, width)
            rect(t.S, _GREEN, width)
            rect(t.T, _BROWN, width)
            x, y = px(t.T[0, 0], t.T[1, 1])
            cv2.putText(img, f"{rid}.{t.rank}", (x, max(10, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                        _TINTS[k % len(_TINTS)], 1, cv2.LINE_AA)
        if poses is not None and rid in poses:
            x, y, th = (float(v) for v in poses[rid][:3])
            centre = px(x, y)
            radius = (radii or {}).get(rid, 0.1)
            cv2.circle(img, centre, max(3, int(round(radius / res * scale))), _TINTS[k % len(_TINTS)], -1,
                       cv2.LINE_AA)
            tip = px(x + 0.25 * math.cos(th), y + 0.25 * math.sin(th))
            cv2.line(img, centre, tip, (0, 0, 0), 1, cv2.LINE_AA)
            cv2.putText(img, rid, (centre[0] + 5, centre[1] - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                        cv2.LINE_AA)
    return img


def encode_png(img: np.ndarray) -> bytes:
    """PNG bytes of a BGR image (OpenCV), for ``fileio.write_bytes``."""

    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("OpenCV could not encode the PNG")
    return buf.tobytes()
