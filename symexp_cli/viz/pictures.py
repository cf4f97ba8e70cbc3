"""Map pictures with axes in metres, a scale bar and a legend (matplotlib, the ``plot`` extra).

Shared by ``episode.png`` (``viz.episode_picture.render_episode``), ``targets --png`` (``viz.targets_picture.render_targets``) and
``symexp animate`` (``viz.animation``). Every picture is cropped to the known part of the map (cells that are not
unknown) plus ``MARGIN_M``, drawn north up (y grows upwards) and returned as a BGR ``uint8`` array, so
OpenCV writes it like any other image. Without matplotlib the callers fall back to their plain OpenCV
drawing (no axes); ``have_matplotlib`` says which one runs.

matplotlib writes a cache: when ``MPLCONFIGDIR`` is unset it is pointed at ``~/.cache/symexp/mpl`` (or the
temporary directory when that is not writable) before matplotlib loads.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..maps.occupancy import FREE, OCCUPIED, UNKNOWN

MARGIN_M = 0.3
ROBOT_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2")
WINDOW_COLOURS = {"T": "#8c4a1e", "S": "#2ca02c", "F": "#d62728"}  # the paper's Fig. 1: T brown, S green, F red
FRONTIER_COLOUR = "#ff00ff"


def robot_colour(i: int) -> str:
    """Robot ``i``'s colour (team order), the same in every picture, the animation and the bag's markers."""
    return ROBOT_COLOURS[i % len(ROBOT_COLOURS)]


def _set_mplconfig() -> None:
    if os.environ.get("MPLCONFIGDIR"):
        return
    for base in (Path.home() / ".cache" / "symexp" / "mpl", Path(tempfile.gettempdir()) / "symexp-mpl"):
        try:
            base.mkdir(parents=True, exist_ok=True)
            if os.access(base, os.W_OK):
                os.environ["MPLCONFIGDIR"] = str(base)
                return
        except OSError:
            continue


def have_matplotlib() -> bool:
    _set_mplconfig()
    try:
        # lazy: matplotlib is optional (the plot extra)
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def pyplot():
    """matplotlib's pyplot on the Agg backend (``ImportError`` when the ``plot`` extra is missing)."""
    _set_mplconfig()
    # lazy: matplotlib is optional (the plot extra)
    import matplotlib

    matplotlib.use("Agg", force=True)
    # lazy: matplotlib is optional (the plot extra)
    import matplotlib.pyplot as plt

    return plt


def crop_extent(known_occ, resolution: float, origin, margin: float = MARGIN_M):
    """``(xmin, xmax, ymin, ymax)`` in metres: the box of the known cells plus ``margin``, within the map
    (the whole map when nothing is known)."""
    occ = np.asarray(known_occ)
    rows, cols = occ.shape
    ox, oy = (float(v) for v in origin)
    full = (ox, ox + cols * resolution, oy, oy + rows * resolution)
    r, c = np.nonzero(occ != UNKNOWN)
    if r.size == 0:
        return full
    box = (ox + c.min() * resolution - margin, ox + (c.max() + 1) * resolution + margin,
           oy + r.min() * resolution - margin, oy + (r.max() + 1) * resolution + margin)
    return (max(full[0], box[0]), min(full[1], box[1]), max(full[2], box[2]), min(full[3], box[3]))


