"""`symexp report`: episode and sweep folders summarised (library: ``experiments.report``)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log, overwrite_option, refuse_existing


@click.command("report")
@click.argument("inputs", metavar="EPISODE_OR_SWEEP...", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="Report folder to write.")
@overwrite_option
@json_option
def report(inputs, output, overwrite, as_json):
    """Summarise episode folders and sweep folders: REPORT/summary.csv (one row per episode), stats.csv,
    the paper's Fig. 2 (exploration time, robot-robot and robot-obstacle collisions per arena and planner),
    coverage over time, synthesis time per round, episode pictures with their thumbnails, report.md, report.html
    and report.json (the files it wrote: a rerun with --overwrite removes its own stale ones).

    \b
      $ for p in frontier rrt; do symexp simulate maps/arena_rooms/arena_rooms.yaml \\
            --team configs/teams/duo.yaml --planner $p --max-time 20 -o out/ep_$p -q; done
      $ symexp report out/ep_frontier out/ep_rrt -o out/compare --json
      $ symexp report out/ep_frontier -o out/compare --overwrite

    Arenas are named by their map file (its folder for map_saver's default map.yaml) or by `simulate --name`
    and a sweep map's `name`; episodes of different maps are never averaged together.
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..experiments.figures import require_matplotlib
    from ..experiments.report import write_report
    from ..experiments.results import collect

    require_matplotlib()  # fail (exit 2) before reading anything
    refuse_existing(overwrite, output=output)
    records, missing = collect(inputs)
    if not records:
        # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
        from ..errors import InputError

        found = f" ({len(missing)} without a usable episode.json)" if missing else ""
        raise InputError(f"no episodes to report in {', '.join(inputs)}{found}")
    partial = sum(1 for r in records if r.partial)
    if partial:
        log(f"report: {partial} episode(s) are partial (wall budget or interrupted) and are marked as such")
    if missing:
        log(f"report: {len(missing)} episode(s) have no usable episode.json and are listed as missing")
    written = write_report(records, output, missing=missing, sources=inputs, overwrite=overwrite)
    if written["removed"]:
        log(f"report: removed {len(written['removed'])} file(s) of the previous report no longer written: "
            + ", ".join(written["removed"]))
    log(f"wrote {output}/report.html, report.md, summary.csv and {len(written['files']) - 3} more file(s): "
        f"{written['episodes']} episode(s)")
    if as_json:
        emit_json({"report": str(output), "episodes": written["episodes"], "partial": partial,
                   "missing": len(missing), "files": written["files"], "removed": written["removed"]})
