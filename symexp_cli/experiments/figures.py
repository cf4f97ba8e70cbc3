"""The report's figures (paper section IV-B): Fig. 2 (exploration time and collisions per arena and planner),
where the time goes (a stacked bar per arena and planner), coverage over time, synthesis time per round, and
episode thumbnails; matplotlib with the Agg backend.

Each ``*_figure`` returns the matplotlib ``Figure`` (a test reads its titles, legends and axis labels);
``figure_*`` returns its PNG bytes. Every episode is a dot over its planner's bar, hollow when the episode was
cut off (``CUT_OFF`` terminations: its exploration time is a lower bound, not a time to explore); the lines
from minimum to maximum are drawn only where a group has two or more episodes."""

from __future__ import annotations

import io
import math
import os
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..sim.time_breakdown import CLASSES
from ..viz.episode_picture import CUT_OFF
from .results import first_seen, groups, is_finite_number, metric_label, reports_synthesis

PLANNER_COLOURS = {"symbolic": "#2ca02c", "frontier": "#1f77b4", "rrt": "#ff7f0e"}
_FALLBACK_COLOURS = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#d62728")
THUMBNAIL_SIDE = 640  # pixels: the legend stays readable; the thumbnail links to the full picture


# ---------------------------------------------------------------------------------------------- figures
def require_matplotlib():
    """``matplotlib.figure.Figure``, drawing with Agg; ``InputError`` (exit 2) when matplotlib is missing.

    Sets ``MPLCONFIGDIR`` to a writable folder first when it is unset (matplotlib needs one for its caches).
    """
    if not os.environ.get("MPLCONFIGDIR"):
        uid = os.getuid() if hasattr(os, "getuid") else "user"
        folder = Path(tempfile.gettempdir()) / f"symexp-mpl-{uid}"
        try:
            folder.mkdir(exist_ok=True)
            if not os.access(folder, os.W_OK):
                raise OSError
        except OSError:
            folder = Path(tempfile.mkdtemp(prefix="symexp-mpl-"))
        os.environ["MPLCONFIGDIR"] = str(folder)
    try:
        # lazy: matplotlib is optional (the plot extra)
        import matplotlib
    except ImportError:
        raise InputError("the report's plots need matplotlib: pip install 'symexp[plot]'") from None
    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.figure import Figure

    return Figure


def _colours(planners) -> dict:
    out, spare = {}, iter(_FALLBACK_COLOURS * 4)
    for p in planners:
        out[p] = PLANNER_COLOURS.get(p) or next(spare)
    return out


def _png(fig) -> bytes | None:
    """The figure as PNG bytes; None for no figure (no data)."""
    if fig is None:
        return None
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    return buf.getvalue()


