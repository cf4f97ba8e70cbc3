"""Reports over episodes and sweeps: the paper's Fig. 2 and the tables behind it (paper section IV-B).

Fig. 2 of the paper compares, per arena and approach, the exploration time (mean with min/max whiskers), the
number of robot-robot collisions and the number of robot-obstacle collisions. ``write_report`` draws that
figure from episode folders (``sim.episode.run_episode``) and sweep folders (``experiments.sweep.run_sweep``),
together with the coverage over time per planner, the synthesis time per round of the planners that
synthesize, two headline tables (exploration, safety), a mean/min/max table of every scalar metric per
(arena, planner) and thumbnails of the episode pictures linked to the full ones.

Outputs (all written atomically, ``fileio``)::

    REPORT/summary.csv                one row per episode: name, map, start_set, planner, seed, every scalar
                                      metric, derived totals and the wall times (WALL_TIME_COLUMNS)
    REPORT/stats.csv                  metric, map, planner, n, mean, min, max (metric keys as in summary.csv)
    REPORT/fig2_comparison.png        the three panels of Fig. 2
    REPORT/time_breakdown.png         where the time goes: a stacked bar per arena and planner
    REPORT/coverage.png               explored fraction over simulated time, mean and min/max band
    REPORT/synthesis_per_round.png    seconds per round, for planners that report synthesis
    REPORT/episodes/<name>.png        each episode's episode.png, full size
    REPORT/episodes/<name>.thumb.png  its thumbnail (THUMBNAIL_SIDE pixels), linked to the full picture
    REPORT/episodes/<name>.gif|.mp4   its animation, when the episode folder has one
    REPORT/report.md                  references the PNGs above
    REPORT/report.html                every figure and thumbnail embedded (base64); links to the full
                                      pictures and animations beside it; wide tables scroll in their box
    REPORT/report.json                MANIFEST_FORMAT: the files above that this report wrote

A report written again into its folder (``overwrite``) writes exactly its files and removes the ones its
previous ``report.json`` lists that it no longer writes (a thumbnail of an episode no longer reported); it
never removes a file it did not write.

In the tables every metric has one name, episode.json's key, shown with its unit (``results.METRIC_LABELS``:
fractions in %). Episodes are found and labelled by ``experiments.results.collect`` (labels,
``map@digest8`` for arenas that share a name); ``summary.csv`` is ``experiments.results.write_summary_csv``.

Exploration time is the simulated time of the episode. Planning does not advance simulated time, so, as in
the paper ("we ignore the controller synthesis time"), synthesis wall time is not part of it.

matplotlib (``pip install 'symexp[plot]'``) draws the figures through its Agg renderer.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from pathlib import Path

from ..errors import InputError
from ..fileio import all_or_nothing
from ..viz.episode_picture import CUT_OFF
from .figures import (
    figure_comparison,
    figure_coverage,
    figure_synthesis,
    figure_time_breakdown,
    require_matplotlib,
    thumbnail,
)
from .results import (
    HEADLINE_TABLES,
    first_seen,
    group_stats,
    groups,
    is_finite_number,
    metric_label,
    metric_scale,
    termination_counts,
    write_summary_csv,
)

ANIMATIONS = ("episode.gif", "episode.mp4")  # ``symexp animate`` outputs the report links when present
MANIFEST, MANIFEST_FORMAT = "report.json", "symexp-report/1"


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


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


_CSS = """body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:1200px;
padding:0 1em;color:#222}.scroll{overflow-x:auto;max-width:100%;margin:1em 0}
table{border-collapse:collapse;font-size:13px}th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}td{white-space:nowrap}
th{background:#f3f3f3;vertical-align:bottom}td:first-child,td:nth-child(2){text-align:left}img.fig{max-width:100%}
.gallery{display:grid;grid-template-columns:repeat(auto-fill,minmax(520px,1fr));gap:16px}
.gallery figure{margin:0}.gallery img{width:100%;height:auto;border:1px solid #ddd}
.gallery figcaption{font-size:12px}code{background:#f3f3f3;padding:0 3px}"""


# ------------------------------------------------------------------------------------------ the document
# A document is a list of blocks: ("h1"|"h2"|"h3"|"p", text) | ("img", rel, alt, png) | ("table", header, rows)
# | ("gallery", items); every output format is one table of renderers, one per kind (``RENDERERS``).
def _md_table(b) -> str:
    def esc(s):
        return str(s).replace("|", "\\|")

    header, rows = b[1], b[2]
    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _md_gallery(b) -> str:
    return "\n\n".join(f"[![{name}]({thumb})]({full})  \n`{name}`: {caption}"
                       + (f" [animation]({anim})" if anim else "")
                       for thumb, full, name, caption, _, anim in b[1])


def _html_table(b) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in b[1])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in b[2])
    return f"<div class=\"scroll\"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"


def _html_gallery(b) -> str:
    figs = "".join(f"<figure><a href=\"{html.escape(full)}\"><img alt=\"{html.escape(name)}\" "
                   f"src=\"{_data_uri(png)}\"></a><figcaption><code>{html.escape(name)}</code><br>"
                   f"{html.escape(caption)} <a href=\"{html.escape(full)}\">full picture</a>"
                   + (f" <a href=\"{html.escape(anim)}\">animation</a>" if anim else "")
                   + "</figcaption></figure>" for _thumb, full, name, caption, png, anim in b[1])
    return f"<div class=\"gallery\">{figs}</div>"


RENDERERS = {
    "md": {"h1": lambda b: f"# {b[1]}", "h2": lambda b: f"## {b[1]}", "h3": lambda b: f"### {b[1]}",
           "p": lambda b: b[1], "img": lambda b: f"![{b[2]}]({b[1]})", "table": _md_table,
           "gallery": _md_gallery},
    "html": {"h1": lambda b: f"<h1>{html.escape(b[1])}</h1>", "h2": lambda b: f"<h2>{html.escape(b[1])}</h2>",
             "h3": lambda b: f"<h3>{html.escape(b[1])}</h3>", "p": lambda b: f"<p>{html.escape(b[1])}</p>",
             "img": lambda b: f"<p><img class=\"fig\" alt=\"{html.escape(b[2])}\" src=\"{_data_uri(b[3])}\"></p>",
             "table": _html_table, "gallery": _html_gallery},
}


def render(blocks, fmt: str) -> str:
    """The document ``blocks`` as ``md`` or ``html`` text."""
    parts = [RENDERERS[fmt][b[0]](b) for b in blocks]
    if fmt == "md":
        return "\n\n".join(parts) + "\n"
    title = next((b[1] for b in blocks if b[0] == "h1"), "symexp report")
    return "\n".join([f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                      f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>", *parts,
                      "</body></html>\n"])


# -------------------------------------------------------------------------------------------- the report
def write_report(records, out_dir, missing=(), sources=(), overwrite: bool = False) -> dict:
    """Write the report of ``records`` (``collect``) into ``out_dir`` (module docstring: the files).

    ``missing`` are listed as not complete; ``sources`` (the paths given) are named in the text. A folder
    that holds files is refused (``InputError``) unless ``overwrite``, which removes the previous report's
    stale files. Returns ``{"files": [...], "removed": [...], "episodes": n}``. Needs matplotlib
    (``InputError`` naming the fix when missing).
    """
    require_matplotlib()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", out)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise InputError("the report folder holds files already (give --overwrite to replace its report)", out)
    previous = _previous_files(out)
    with all_or_nothing() as outputs:  # every file or none (a full disk leaves nothing behind)
        written = _write_report(list(records), out, missing, sources, outputs)
    removed = []
    for rel in sorted(previous - set(written)):
        path = out / rel
        if path.is_file():
            path.unlink()
            removed.append(rel)
    return {"files": written, "removed": removed, "episodes": len(records)}


def _previous_files(out: Path) -> set:
    """The files the report already in ``out`` wrote (its ``report.json``), relative paths inside ``out``."""
    path = out / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        return set()
    files = set()
    for rel in data.get("files") or []:
        p = Path(str(rel))
        if not p.is_absolute() and ".." not in p.parts:
            files.add(p.as_posix())
    return files


def _write_report(records, out: Path, missing, sources, outputs) -> list:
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
    thumbs = _save_pictures(records, save)
    blocks = (_summary_blocks(records, figures, stats, sources) + _missing_blocks(missing)
              + _gallery_blocks(records, thumbs))
    save("report.md", render(blocks, "md").encode("utf-8"))
    save("report.html", render(blocks, "html").encode("utf-8"))
    written.append(MANIFEST)
    outputs.write_json(out / MANIFEST, {"format": MANIFEST_FORMAT, "files": sorted(written)})
    return written


def _stats_csv(stats) -> str:
    """``stats.csv``: one row per (metric, map, planner) of ``group_stats``, numbers in full (``repr``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["metric", "map", "planner", "n", "mean", "min", "max"])
    for s in stats:
        w.writerow([s["metric"], s["map"], s["planner"], s["n"], repr(s["mean"]), repr(s["min"]), repr(s["max"])])
    return buf.getvalue()


def _save_pictures(records, save) -> dict:
    """Save each episode's picture, its thumbnail and its animation under ``episodes/``; returns
    ``{id(record): (thumbnail path, full picture path, thumbnail png, animation path or None)}``."""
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
        full, rel = f"episodes/{stem}.png", f"episodes/{stem}.thumb.png"
        save(full, (r.folder / "episode.png").read_bytes())
        save(rel, png)
        anim = next((r.folder / a for a in ANIMATIONS if (r.folder / a).is_file()), None)
        anim_rel = None
        if anim is not None:  # copied beside the thumbnail so the report folder is self-contained
            anim_rel = f"episodes/{stem}{anim.suffix}"
            save(anim_rel, anim.read_bytes())
        thumbs[id(r)] = (rel, full, png, anim_rel)
    return thumbs


def _summary_blocks(records, figures: dict, stats, sources) -> list:
    """The title, the Fig. 2 comparison with its headline tables, coverage, synthesis time per round and the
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
    for title, metrics in HEADLINE_TABLES.items():
        blocks.append(("h3", f"{title}: mean [min, max] per arena and planner"))
        blocks.append(_headline_table(records, metrics, terminations=title == "Exploration"))
    if any(r.metrics.get("termination") in CUT_OFF for r in records):
        blocks.append(("p", "An exploration time marked * includes episodes cut off before they were done "
                            "exploring (" + ", ".join(t for t in CUT_OFF if any(r.metrics.get("termination") == t
                                                                                for r in records))
                            + "): it is a lower bound."))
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
        blocks.append(("p", "Wall time per round of the planners that synthesize controllers; the baselines "
                            "synthesize none and are not shown (their planning time is in the tables)."))
        blocks.append(("img", "synthesis_per_round.png", "synthesis time per round",
                       figures["synthesis_per_round.png"]))
    else:
        blocks.append(("p", "No planner reported synthesis times."))
    blocks.append(("h2", "Every metric per arena and planner: mean, min, max"))
    blocks.append(("p", "Also in stats.csv (metric keys as in summary.csv, fractions as fractions); one row per "
                        "episode in summary.csv."))
    blocks.append(("table", ["metric", "arena", "planner", "n", "mean", "min", "max"],
                   [[metric_label(s["metric"]), s["map"], s["planner"], s["n"],
                     *(_fmt(s[k] * metric_scale(s["metric"])) for k in ("mean", "min", "max"))] for s in stats]))
    n_partial = sum(1 for r in records if r.partial)
    if n_partial:
        blocks.append(("p", f"{n_partial} of these episode(s) are partial: cut short by a wall-clock budget or a "
                            "signal (termination wall_budget or interrupted); their metrics stop at that moment."))
    return blocks


def _headline_table(records, metrics, terminations: bool) -> tuple:
    """Per (arena, planner): episodes (and partial ones, terminations) and mean [min, max] of ``metrics``,
    with ``*`` where a cut-off episode is among them."""
    header = ["arena", "planner", "episodes"] + (["partial", "terminations"] if terminations else [])
    header += [metric_label(m) for m in metrics]
    rows = []
    for (m, p), members in groups(records).items():
        row = [m, p, len(members)]
        if terminations:
            terms: dict = {}
            for r in members:
                t = str(r.metrics.get("termination"))
                terms[t] = terms.get(t, 0) + 1
            row += [sum(1 for r in members if r.partial), ", ".join(f"{k} {v}" for k, v in terms.items())]
        cut = any(r.metrics.get("termination") in CUT_OFF for r in members)
        for metric in metrics:
            scale = metric_scale(metric)
            values = [scale * float(r.metrics[metric]) for r in members if is_finite_number(r.metrics.get(metric))]
            star = "*" if cut and metric == "exploration_time_s" else ""
            if not values:
                row.append("")
            elif len(values) == 1:
                row.append(_fmt(values[0]) + star)
            else:
                row.append(f"{_fmt(sum(values) / len(values))}{star} [{_fmt(min(values))}, {_fmt(max(values))}]")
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
    """The episode thumbnails with their captions, one gallery per arena (nothing without pictures)."""
    blocks = []
    for m in first_seen(records, "map"):
        items = []
        for r in records:
            if r.map != m or id(r) not in thumbs:
                continue
            rel, full, png, anim_rel = thumbs[id(r)]
            mt = r.metrics
            explored = 100 * float(mt.get("explored_fraction") or 0)
            cut = " (cut off)" if mt.get("termination") in CUT_OFF else ""
            caption = (f"{r.planner}, start {r.start_set}, seed {r.seed}: "
                       f"{'PARTIAL, ' if r.partial else ''}{mt.get('termination')}{cut} at "
                       f"{_fmt(mt.get('exploration_time_s'))} s, explored {_fmt(explored)} %, "
                       f"collisions {mt.get('robot_robot_collisions')} robot-robot / "
                       f"{mt.get('robot_obstacle_collisions')} robot-obstacle"
                       + (f", person contacts {mt.get('robot_person_contacts')} "
                          f"({mt.get('robot_caused_person_contacts')} robot-caused)"
                          if mt.get("min_person_clearance_m") is not None else ""))
            items.append((rel, full, r.name, caption, png, anim_rel))
        if items:
            blocks.append(("h3", f"Episodes on {m}"))
            blocks.append(("gallery", items))
    return ([("h2", "Episodes")] + blocks) if blocks else []