def map_rgb(known_occ, truth_occ=None) -> np.ndarray:
    """RGB float image (row 0 = lowest y) of a map: free white, occupied black, unknown grey; with the true
    map, the true obstacles not known yet are drawn light and the known free area light blue."""
    known = np.asarray(known_occ)
    img = np.full(known.shape + (3,), 0.62)
    if truth_occ is None:
        img[known == FREE] = 1.0
        img[known == OCCUPIED] = 0.0
        return img
    truth = np.asarray(truth_occ)
    img[truth == FREE] = 0.88
    img[truth == OCCUPIED] = 0.45
    img[(known == FREE)] = (0.80, 0.90, 1.0)
    img[(known == OCCUPIED)] = 0.0
    return img


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 times a power of ten) of about a fifth of ``span`` metres."""
    target = max(span / 5.0, 1e-6)
    p = 10 ** math.floor(math.log10(target))
    return next(m * p for m in (5, 2, 1) if m * p <= target) if target >= p else p


def draw_map(ax, img_rgb, resolution: float, origin, extent) -> None:
    """The map image in metres on ``ax``, limited to ``extent``, with labelled axes and a scale bar."""
    rows, cols = img_rgb.shape[:2]
    ox, oy = (float(v) for v in origin)
    ax.imshow(img_rgb, origin="lower", interpolation="nearest",
              extent=(ox, ox + cols * resolution, oy, oy + rows * resolution))
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    length = nice_length(extent[1] - extent[0])
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.offsetbox import AnchoredOffsetbox, AuxTransformBox, TextArea, VPacker

    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.patches import Rectangle

    bar = AuxTransformBox(ax.transData)
    bar.add_artist(Rectangle((0, 0), length, (extent[3] - extent[2]) / 120, color="black"))
    label = TextArea(f"{length:g} m")
    box = AnchoredOffsetbox(loc="lower right", child=VPacker(children=[bar, label], align="center", pad=0, sep=2),
                            pad=0.4, borderpad=0.5, frameon=True)
    box.patch.set_alpha(0.8)
    ax.add_artist(box)


def draw_box(ax, box, colour, label=None, lw=1.5, ls="-") -> None:
    """``box`` as ``[[xmin, ymin], [xmax, ymax]]`` or ``[xmin, xmax, ymin, ymax]``."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.patches import Rectangle

    b = np.asarray(box, dtype=float).ravel()
    if b.size != 4:
        return
    if np.asarray(box).shape == (2, 2):
        x0, y0, x1, y1 = b
    else:
        x0, x1, y0, y1 = b
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor=colour, lw=lw, ls=ls, label=label))


def draw_frontiers(ax, frontier_mask, resolution: float, origin, label="frontier") -> None:
    r, c = np.nonzero(np.asarray(frontier_mask))
    if r.size:
        ox, oy = (float(v) for v in origin)
        ax.scatter(ox + (c + 0.5) * resolution, oy + (r + 0.5) * resolution, s=2, c=FRONTIER_COLOUR,
                   marker="s", linewidths=0, label=label)


def draw_robot(ax, pose, radius: float, colour, label=None) -> None:
    """A footprint disc of the robot's radius and a heading tick."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.patches import Circle

    x, y = float(pose[0]), float(pose[1])
    ax.add_patch(Circle((x, y), radius, facecolor=colour, edgecolor="black", lw=0.8, alpha=0.85, label=label))
    if len(pose) > 2:
        th = float(pose[2])
        ax.plot([x, x + 1.6 * radius * math.cos(th)], [y, y + 1.6 * radius * math.sin(th)], color="black", lw=1)


def figure(extent, max_side_in: float = 7.0):
    """A figure whose axes have the aspect of ``extent`` (legend placed outside on the right)."""
    plt = pyplot()
    w, h = max(extent[1] - extent[0], 1e-3), max(extent[3] - extent[2], 1e-3)
    scale = max_side_in / max(w, h)
    width, height = max(3.0, w * scale) + 2.6, max(2.5, h * scale) + 0.9
    fig, ax = plt.subplots(figsize=(width, height), dpi=110)
    # fixed margins in inches (labels left and below, the legend on the right): tight_layout would cost as
    # much as the drawing itself
    fig.subplots_adjust(left=0.75 / width, right=1 - 1.85 / width, bottom=0.6 / height, top=1 - 0.3 / height)
    return fig, ax


def legend(ax) -> None:
    handles, labels = ax.get_legend_handles_labels()
    seen, keep = set(), []
    for h, lab in zip(handles, labels):
        if lab and not lab.startswith("_") and lab not in seen:
            seen.add(lab)
            keep.append((h, lab))
    if keep:
        ax.legend([h for h, _ in keep], [lab for _, lab in keep], loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  fontsize=8, markerscale=2, frameon=False)


def to_bgr(fig) -> np.ndarray:
    """The figure as a BGR ``uint8`` array (closes it)."""
    plt = pyplot()
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    plt.close(fig)
    return np.ascontiguousarray(rgba[:, :, 2::-1])