def comparison_figure(records):
    """Fig. 2 (``Figure``): per arena (groups) and planner (bars) the mean exploration time, robot-robot
    collisions and robot-obstacle collisions, every episode a dot (hollow: cut off), lines from the minimum
    to the maximum where a group has two or more episodes."""

    Figure = require_matplotlib()
    # lazy: matplotlib is optional (the plot extra)
    from matplotlib.lines import Line2D

    maps, planners = first_seen(records, "map"), first_seen(records, "planner")
    colours = _colours(planners)
    by = groups(records)
    panels = (("exploration_time_s", "(a) exploration time"),
              ("robot_robot_collisions", "(b) robot-robot collisions"),
              ("robot_obstacle_collisions", "(c) robot-obstacle collisions"))
    fig = Figure(figsize=(4.4 * len(panels), 4.0), layout="constrained")
    axes = fig.subplots(1, len(panels))
    width = 0.8 / max(1, len(planners))
    x = np.arange(len(maps))
    any_cut = False
    for ax, (metric, title) in zip(axes, panels):
        for k, planner in enumerate(planners):
            for i, m in enumerate(maps):
                members = [r for r in by.get((m, planner), []) if is_finite_number(r.metrics.get(metric))]
                if not members:
                    continue
                values = np.array([float(r.metrics[metric]) for r in members])
                cut = np.array([r.metrics.get("termination") in CUT_OFF for r in members])
                any_cut |= bool(cut.any())
                xv, mean = x[i] - 0.4 + width * (k + 0.5), float(values.mean())
                ax.bar([xv], [mean], width=width * 0.92, color=colours[planner], alpha=0.75,
                       label=planner if i == next(j for j, mm in enumerate(maps) if by.get((mm, planner))) else None)
                if len(values) > 1:
                    ax.errorbar([xv], [mean], yerr=[[mean - values.min()], [values.max() - mean]], fmt="none",
                                ecolor="black", elinewidth=1, capsize=3)
                jitter = np.linspace(-0.25, 0.25, len(values)) * width if len(values) > 1 else np.zeros(1)
                ax.scatter(xv + jitter[~cut], values[~cut], s=12, color="black", zorder=3)
                ax.scatter(xv + jitter[cut], values[cut], s=22, facecolors="white", edgecolors="black", zorder=3)
                if "collisions" in metric:  # a zero bar is invisible: print every mean
                    label = f"{mean:.2f}".rstrip("0").rstrip(".")
                    ax.annotate(label, (xv, max(values.max(), mean)), xytext=(0, 3), textcoords="offset points",
                                ha="center", va="bottom", fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x)
        ax.set_xticklabels(maps, rotation=15, ha="right", rotation_mode="anchor", fontsize=8)
        ax.set_xlabel("arena", fontsize=8)
        if "collisions" in metric:
            if not any(float(r.metrics.get(metric) or 0) for r in records):
                ax.text(0.5, 0.5, "no contact in any episode", transform=ax.transAxes, ha="center", fontsize=9,
                        color="0.3")
            ax.set_ylabel("contacts per episode", fontsize=8)
            ax.set_ylim(0, max(1.0, ax.get_ylim()[1] * 1.15))
            ax.yaxis.get_major_locator().set_params(integer=True)
        else:
            ax.set_ylabel(metric_label(metric), fontsize=8)
            ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    handles.append(Line2D([], [], ls="none", marker="o", ms=4, color="black"))
    labels.append("an episode")
    if any_cut:
        handles.append(Line2D([], [], ls="none", marker="o", ms=5, mfc="white", mec="black"))
        labels.append("cut off (" + "/".join(sorted({str(r.metrics.get("termination")) for r in records
                                                     if r.metrics.get("termination") in CUT_OFF}))
                      + "): a lower bound")
    fig.legend(handles, labels, fontsize=8, loc="outside lower center", ncol=len(labels), frameon=False)
    fig.suptitle("Comparison of the approaches per arena (bars: mean; lines: min to max)", fontsize=10)
    return fig


def figure_comparison(records) -> bytes:
    """``comparison_figure`` as PNG bytes."""
    return _png(comparison_figure(records))


CLASS_COLOURS = {"driving": "#2ca02c", "turning": "#98df8a", "waiting": "#d62728", "no_plan": "#7f7f7f",
                 "decision": "#ff7f0e", "idle": "#c7c7c7"}


