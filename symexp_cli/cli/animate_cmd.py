"""`symexp animate`: an episode as a GIF or MP4 (library: ``viz.animation``)."""

from __future__ import annotations

import click

from .common import emit_json, json_option, log, overwrite_option, refuse_existing


@click.command("animate")
@click.argument("episode", metavar="EPISODE", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True, metavar="OUT.gif|OUT.mp4", type=click.Path(dir_okay=False),
              help="The animation to write (.gif or .mp4).")
@click.option("--fps", default=8.0, show_default=True, type=click.FloatRange(min=0.1), help="Frames per second.")
@click.option("--max-frames", default=200, show_default=True, type=click.IntRange(min=1),
              help="At most this many frames, evenly spread over the episode's sampling instants.")
@overwrite_option
@json_option
def animate(episode, output, fps, max_frames, overwrite, as_json):
    """Animate an episode folder (from `symexp simulate` or a sweep): every frame shows the merged map then,
    the robots with their footprints and trajectories, the chosen targets with their T/S/F windows and the
    coverage so far. The report links EPISODE/episode.gif or episode.mp4 when present.

    \b
      $ symexp simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/demo3.yaml --planner frontier \\
            --max-time 20 -o out/ep -q
      $ symexp animate out/ep -o out/ep/episode.gif --max-frames 10
    """
    # lazy: the library (numba, OpenCV, SciPy) loads only when a command runs; `symexp --help` stays fast
    from ..viz.animation import write_animation

    refuse_existing(overwrite, output=output)
    log(f"symexp animate: rendering {episode} ...")
    result = write_animation(episode, output, fps=fps, max_frames=max_frames)
    log(f"wrote {output}: {result['frames']} frames at {fps:g} fps")
    if as_json:
        emit_json(result)
