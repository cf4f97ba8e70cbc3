"""Map pictures with a title, axes in metres, a scale bar and a complete legend (matplotlib, the ``plot`` extra).

Shared by ``episode.png`` (``viz.episode_picture``), ``targets --png`` (``viz.targets_picture``) and
``symexp animate`` (``viz.animation``), so one thing looks the same in all of them:

* each robot has one colour (``robot_colour``, team order) for its trajectory, footprint, submap and windows;
* the windows of a target (the paper's Fig. 1) differ by line style: T solid, S dashed, F dotted
  (``WINDOW_STYLES``), in their robot's colour;
* the map classes have fixed colours with legend entries (``map_legend``);
* events are marks where they happened (``MARK_STYLES``: collisions, a robot without a plan);
* a moving agent is a ``Track`` (a robot now; another kind of agent, e.g. people, is another list of tracks
  with its own style, drawn by the same ``draw_tracks``).

Every box is clipped to the map (``clip_box``): nothing is drawn outside it. The legend is built from a fixed
list of entries (``legend``), not from what happens to be drawn, so its order never changes between frames.
Every picture is cropped to the known part of the map (cells that are not unknown) plus ``MARGIN_M``, drawn
north up (y grows upwards); the ``*_figure`` functions return the matplotlib figure (tests read its title,
legend and axis labels) and ``to_bgr`` turns it into a BGR ``uint8`` array, so OpenCV writes it like any
other image. Without matplotlib the callers fall back to their plain OpenCV drawing (no axes);
``have_matplotlib`` says which one runs.

matplotlib writes a cache: when ``MPLCONFIGDIR`` is unset it is pointed at ``~/.cache/symexp/mpl`` (or the
temporary directory when that is not writable) before matplotlib loads.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..maps.occupancy import FREE, OCCUPIED, UNKNOWN

MARGIN_M = 0.3
ROBOT_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2")
WINDOW_COLOURS = {"T": "#8c4a1e", "S": "#2ca02c", "F": "#d62728"}  # the paper's Fig. 1: T brown, S green, F red
WINDOW_STYLES = {"T": ("-", 1.8), "S": ("--", 1.3), "F": (":", 1.5)}  # line style and width per window
WINDOW_NAMES = {"T": "T: target window", "S": "S: safety window", "F": "F: frontier window"}
FRONTIER_COLOUR = "#ff00ff"
# map classes: (RGB, legend label); with the true map beside the known one ("truth" pictures) or alone
MAP_CLASSES = {"free": ((1.0, 1.0, 1.0), "free"), "occupied": ((0.0, 0.0, 0.0), "occupied"),
               "unknown": ((0.62, 0.62, 0.62), "unknown")}
TRUTH_CLASSES = {"explored": ((0.80, 0.90, 1.0), "explored free area"),
                 "known_obstacle": ((0.0, 0.0, 0.0), "known obstacle"),
                 "free_unseen": ((0.88, 0.88, 0.88), "free, not seen yet"),
                 "obstacle_unseen": ((0.45, 0.45, 0.45), "obstacle, not seen yet"),
                 "outside": ((0.62, 0.62, 0.62), "unknown in the true map")}
# event marks: kind -> (marker, colour, size, legend label)
MARK_STYLES = {"robot_obstacle": ("X", "#d62728", 9, "collision with an obstacle"),
               "robot_robot": ("X", "#ff00ff", 9, "collision between robots"),
               "robot_person": ("X", "#ff7f0e", 9, "contact with a person"),
               "no_plan": ("s", "#000000", 7, "no plan (robot waited)")}


@dataclass
class Track:
    """A moving agent to draw: its label (``R1``), colour, footprint radius (m) and poses ``(K, 2|3)`` so far
    (x, y[, theta]); ``start`` draws its first pose as a hollow circle."""

    label: str
    colour: str
    radius: float
    poses: np.ndarray
    start: bool = True


@dataclass
class Mark:
    """An event where it happened: ``kind`` of ``MARK_STYLES`` at ``(x, y)``."""

    kind: str
    x: float
    y: float


PERSON_COLOUR = "#8c564b"


def person_tracks(trails: dict, radii: dict) -> list:
    """One ``Track`` per person: ``trails`` ``{id: (K, 2)}`` positions so far, ``radii`` ``{id: m}``; drawn
    in ``PERSON_COLOUR`` with its disc at the last position and no start circle."""
    return [Track(pid, PERSON_COLOUR, float(radii.get(pid, 0.25)), np.asarray(xy, dtype=float).reshape(-1, 2),
                  start=False) for pid, xy in trails.items()]


def person_legend() -> tuple:
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    return (Line2D([], [], color=PERSON_COLOUR, lw=1.5, marker="o", ms=7, mfc=PERSON_COLOUR, mec="black"),
            "people: path and disc")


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
    """RGB float image (row 0 = lowest y) of a map in the ``MAP_CLASSES`` colours; with the true map, in the
    ``TRUTH_CLASSES`` colours (what the team explored light blue, what it has not seen in greys)."""
    known = np.asarray(known_occ)
    if truth_occ is None:
        img = np.empty(known.shape + (3,))
        img[:] = MAP_CLASSES["unknown"][0]
        img[known == FREE] = MAP_CLASSES["free"][0]
        img[known == OCCUPIED] = MAP_CLASSES["occupied"][0]
        return img
    truth = np.asarray(truth_occ)
    img = np.empty(known.shape + (3,))
    img[:] = TRUTH_CLASSES["outside"][0]
    img[truth == FREE] = TRUTH_CLASSES["free_unseen"][0]
    img[truth == OCCUPIED] = TRUTH_CLASSES["obstacle_unseen"][0]
    img[known == FREE] = TRUTH_CLASSES["explored"][0]
    img[known == OCCUPIED] = TRUTH_CLASSES["known_obstacle"][0]
    return img


def map_legend(truth: bool = False, present=None) -> list:
    """Legend entries ``(handle, label)`` of the map colours of ``map_rgb`` (with or without the true map);
    ``present``: the class names to list (default all)."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.patches import Patch

    classes = TRUTH_CLASSES if truth else MAP_CLASSES
    return [(Patch(facecolor=rgb, edgecolor="0.4", lw=0.5), label) for name, (rgb, label) in classes.items()
            if present is None or name in present]


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 times a power of ten) of about a fifth of ``span`` metres."""
    target = max(span / 5.0, 1e-6)
    p = 10 ** math.floor(math.log10(target))
    return next(m * p for m in (5, 2, 1) if m * p <= target) if target >= p else p


def map_bounds(shape, resolution: float, origin) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` of the whole grid."""
    rows, cols = shape[:2]
    ox, oy = (float(v) for v in origin)
    return (ox, ox + cols * resolution, oy, oy + rows * resolution)