def time_breakdown_figure(records):
    """Where the time goes (``Figure``, None when no episode records a breakdown): per arena (groups) and
    planner (bars) the mean over episodes of the per-robot mean seconds driving, turning in place, waiting on a
    reservation, parked with no plan, in decision latency and idle (``sim.time_breakdown``), stacked, so a bar
    is as high as the mean exploration time."""

    by = {}
    for (m, planner), members in groups(records).items():
        rows = [r.metrics["time_breakdown_mean_s"] for r in members
                if isinstance(r.metrics.get("time_breakdown_mean_s"), dict)]
        if rows:
            by[(m, planner)] = {c: sum(float(row.get(c, 0.0)) for row in rows) / len(rows) for c in CLASSES}
    if not by:
        return None
    Figure = require_matplotlib()
    maps = [m for m in first_seen(records, "map") if any(k[0] == m for k in by)]
    planners = [p for p in first_seen(records, "planner") if any(k[1] == p for k in by)]
    fig = Figure(figsize=(max(5.0, 1.6 * len(maps) * len(planners) / 2 + 2.5), 3.8), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(1, len(planners))
    ticks, labels = [], []
    for i, m in enumerate(maps):
        for k, planner in enumerate(planners):
            parts = by.get((m, planner))
            if parts is None:
                continue
            xv = i - 0.4 + width * (k + 0.5)
            bottom = 0.0
            for c in CLASSES:
                ax.bar(xv, parts[c], bottom=bottom, width=width * 0.92, color=CLASS_COLOURS[c],
                       label=c.replace("_", " ") if (i, k) == (0, 0) else None)
                bottom += parts[c]
            ticks.append(xv)
            labels.append(f"{planner}\n{m}")
    ax.set_xticks(ticks)
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_xlabel("planner and arena", fontsize=8)
    ax.set_ylabel("simulated seconds per robot (mean)", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncols=3)
    ax.set_title("Where the time goes (bar height: mean exploration time)", fontsize=10)
    return fig


def figure_time_breakdown(records) -> bytes | None:
    """``time_breakdown_figure`` as PNG bytes (None without data)."""
    return _png(time_breakdown_figure(records))


def _coverage(rec):
    cov = rec.metrics.get("coverage_over_time") or []
    pts = [(float(t), float(f)) for t, f in cov if is_finite_number(t) and is_finite_number(f)]
    if not pts:
        return None
    arr = np.array(sorted(pts))
    return arr[:, 0], arr[:, 1]


def coverage_figure(records):
    """Explored fraction over simulated time (``Figure``, None without data), one panel per arena, per
    planner the mean over its episodes with a min/max band (an episode that ended keeps its final coverage)."""

    Figure = require_matplotlib()
    maps, planners = first_seen(records, "map"), first_seen(records, "planner")
    colours = _colours(planners)
    by = groups(records)
    curves = {key: [c for c in (_coverage(r) for r in members) if c is not None] for key, members in by.items()}
    if not any(curves.values()):
        return None
    ncols = min(3, len(maps))
    nrows = int(math.ceil(len(maps) / ncols))
    fig = Figure(figsize=(4.3 * ncols, 3.2 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, m in zip(axes, maps):
        for planner in planners:
            cs = curves.get((m, planner)) or []
            if not cs:
                continue
            t_end = max(float(t[-1]) for t, _ in cs)
            grid = np.linspace(0.0, t_end, 200) if t_end > 0 else np.array([0.0])
            ys = np.array([np.interp(grid, t, f) for t, f in cs]) * 100.0
            ax.plot(grid, ys.mean(axis=0), color=colours[planner], label=f"{planner} (n={len(cs)})")
            if len(cs) > 1:
                ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), color=colours[planner], alpha=0.2,
                                linewidth=0)
        ax.set_title(m, fontsize=10)
        ax.set_xlabel("simulated time [s]", fontsize=8)
        ax.set_ylabel("explored free area [%]", fontsize=8)
        ax.set_ylim(0, 101)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    for ax in axes[len(maps):]:
        ax.set_visible(False)
    fig.suptitle("Explored free area over time (line: mean; band: min to max)", fontsize=10)
    return fig


def figure_coverage(records) -> bytes | None:
    """``coverage_figure`` as PNG bytes (None without data)."""
    return _png(coverage_figure(records))


def _per_round(rec):
    synth = rec.metrics.get("synthesis_s")
    if not isinstance(synth, list) or not synth:
        return None
    return [float(v) for v in synth if is_finite_number(v)]


def synthesis_figure(records):
    """Synthesis wall time per round (``Figure``, None when no planner reports synthesis): for every planner
    whose episodes report their own synthesis time (``reports_synthesis``; the baselines do not), every
    episode's values (dots) and the mean per round (line)."""

    Figure = require_matplotlib()
    planners = [p for p in first_seen(records, "planner")
                if any(_per_round(r) and reports_synthesis(r) for r in records if r.planner == p)]
    if not planners:
        return None
    colours = _colours(first_seen(records, "planner"))
    fig = Figure(figsize=(4.3 * len(planners), 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(planners), squeeze=False)).ravel()
    for ax, planner in zip(axes, planners):
        members = [r for r in records if r.planner == planner and reports_synthesis(r)]
        series = [s for s in (_per_round(r) for r in members) if s]
        longest = max(len(s) for s in series)
        for s in series:
            ax.plot(np.arange(1, len(s) + 1), s, "o", ms=3, alpha=0.35, color=colours[planner])
        mean = [np.mean([s[k] for s in series if len(s) > k]) for k in range(longest)]
        ax.plot(np.arange(1, longest + 1), mean, "-", color="black", lw=1.2, label=f"mean of {len(series)} episode(s)")
        positive = [v for s in series for v in s if v > 0]
        if positive and max(positive) / min(positive) > 100:
            ax.set_yscale("log")
        ax.set_title(f"{planner}: synthesis time per round", fontsize=10)
        ax.set_xlabel("round (decision for the reservations planner)", fontsize=8)
        ax.set_ylabel("synthesis wall time [s]", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def figure_synthesis(records) -> bytes | None:
    """``synthesis_figure`` as PNG bytes (None when no planner reports synthesis)."""
    return _png(synthesis_figure(records))


def thumbnail(png_path: Path, side: int = THUMBNAIL_SIDE) -> bytes | None:
    """A PNG of the episode picture scaled to at most ``side`` pixels; None when it is missing or unreadable."""

    try:
        data = np.frombuffer(Path(png_path).read_bytes(), dtype=np.uint8)
    except OSError:
        return None
    image = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if image is None:
        return None
    h, w = image.shape[:2]
    scale = min(1.0, side / max(h, w))
    if scale < 1.0:
        image = cv2.resize(image, (max(1, int(w * scale)), max(1, int(h * scale))), interpolation=cv2.INTER_AREA)
    ok, out = cv2.imencode(".png", image)
    return out.tobytes() if ok else None
