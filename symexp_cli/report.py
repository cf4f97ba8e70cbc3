"""Reports over episodes and sweeps: the paper's Fig. 2 and the tables behind it (paper section IV-B).

Fig. 2 of the paper compares, per arena and approach, the exploration time (mean with min/max whiskers), the
number of robot-robot collisions and the number of robot-obstacle collisions. ``write_report`` draws that
figure from episode folders (``simulation.run_episode``) and sweep folders (``sweep.run_sweep``), together
with the coverage over time per planner, the synthesis (or planning) time per round, a mean/min/max table of
every scalar metric per (arena, planner) and thumbnails of the episode pictures.

Outputs (all written atomically, ``fileio``)::

    REPORT/summary.csv                one row per episode: name, map, start_set, planner, seed, every scalar
                                      metric, derived totals and the wall times (WALL_TIME_COLUMNS)
    REPORT/stats.csv                  metric, map, planner, n, mean, min, max
    REPORT/fig2_comparison.png        the three panels of Fig. 2
    REPORT/coverage.png               explored fraction over simulated time, mean and min/max band
    REPORT/synthesis_per_round.png    seconds per round, for planners that report rounds
    REPORT/episodes/<name>.png        episode.png thumbnails
    REPORT/report.md                  references the PNGs above
    REPORT/report.html                self-contained: every image embedded as a base64 data URI

Episodes are found and labelled by ``results.collect`` (labels, ``map@digest8`` for arenas that share a
name); ``summary.csv`` is ``results.write_summary_csv``.

Exploration time is the simulated time of the episode. Planning does not advance simulated time, so, as in
the paper ("we ignore the controller synthesis time"), synthesis wall time is not part of it.

matplotlib (``pip install 'symexp[plot]'``) draws the figures through its Agg renderer.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import math
import os
import sys
import tempfile
from pathlib import Path

from .errors import InputError
from .fileio import all_or_nothing
from .results import IDENTITY_COLUMNS, summary_rows, write_summary_csv

HEADLINE_METRICS = ("exploration_time_s", "explored_fraction", "robot_robot_collisions",
                    "robot_obstacle_collisions", "min_clearance_m", "min_separation_m", "rounds", "T90_s", "T99_s",
                    "path_length_total_m", "overlap_rate")
ANIMATIONS = ("episode.gif", "episode.mp4")  # ``symexp animate`` outputs the report links when present
PLANNER_COLOURS = {"symbolic": "#2ca02c", "frontier": "#1f77b4", "rrt": "#ff7f0e"}
_FALLBACK_COLOURS = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#d62728")
THUMBNAIL_SIDE = 320


# ----------------------------------------------------------------------------------------------- tables
def _numeric(v) -> bool:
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
            values = [float(r[col]) for r in members if _numeric(r.get(col))]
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


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if not math.isfinite(v):
        return str(v)
    if float(v).is_integer():
        return str(int(v))
    if abs(v) >= 100:
        return f"{v:.1f}"
    return f"{v:.4g}"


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
        import matplotlib
    except ImportError:
        raise InputError("the report's plots need matplotlib: pip install 'symexp[plot]'") from None
    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure


def _colours(planners) -> dict:
    out, spare = {}, iter(_FALLBACK_COLOURS * 4)
    for p in planners:
        out[p] = PLANNER_COLOURS.get(p) or next(spare)
    return out


def _ordered(records, attr) -> list:
    out = []
    for r in records:
        v = getattr(r, attr)
        if v not in out:
            out.append(v)
    return out


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    return buf.getvalue()


def figure_comparison(records) -> bytes:
    """Fig. 2: per arena (groups) and planner (bars) the mean exploration time, robot-robot collisions and
    robot-obstacle collisions, with vertical lines from the minimum to the maximum. PNG bytes."""
    import numpy as np

    Figure = require_matplotlib()
    maps, planners = _ordered(records, "map"), _ordered(records, "planner")
    colours = _colours(planners)
    by = groups(records)
    panels = (("exploration_time_s", "(a) exploration time [s]"),
              ("robot_robot_collisions", "(b) robot-robot collisions"),
              ("robot_obstacle_collisions", "(c) robot-obstacle collisions"))
    fig = Figure(figsize=(4.2 * len(panels), 3.6), layout="constrained")
    axes = fig.subplots(1, len(panels))
    width = 0.8 / max(1, len(planners))
    x = np.arange(len(maps))
    for ax, (metric, title) in zip(axes, panels):
        for k, planner in enumerate(planners):
            means, lo, hi, xs = [], [], [], []
            for i, m in enumerate(maps):
                values = [float(r.metrics[metric]) for r in by.get((m, planner), [])
                          if _numeric(r.metrics.get(metric))]
                if not values:
                    continue
                mean = sum(values) / len(values)
                xs.append(x[i] - 0.4 + width * (k + 0.5))
                means.append(mean)
                lo.append(mean - min(values))
                hi.append(max(values) - mean)
            if xs:
                ax.bar(xs, means, width=width * 0.92, color=colours[planner], label=planner)
                ax.errorbar(xs, means, yerr=[lo, hi], fmt="none", ecolor="black", elinewidth=1, capsize=3)
                if "collisions" in metric:  # a zero bar is invisible: print every mean
                    for xv, mv, hv in zip(xs, means, hi):
                        label = f"{mv:.2f}".rstrip("0").rstrip(".")
                        ax.annotate(label, (xv, mv + hv), xytext=(0, 2), textcoords="offset points",
                                    ha="center", va="bottom", fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x)
        ax.set_xticklabels(maps, rotation=15, ha="right", rotation_mode="anchor", fontsize=8)
        if "collisions" in metric:
            ax.set_ylim(0, max(1.0, ax.get_ylim()[1] * 1.1))
            ax.yaxis.get_major_locator().set_params(integer=True)
        else:
            ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Comparison of the approaches per arena (bars: mean; lines: min to max)", fontsize=10)
    return _png(fig)


def _coverage(rec):
    import numpy as np

    cov = rec.metrics.get("coverage_over_time") or []
    pts = [(float(t), float(f)) for t, f in cov if _numeric(t) and _numeric(f)]
    if not pts:
        return None
    arr = np.array(sorted(pts))
    return arr[:, 0], arr[:, 1]


def figure_coverage(records) -> bytes | None:
    """Explored fraction over simulated time, one panel per arena, per planner the mean over its episodes
    with a min/max band (an episode that ended keeps its final coverage). PNG bytes, None without data."""
    import numpy as np

    Figure = require_matplotlib()
    maps, planners = _ordered(records, "map"), _ordered(records, "planner")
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
    return _png(fig)


def _per_round(rec):
    synth = rec.metrics.get("synthesis_s")
    if not isinstance(synth, list) or not synth:
        return None
    return [float(v) for v in synth if _numeric(v)]


def _only_planning(members) -> bool:
    """True when a planner's 'synthesis' times equal its planning times (it reports no synthesis of its own;
    the simulator then records its planning time)."""
    for r in members:
        s, p = r.metrics.get("synthesis_s"), r.metrics.get("planning_s")
        if not isinstance(s, list) or not isinstance(p, list) or len(s) != len(p):
            return False
        if any(abs(float(a) - float(b)) > 1e-9 for a, b in zip(s, p)):
            return False
    return True


def figure_synthesis(records) -> bytes | None:
    """Seconds per round for every planner whose episodes report rounds: every episode's values (dots) and
    the mean per round (line). PNG bytes, None when no planner reports rounds."""
    import numpy as np

    Figure = require_matplotlib()
    planners = [p for p in _ordered(records, "planner")
                if any(_per_round(r) for r in records if r.planner == p)]
    if not planners:
        return None
    colours = _colours(_ordered(records, "planner"))
    fig = Figure(figsize=(4.3 * len(planners), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(planners), squeeze=False)).ravel()
    for ax, planner in zip(axes, planners):
        members = [r for r in records if r.planner == planner]
        series = [s for s in (_per_round(r) for r in members) if s]
        longest = max(len(s) for s in series)
        for s in series:
            ax.plot(np.arange(1, len(s) + 1), s, "o", ms=3, alpha=0.35, color=colours[planner])
        mean = [np.mean([s[k] for s in series if len(s) > k]) for k in range(longest)]
        ax.plot(np.arange(1, longest + 1), mean, "-", color="black", lw=1.2, label="mean")
        positive = [v for s in series for v in s if v > 0]
        if positive and max(positive) / min(positive) > 100:
            ax.set_yscale("log")
        what = "planning" if _only_planning(members) else "synthesis"
        ax.set_title(f"{planner}: {what} time per round", fontsize=10)
        ax.set_xlabel("round", fontsize=8)
        ax.set_ylabel("wall time [s]", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _png(fig)


def thumbnail(png_path: Path, side: int = THUMBNAIL_SIDE) -> bytes | None:
    """A PNG of the episode picture scaled to at most ``side`` pixels; None when it is missing or unreadable."""
    import cv2
    import numpy as np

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


# ------------------------------------------------------------------------------------------ the document
def _md_table(header, rows) -> str:
    def esc(s):
        return str(s).replace("|", "\\|")

    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _html_table(header, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


_CSS = """body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:1200px;
padding:0 1em;color:#222}table{border-collapse:collapse;margin:1em 0;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f3f3f3}
td:first-child,td:nth-child(2){text-align:left}img.fig{max-width:100%}
.gallery{display:flex;flex-wrap:wrap;gap:12px}.gallery figure{margin:0;width:330px}
.gallery figcaption{font-size:12px}code{background:#f3f3f3;padding:0 3px}"""


def write_report(records, out_dir, missing=(), sources=()) -> dict:
    """Write the report of ``records`` (``collect``) into ``out_dir`` (module docstring: the files).

    ``missing`` are listed as not complete; ``sources`` (the paths given) are named in the text. Returns
    ``{"files": [...], "episodes": n}``. Needs matplotlib (``InputError`` naming the fix when missing).
    """
    require_matplotlib()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", out)
    with all_or_nothing() as outputs:  # every file or none (a full disk leaves nothing behind)
        return _write_report(list(records), out, missing, sources, outputs)


def _write_report(records, out: Path, missing, sources, outputs) -> dict:
    written = []

    def save(rel: str, data: bytes):
        outputs.write_bytes(out / rel, data)
        written.append(rel)

    try:
        outputs.mkdir(out / "episodes")
    except OSError as exc:
        raise InputError(f"cannot create the report folder: {exc.strerror or exc}", out) from None
    write_summary_csv(out / "summary.csv", records, outputs)
    written.append("summary.csv")
    stats = group_stats(records)
    outputs.write_text(out / "stats.csv", _stats_csv(stats))
    written.append("stats.csv")
    figures = {"fig2_comparison.png": figure_comparison(records), "coverage.png": figure_coverage(records),
               "synthesis_per_round.png": figure_synthesis(records)}
    for rel, png in figures.items():
        if png is not None:
            save(rel, png)
    thumbs = _save_thumbnails(records, save)
    blocks = (_summary_blocks(records, figures, stats, sources) + _missing_blocks(missing)
              + _gallery_blocks(records, thumbs))
    save("report.md", _render_md(blocks).encode("utf-8"))
    save("report.html", _render_html(blocks).encode("utf-8"))
    return {"files": written, "episodes": len(records)}


def _stats_csv(stats) -> str:
    """``stats.csv``: one row per (metric, map, planner) of ``group_stats``, numbers in full (``repr``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["metric", "map", "planner", "n", "mean", "min", "max"])
    for s in stats:
        w.writerow([s["metric"], s["map"], s["planner"], s["n"], repr(s["mean"]), repr(s["min"]), repr(s["max"])])
    return buf.getvalue()


def _save_thumbnails(records, save) -> dict:
    """Save each episode's thumbnail (and its animation, copied beside it) under ``episodes/``; returns
    ``{id(record): (thumbnail path, png bytes, animation path or None)}`` for the episodes with a picture."""
    thumbs = {}
    used = set()
    for r in records:
        png = thumbnail(r.folder / "episode.png")
        if png is None:
            continue
        stem, k = r.name, 2
        while stem in used:
            stem, k = f"{r.name}-{k}", k + 1
        used.add(stem)
        rel = f"episodes/{stem}.png"
        save(rel, png)
        anim = next((r.folder / a for a in ANIMATIONS if (r.folder / a).is_file()), None)
        anim_rel = None
        if anim is not None:  # copied beside the thumbnail so the report folder is self-contained
            anim_rel = f"episodes/{stem}{anim.suffix}"
            save(anim_rel, anim.read_bytes())
        thumbs[id(r)] = (rel, png, anim_rel)
    return thumbs


# A document is a list of blocks: ("h1"|"h2"|"p", text) | ("img", rel, alt, png) | ("table", header, rows)
# | ("gallery", items); ``_render_md`` and ``_render_html`` write it.
def _summary_blocks(records, figures: dict, stats, sources) -> list:
    """The title, the Fig. 2 comparison with its headline table, coverage, synthesis time per round and the
    table of every metric."""
    maps, planners = _ordered(records, "map"), _ordered(records, "planner")
    blocks = [("h1", "symexp exploration report")]
    source_text = ", ".join(str(s) for s in sources) if sources else "the given folders"
    blocks.append(("p", f"{len(records)} episode(s) ({termination_counts(records)}) on {len(maps)} arena(s) "
                        f"({', '.join(maps)}) with "
                        f"{len(planners)} planner(s) ({', '.join(planners)}), from {source_text}. Exploration "
                        "time is simulated time; planning and synthesis wall time are not part of it, as in "
                        "the paper's comparison (section IV-B)."))
    blocks.append(("h2", "Comparison (the paper's Fig. 2)"))
    blocks.append(("img", "fig2_comparison.png", "Fig. 2 style comparison", figures["fig2_comparison.png"]))
    blocks.append(_headline_table(records))
    blocks.append(("h2", "Coverage over time"))
    if figures["coverage.png"] is not None:
        blocks.append(("img", "coverage.png", "coverage over time", figures["coverage.png"]))
    else:
        blocks.append(("p", "No episode records its coverage over time."))
    blocks.append(("h2", "Synthesis time per round"))
    if figures["synthesis_per_round.png"] is not None:
        blocks.append(("p", "Wall time per round. A planner that reports no synthesis time of its own (the "
                            "baselines) is shown with its planning time, which the simulator records instead."))
        blocks.append(("img", "synthesis_per_round.png", "synthesis time per round",
                       figures["synthesis_per_round.png"]))
    else:
        blocks.append(("p", "No planner reported rounds."))
    blocks.append(("h2", "Every metric per arena and planner: mean, min, max"))
    blocks.append(("p", "Also in stats.csv; one row per episode in summary.csv."))
    blocks.append(("table", ["metric", "arena", "planner", "n", "mean", "min", "max"],
                   [[s["metric"], s["map"], s["planner"], s["n"], _fmt(s["mean"]), _fmt(s["min"]), _fmt(s["max"])]
                    for s in stats]))
    n_partial = sum(1 for r in records if r.partial)
    if n_partial:
        blocks.append(("p", f"{n_partial} of these episode(s) are partial: cut short by a wall-clock budget or a "
                            "signal (termination wall_budget or interrupted); their metrics stop at that moment."))
    return blocks


def _headline_table(records) -> tuple:
    """Per (arena, planner): episodes, partial ones, terminations and mean [min, max] of HEADLINE_METRICS."""
    header = ["arena", "planner", "n", "partial", "terminations"] + [f"{m} mean [min, max]" for m in HEADLINE_METRICS]
    rows = []
    for (m, p), members in groups(records).items():
        terms: dict = {}
        for r in members:
            t = str(r.metrics.get("termination"))
            terms[t] = terms.get(t, 0) + 1
        row = [m, p, len(members), sum(1 for r in members if r.partial),
               ", ".join(f"{k} {v}" for k, v in terms.items())]
        for metric in HEADLINE_METRICS:
            values = [float(r.metrics[metric]) for r in members if _numeric(r.metrics.get(metric))]
            row.append(f"{_fmt(sum(values) / len(values))} [{_fmt(min(values))}, {_fmt(max(values))}]"
                       if values else "")
        rows.append(row)
    return ("table", header, rows)


def _missing_blocks(missing) -> list:
    """The table of episodes without a usable episode.json, when there are any."""
    if not missing:
        return []
    return [("h2", "Episodes not complete"),
            ("p", "Missing: no usable episode.json (failed, not run, killed before it was written, or "
                  "unreadable). They are not part of any figure or table above."),
            ("table", ["episode", "status", "error", "found in"],
             [[x.name, x.status, x.error or "", str(x.sweep)] for x in missing])]


def _gallery_blocks(records, thumbs: dict) -> list:
    """The episode thumbnails with their captions, one gallery per arena."""
    blocks = [("h2", "Episodes")]
    for m in _ordered(records, "map"):
        items = []
        for r in records:
            if r.map != m or id(r) not in thumbs:
                continue
            rel, png, anim_rel = thumbs[id(r)]
            mt = r.metrics
            explored = 100 * float(mt.get("explored_fraction") or 0)
            caption = (f"{r.planner}, start {r.start_set}, seed {r.seed}: "
                       f"{'PARTIAL, ' if r.partial else ''}{mt.get('termination')} at "
                       f"{_fmt(mt.get('exploration_time_s'))} s, explored {_fmt(explored)} %, "
                       f"collisions {mt.get('robot_robot_collisions')} robot-robot / "
                       f"{mt.get('robot_obstacle_collisions')} robot-obstacle")
            items.append((rel, r.name, caption, png, anim_rel))
        if items:
            blocks.append(("h2", f"Episodes on {m}"))
            blocks.append(("gallery", items))
    return blocks


def _render_md(blocks) -> str:
    parts = []
    for b in blocks:
        kind = b[0]
        if kind == "h1":
            parts.append(f"# {b[1]}")
        elif kind == "h2":
            parts.append(f"## {b[1]}")
        elif kind == "p":
            parts.append(b[1])
        elif kind == "img":
            parts.append(f"![{b[2]}]({b[1]})")
        elif kind == "table":
            parts.append(_md_table(b[1], b[2]))
        elif kind == "gallery":
            parts.append("\n\n".join(f"![{name}]({rel})  \n`{name}`: {caption}"
                                     + (f" [animation]({anim})" if anim else "") for rel, name, caption, _, anim in b[1]))
    return "\n\n".join(parts) + "\n"


def _render_html(blocks) -> str:
    title = next((b[1] for b in blocks if b[0] == "h1"), "symexp report")
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
             f"<style>{_CSS}</style></head><body>"]
    for b in blocks:
        kind = b[0]
        if kind == "h1":
            parts.append(f"<h1>{html.escape(b[1])}</h1>")
        elif kind == "h2":
            parts.append(f"<h2>{html.escape(b[1])}</h2>")
        elif kind == "p":
            parts.append(f"<p>{html.escape(b[1])}</p>")
        elif kind == "img":
            parts.append(f"<p><img class=\"fig\" alt=\"{html.escape(b[2])}\" src=\"{_data_uri(b[3])}\"></p>")
        elif kind == "table":
            parts.append(_html_table(b[1], b[2]))
        elif kind == "gallery":
            figs = "".join(f"<figure><img alt=\"{html.escape(name)}\" width=\"320\" src=\"{_data_uri(png)}\">"
                           f"<figcaption><code>{html.escape(name)}</code><br>{html.escape(caption)}"
                           + (f" <a href=\"{html.escape(anim)}\">animation</a>" if anim else "")
                           + "</figcaption></figure>" for _rel, name, caption, png, anim in b[1])
            parts.append(f"<div class=\"gallery\">{figs}</div>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