def draw_map(ax, img_rgb, resolution: float, origin, extent) -> None:
    """The map image in metres on ``ax``, limited to ``extent``, with axes labelled in metres and a scale bar
    outside the map (below the legend, so it covers nothing)."""
    ax.imshow(img_rgb, origin="lower", interpolation="nearest", extent=map_bounds(img_rgb.shape, resolution, origin))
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
    label = TextArea(f"scale: {length:g} m")
    box = AnchoredOffsetbox(loc="lower left", child=VPacker(children=[bar, label], align="center", pad=0, sep=2),
                            pad=0.2, borderpad=0.0, frameon=False, bbox_to_anchor=(1.02, 0.0),
                            bbox_transform=ax.transAxes)
    box.set_gid("scale bar")
    ax.add_artist(box)


def as_box(box) -> tuple[float, float, float, float] | None:
    """``(xmin, xmax, ymin, ymax)`` of ``[[xmin, ymin], [xmax, ymax]]`` or ``[xmin, xmax, ymin, ymax]``."""
    if box is None:
        return None
    b = np.asarray(box, dtype=float)
    if b.size != 4:
        return None
    if b.shape == (2, 2):
        return (b[0, 0], b[1, 0], b[0, 1], b[1, 1])
    return tuple(float(v) for v in b.ravel())


def clip_box(box, bounds) -> tuple[float, float, float, float] | None:
    """``box`` (``as_box`` forms) cut to ``bounds`` (xmin, xmax, ymin, ymax); None when nothing is left."""
    b = as_box(box)
    if b is None:
        return None
    x0, x1 = max(b[0], bounds[0]), min(b[1], bounds[1])
    y0, y1 = max(b[2], bounds[2]), min(b[3], bounds[3])
    return (x0, x1, y0, y1) if x1 > x0 and y1 > y0 else None


def draw_box(ax, box, colour, bounds, lw=1.5, ls="-", alpha=1.0) -> None:
    """``box`` clipped to ``bounds`` (the map), as an outline."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.patches import Rectangle

    b = clip_box(box, bounds)
    if b is not None:
        x0, x1, y0, y1 = b
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor=colour, lw=lw, ls=ls,
                               alpha=alpha))


def draw_windows(ax, windows: dict, colour, bounds, scale: float = 1.0) -> None:
    """A target's windows ``{"T"|"S"|"F": box}`` in ``colour``, one line style each (``WINDOW_STYLES``)."""
    for kind in ("F", "S", "T"):
        if windows.get(kind) is not None:
            ls, lw = WINDOW_STYLES[kind]
            draw_box(ax, windows[kind], colour, bounds, lw=lw * scale, ls=ls)


