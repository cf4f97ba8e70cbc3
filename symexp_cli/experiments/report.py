"""Reports over episodes and sweeps: the paper's Fig. 2 and the tables behind it (paper section IV-B).

Fig. 2 of the paper compares, per arena and approach, the exploration time (mean with min/max whiskers), the
number of robot-robot collisions and the number of robot-obstacle collisions. ``write_report`` draws that
figure from episode folders (``sim.episode.run_episode``) and sweep folders (``experiments.sweep.run_sweep``), together
with the coverage over time per planner, the synthesis (or planning) time per round, a mean/min/max table of
every scalar metric per (arena, planner) and thumbnails of the episode pictures.

Outputs (all written atomically, ``fileio``)::

    REPORT/summary.csv                one row per episode: name, map, start_set, planner, seed, every scalar
                                      metric, derived totals and the wall times (WALL_TIME_COLUMNS)
    REPORT/stats.csv                  metric, map, planner, n, mean, min, max
    REPORT/fig2_comparison.png        the three panels of Fig. 2
    REPORT/time_breakdown.png         where the time goes: a stacked bar per arena and planner
    REPORT/coverage.png               explored fraction over simulated time, mean and min/max band
    REPORT/synthesis_per_round.png    seconds per round, for planners that report rounds
    REPORT/episodes/<name>.png        episode.png thumbnails
    REPORT/report.md                  references the PNGs above
    REPORT/report.html                self-contained: every image embedded as a base64 data URI

Episodes are found and labelled by ``experiments.results.collect`` (labels, ``map@digest8`` for arenas that share a
name); ``summary.csv`` is ``experiments.results.write_summary_csv``.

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
from pathlib import Path

from ..errors import InputError
from ..fileio import all_or_nothing
from .figures import (
    figure_comparison,
    figure_coverage,
    figure_synthesis,
    figure_time_breakdown,
    require_matplotlib,
    thumbnail,
)
from .results import (
    HEADLINE_METRICS,
    first_seen,
    group_stats,
    groups,
    is_finite_number,
    termination_counts,
    write_summary_csv,
)

ANIMATIONS = ("episode.gif", "episode.mp4")  # ``symexp animate`` outputs the report links when present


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
               "synthesis_per_round.png": figure_synthesis(records),
               "time_breakdown.png": figure_time_breakdown(records)}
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
    maps, planners = first_seen(records, "map"), first_seen(records, "planner")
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
    if figures["time_breakdown.png"] is not None:
        blocks.append(("h2", "Where the time goes"))
        blocks.append(("p", "Per robot, in simulated seconds: driving, turning in place, waiting on another robot's "
                            "reservation, parked with no plan, decision latency and idle (summary.csv: "
                            "time_<class>_s)."))
        blocks.append(("img", "time_breakdown.png", "time breakdown", figures["time_breakdown.png"]))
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
            values = [float(r.metrics[metric]) for r in members if is_finite_number(r.metrics.get(metric))]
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
    for m in first_seen(records, "map"):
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
