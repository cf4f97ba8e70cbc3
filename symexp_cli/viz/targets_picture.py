"""The targets picture of ``symexp targets --png``: submaps, frontier cells and every target's T, S and F
windows, coloured as in the paper's Fig. 1."""

from __future__ import annotations

import math

import cv2
import numpy as np

from . import pictures

# ------------------------------------------------------------------------------------------ drawing
# Robot tints (BGR) for the submaps and poses; the paper's Fig. 1 colours for the windows.
_TINTS = [(200, 120, 40), (40, 160, 220), (150, 60, 170), (60, 170, 60), (40, 60, 200), (160, 160, 40)]
_BROWN, _GREEN, _RED = (30, 70, 140), (40, 170, 40), (40, 40, 220)


def render_targets(occ_map, result, poses: dict | None = None, radii: dict | None = None,
                   max_side: int = 1600) -> np.ndarray:
    """The targets picture of ``result`` (a ``targets.sftd.SFTDResult``), BGR ``uint8``: the map (free white, occupied black, unknown grey) with each
    robot's submap tinted, frontier cells, every target's ``T`` (brown), ``S`` (green) and ``F`` (red) boxes
    as in the paper's Fig. 1 (rank 1 solid and thicker, the others dashed) and the robots' footprints; axes in
    metres, a scale bar and a legend, cropped to the known area plus a margin (``viz.pictures``). Without
    matplotlib: the plain OpenCV picture (``render_targets_cv2``)."""

    if not pictures.have_matplotlib():
        return render_targets_cv2(occ_map, result, poses, radii, max_side)
    res, origin = occ_map.resolution, occ_map.origin
    img = pictures.map_rgb(occ_map.occ)
    for k in range(len(result.ids)):
        tint = np.asarray(_TINTS[k % len(_TINTS)][::-1], dtype=float) / 255.0
        mask = result.owner == k
        img[mask] = 0.75 * img[mask] + 0.25 * tint
    extent = pictures.crop_extent(occ_map.occ, res, origin)
    fig, ax = pictures.figure(extent, max_side_in=min(9.0, max_side / 110))
    pictures.draw_map(ax, img, res, origin, extent)
    pictures.draw_frontiers(ax, result.frontier, res, origin)
    for k, rid in enumerate(result.ids):
        colour = pictures.ROBOT_COLOURS[k % len(pictures.ROBOT_COLOURS)]
        for t in reversed(result.targets[rid]):
            best = t.rank == 1
            for w in ("F", "S", "T"):
                pictures.draw_box(ax, getattr(t, w), pictures.WINDOW_COLOURS[w], lw=1.8 if best else 0.8,
                                  ls="-" if best else "--", label=f"{w} window")
            ax.annotate(f"{rid}.{t.rank}", (t.T[0, 0], t.T[1, 1]), fontsize=7, color=colour)
        if poses is not None and rid in poses:
            pictures.draw_robot(ax, [float(v) for v in poses[rid][:3]], (radii or {}).get(rid, 0.1), colour,
                                label=f"robot {rid}")
    pictures.legend(ax)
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