def window_legend(kinds="TSF") -> list:
    """Legend entries of the window line styles (in black: the colour is the robot's)."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    return [(Line2D([], [], color="black", ls=WINDOW_STYLES[k][0], lw=WINDOW_STYLES[k][1]), WINDOW_NAMES[k])
            for k in kinds]


def draw_frontiers(ax, frontier_mask, resolution: float, origin) -> bool:
    """The frontier cells as small squares; True when there were any."""
    r, c = np.nonzero(np.asarray(frontier_mask))
    if r.size:
        ox, oy = (float(v) for v in origin)
        ax.scatter(ox + (c + 0.5) * resolution, oy + (r + 0.5) * resolution, s=2, c=FRONTIER_COLOUR,
                   marker="s", linewidths=0)
    return bool(r.size)


def frontier_legend() -> tuple:
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    return (Line2D([], [], ls="none", marker="s", ms=4, mfc=FRONTIER_COLOUR, mec="none"), "frontier cells")


def draw_robot(ax, pose, radius: float, colour) -> None:
    """A footprint disc of the robot's radius and a heading tick."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.patches import Circle

    x, y = float(pose[0]), float(pose[1])
    ax.add_patch(Circle((x, y), radius, facecolor=colour, edgecolor="black", lw=0.8, alpha=0.85))
    if len(pose) > 2:
        th = float(pose[2])
        ax.plot([x, x + 1.6 * radius * math.cos(th)], [y, y + 1.6 * radius * math.sin(th)], color="black", lw=1)


def draw_tracks(ax, tracks) -> None:
    """Each ``Track``: its path so far, its start (hollow circle) and its footprint at its last pose."""
    for tr in tracks:
        poses = np.asarray(tr.poses, dtype=float)
        if len(poses) == 0:
            continue
        ax.plot(poses[:, 0], poses[:, 1], color=tr.colour, lw=1.2)
        if tr.start:
            ax.plot(poses[0, 0], poses[0, 1], "o", mfc="none", mec=tr.colour, ms=7, mew=1.5)
        draw_robot(ax, poses[-1], tr.radius, tr.colour)


def track_legend(tracks, what: str = "trajectory and footprint") -> list:
    """One legend entry per track (its colour: path and footprint), and one for the start circle."""
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    out = [(Line2D([], [], color=tr.colour, lw=1.5, marker="o", ms=7, mfc=tr.colour, mec="black"),
            f"{tr.label}: {what}") for tr in tracks]
    if any(tr.start for tr in tracks):
        out.append((Line2D([], [], ls="none", marker="o", ms=7, mfc="none", mec="black"), "start"))
    return out


def draw_marks(ax, marks) -> set:
    """Each ``Mark`` in its ``MARK_STYLES`` style; returns the kinds drawn."""
    kinds = set()
    for m in marks:
        marker, colour, size, _ = MARK_STYLES[m.kind]
        hollow = marker == "s"
        ax.plot(m.x, m.y, marker, color=colour, ms=size, mew=1.5 if hollow else 1.0,
                mfc="none" if hollow else colour, mec=colour if hollow else "white", zorder=5)
        kinds.add(m.kind)
    return kinds


def mark_legend(kinds) -> list:
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    out = []
    for kind, (marker, colour, size, label) in MARK_STYLES.items():
        if kind in kinds:
            hollow = marker == "s"
            out.append((Line2D([], [], ls="none", marker=marker, ms=size, color=colour,
                               mfc="none" if hollow else colour, mec=colour if hollow else "white"), label))
    return out


def figure(extent, max_side_in: float = 7.0, legend_in: float = 2.9, title_in: float = 0.5):
    """A figure whose axes have the aspect of ``extent``, with room for a title above and the legend and
    the scale bar on the right."""
    plt = pyplot()
    w, h = max(extent[1] - extent[0], 1e-3), max(extent[3] - extent[2], 1e-3)
    scale = max_side_in / max(w, h)
    width, height = max(3.0, w * scale) + 0.8 + legend_in, max(2.5, h * scale) + 0.6 + title_in
    fig, ax = plt.subplots(figsize=(width, height), dpi=110)
    # fixed margins in inches (labels left and below, the legend on the right): tight_layout would cost as
    # much as the drawing itself
    fig.subplots_adjust(left=0.75 / width, right=1 - (legend_in + 0.05) / width, bottom=0.6 / height,
                        top=1 - title_in / height)
    return fig, ax


def legend(ax, entries) -> None:
    """The legend of ``entries`` ``[(handle, label)]`` in that order, outside the map on the right."""
    if entries:
        ax.legend([h for h, _ in entries], [lab for _, lab in entries], loc="upper left", bbox_to_anchor=(1.02, 1.0),
                  fontsize=8, frameon=False, handlelength=2.2, borderaxespad=0.0)


def to_bgr(fig) -> np.ndarray:
    """The figure as a BGR ``uint8`` array (closes it)."""
    plt = pyplot()
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    plt.close(fig)
    return np.ascontiguousarray(rgba[:, :, 2::-1])
