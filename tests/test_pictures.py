"""Pictures: episode.png and targets --png (axes, crop, legend; OpenCV fallback without matplotlib) and
`symexp animate` over both episode layouts (decisions/ and rounds/)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.fileio import write_npz
from symexp_cli.maps.map_files import load_map
from symexp_cli.viz import pictures
from symexp_cli.viz.animation import keyframes, render_frames
from symexp_cli.viz.episode_picture import render_episode, render_episode_cv2

REPO = Path(__file__).resolve().parents[1]
ROOMS = REPO / "maps/arena_rooms/arena_rooms.yaml"
PARTIAL = REPO / "maps/arena_rooms/partial.yaml"
PAPER3 = REPO / "configs/teams/paper3.yaml"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_crop_is_the_known_area_plus_a_margin():
    occ = np.full((40, 60), -1, dtype=np.int8)
    occ[10:20, 30:40] = 0
    x0, x1, y0, y1 = pictures.crop_extent(occ, 0.1, (-1.0, 2.0), margin=0.3)
    assert (x0, x1, y0, y1) == pytest.approx((1.7, 3.3, 2.7, 4.3))
    assert pictures.crop_extent(np.full((4, 4), -1), 0.5, (0, 0)) == (0, 2.0, 0, 2.0)
    assert pictures.crop_extent(np.zeros((4, 4)), 0.5, (0, 0), margin=5) == (0, 2.0, 0, 2.0)
    assert [pictures.nice_length(s) for s in (5.1, 0.4, 40)] == [1, 0.05, 5]


def _drawn_on(img) -> bool:
    """Axes labels and legend add non-grey colours and white margins a bare map raster does not have."""
    return img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and (img == 255).all(axis=2).mean() > 0.05


def test_episode_picture_has_axes_and_the_fallback_is_cropped():
    world = load_map(ROOMS)
    merged = load_map(PARTIAL)
    trails = [np.array([[1.0, 1.0], [1.2, 1.1]]), np.array([[3.0, 1.0]])]
    args = (world, merged, trails, [0.113, 0.113], {"R1": [0.6, 0.9, 0.6, 0.9]}, [((1.2, 1.1), "robot")],
            ["R1", "R2"])
    img = render_episode(*args)
    assert _drawn_on(img)
    plain = render_episode_cv2(*args)
    rows, cols = world.shape
    assert plain.shape[0] < rows * 8 or plain.shape[1] < cols * 8  # cropped: the partial map knows less
    x0, x1, y0, y1 = pictures.crop_extent(merged.occ, world.resolution, world.origin)
    scale = max(1, min(12, 900 // max(rows, cols)))
    assert plain.shape[1] == pytest.approx(round((x1 - x0) / world.resolution) * scale, abs=scale)
    assert plain.shape[0] == pytest.approx(round((y1 - y0) / world.resolution) * scale, abs=scale)


def test_targets_png_with_and_without_matplotlib(tmp_path, monkeypatch):
    png = tmp_path / "t.png"
    res = run("targets", PARTIAL, "--team", PAPER3, "-o", tmp_path / "t.json", "--png", png)
    assert res.exit_code == 0, res.output
    with_axes = cv2.imread(str(png))
    assert _drawn_on(with_axes)
    monkeypatch.setattr(pictures, "have_matplotlib", lambda: False)
    res = run("targets", PARTIAL, "--team", PAPER3, "-o", tmp_path / "t2.json", "--png", tmp_path / "plain.png")
    assert res.exit_code == 0, res.output
    plain = cv2.imread(str(tmp_path / "plain.png"))
    assert plain.shape != with_axes.shape
    res = run("animate", tmp_path, "-o", tmp_path / "a.gif")
    assert res.exit_code == 2 and "symexp animate needs matplotlib: pip install 'symexp[plot]'" in res.stderr


def test_mplconfigdir_is_set_to_a_writable_folder_when_unset(tmp_path, monkeypatch):
    monkeypatch.delenv("MPLCONFIGDIR", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    pictures._set_mplconfig()
    import os

    assert os.environ["MPLCONFIGDIR"] == str(tmp_path / ".cache" / "symexp" / "mpl")
    monkeypatch.setenv("MPLCONFIGDIR", "/elsewhere")
    pictures._set_mplconfig()
    assert os.environ["MPLCONFIGDIR"] == "/elsewhere"


def _synthetic_episode(folder: Path, layout: str) -> Path:
    """An episode folder with two map snapshots in the given layout and a 4-step trajectory of two robots."""
    world = load_map(ROOMS)
    partial = load_map(PARTIAL)
    folder.mkdir()
    episode = {"inputs": {"team": {"robots": {"R1": {"radius": 0.113}, "R2": {"radius": 0.113}}}},
               "metrics": {"coverage_over_time": [[0, 0.5], [2, 0.8], [3, 1.0]]}}
    (folder / "episode.json").write_text(json.dumps(episode))
    rows = ["t,robot,x,y,theta,v,omega"]
    for k in range(4):
        rows += [f"{k},R1,{1.0 + 0.1 * k},1.0,0.0,0.1,0.0", f"{k},R2,3.0,{1.0 + 0.1 * k},0.0,0.1,0.0"]
    (folder / "trajectory.csv").write_text("\n".join(rows) + "\n")
    box = {"target": [0.6, 0.9, 0.6, 0.9], "T": [[0.6, 0.6], [0.9, 0.9]], "S": [[0.4, 0.4], [1.1, 1.1]],
           "F": [[0.1, 0.1], [1.4, 1.4]]}
    for n, (t, m) in enumerate(((0.0, partial), (2.0, world))):
        if layout == "decisions":
            d = folder / "decisions" / f"{n:04d}"
            d.mkdir(parents=True)
            rid = ("R1", "R2")[n]
            (d / "decision.json").write_text(json.dumps({"decision": n, "step": int(t), "t": t, "robots": [rid],
                                                         "chosen": {rid: {"rank": 1, **box}}}))
        else:
            d = folder / "rounds" / f"{n + 1:03d}"
            d.mkdir(parents=True)
            (d / "round.json").write_text(json.dumps({"round": n + 1, "chosen": {"R1": {"rank": 1,
                                                                                         "target": box["target"]}}}))
            (d / "targets.json").write_text(json.dumps({"robots": {"R1": [{"rank": 1, **{w: box[w] for w in "TSF"}}]}}))
            with open(folder / "events.jsonl", "a") as fh:
                fh.write(json.dumps({"t": t, "step": int(t), "type": "round", "round": n + 1}) + "\n")
        write_npz(d / "map.npz", occ=m.occ, resolution=m.resolution, origin=np.asarray(m.origin), digest=m.digest)
    shutil.copy(ROOMS, folder / "final_map.yaml")
    shutil.copy(ROOMS.with_suffix(".pgm"), folder / "final_map.pgm")
    (folder / "final_map.yaml").write_text(ROOMS.read_text().replace("arena_rooms.pgm", "final_map.pgm"))
    return folder


@pytest.mark.parametrize("layout", ["decisions", "rounds"])
def test_animation_follows_the_merged_map_over_time(tmp_path, layout):
    folder = _synthetic_episode(tmp_path / "ep", layout)
    keys = keyframes(folder)
    assert [k.t for k in keys] == [0.0, 2.0]
    assert keys[0].chosen["R1"]["S"] == [[0.4, 0.4], [1.1, 1.1]]
    if layout == "decisions":  # the second decision re-plans R2 only: R1 keeps its target
        assert set(keys[0].chosen) == {"R1"} and set(keys[1].chosen) == {"R1", "R2"}
    frames = list(render_frames(folder, max_frames=10))
    assert len(frames) == 4 and len({f.shape for f in frames}) == 1
    assert not np.array_equal(frames[0], frames[1])  # robots moved
    assert not np.array_equal(frames[1], frames[2])  # and the map changed at t = 2
    for out in ("a.gif", "a.mp4"):
        res = run("animate", folder, "-o", tmp_path / out, "--max-frames", "3", "--json")
        assert res.exit_code == 0, res.output
        assert json.loads(res.stdout)["frames"] == 3
        assert (tmp_path / out).stat().st_size > 1000
    from PIL import Image

    assert Image.open(tmp_path / "a.gif").n_frames == 3
    cap = cv2.VideoCapture(str(tmp_path / "a.mp4"))
    ok, frame = cap.read()
    assert ok and frame.shape[:2] == frames[0].shape[:2]
    assert run("animate", folder, "-o", tmp_path / "a.avi").exit_code == 2
    assert not list(tmp_path.glob(".*"))


# ------------------------------------------------------------------------------- what a reader sees
def legend_labels(ax) -> list[str]:
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend is not None else []


def inside(ax, bounds) -> bool:
    """Every rectangle drawn on ``ax`` lies within the map ``bounds`` (xmin, xmax, ymin, ymax)."""
    from matplotlib.patches import Rectangle

    for p in ax.patches:
        if isinstance(p, Rectangle):
            x, y, w, h = p.get_x(), p.get_y(), p.get_width(), p.get_height()
            if x < bounds[0] - 1e-9 or x + w > bounds[1] + 1e-9 or y < bounds[2] - 1e-9 or y + h > bounds[3] + 1e-9:
                return False
    return True


def test_episode_figure_title_legend_axes_and_events():
    from symexp_cli.viz.episode_picture import COLLISION_KINDS, episode_figure

    world, merged = load_map(ROOMS), load_map(PARTIAL)
    tracks = [pictures.Track("R1", pictures.robot_colour(0), 0.113, np.array([[1.0, 1.0, 0.0], [1.2, 1.1, 0.3]])),
              pictures.Track("R2", pictures.robot_colour(1), 0.113, np.array([[3.0, 1.0, 0.0]]))]
    marks = [pictures.Mark(COLLISION_KINDS["robot"], 1.2, 1.1), pictures.Mark("no_plan", 3.0, 1.0)]
    targets = {"R1": [0.6, 0.9, 0.6, 0.9], "R2": [4.9, 5.6, 3.5, 4.6]}  # R2's reaches past the map's edge
    fig, ax = episode_figure(world, merged, tracks, targets, marks, "arena_rooms: frontier, max_time (cut off)")
    assert ax.get_title() == "arena_rooms: frontier, max_time (cut off)"
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    labels = legend_labels(ax)
    for expected in ("R1: trajectory, footprint at the end", "R2: trajectory, footprint at the end", "start",
                     "last target (robot's colour)", "collision between robots", "no plan (robot waited)",
                     "frontier cells", "explored free area", "known obstacle", "free, not seen yet",
                     "obstacle, not seen yet"):
        assert expected in labels, (expected, labels)
    assert inside(ax, pictures.map_bounds(world.shape, world.resolution, world.origin))
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2]
    assert lines[0].get_color() == pictures.robot_colour(0)  # R1's path in R1's colour
    pictures.pyplot().close(fig)


def test_targets_figure_title_legend_and_nothing_past_the_map():
    from symexp_cli.robots.team import load_team
    from symexp_cli.targets.sftd import detect_targets
    from symexp_cli.viz.targets_picture import targets_figure

    occ_map, team = load_map(PARTIAL), load_team(PAPER3)
    result = detect_targets(occ_map, team, team.start_poses())
    fig, ax = targets_figure(occ_map, result, team.start_poses(), {e.id: e.radius for e in team.robots},
                             title="partial: 14 safe frontier target(s) for 3 robot(s)")
    assert ax.get_title() == "partial: 14 safe frontier target(s) for 3 robot(s)"
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    labels = legend_labels(ax)
    for expected in ("R1: robot and its rank-1 windows", "R1's submap", "R3's submap", "T: target window",
                     "S: safety window", "F: frontier window", "T of a lower rank (its number)", "frontier cells",
                     "free", "occupied", "unknown"):
        assert expected in labels, (expected, labels)
    styles = dict(zip(labels, (h.get_linestyle() for h in ax.get_legend().legend_handles)))
    assert [styles[w] for w in ("T: target window", "S: safety window", "F: frontier window")] == ["-", "--", ":"]
    assert inside(ax, pictures.map_bounds(occ_map.shape, occ_map.resolution, occ_map.origin))
    ranks = [t.get_text() for t in ax.texts]
    assert ranks and all(r.isdigit() and r != "1" for r in ranks)
    pictures.pyplot().close(fig)


def test_animation_frames_keep_one_legend_and_mark_events(tmp_path):
    from symexp_cli.viz.animation import Animator

    folder = _synthetic_episode(tmp_path / "ep", "decisions")
    with open(folder / "events.jsonl", "a") as fh:
        fh.write(json.dumps({"t": 2.0, "step": 2, "type": "collision", "kind": "robot_robot", "x": 2.0, "y": 1.1})
                 + "\n")
        fh.write(json.dumps({"t": 1.0, "step": 1, "type": "no_plan", "robot": "R2", "reason": "no_safe_target"})
                 + "\n")
    anim = Animator(folder)
    legends, marked = [], []
    for t in (0.0, 1.0, 3.0):
        anim.frame(t)
        ax, cax = anim.ax, anim.cax
        assert f"t = {t:g} s of 3 s" in ax.get_title()
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "y [m]")
        assert (cax.get_xlabel(), cax.get_ylabel()) == ("simulated time [s]", "explored [%]")
        legends.append(legend_labels(ax))
        marked.append(sum(1 for ln in ax.get_lines() if ln.get_marker() in ("X", "s")))
        assert inside(ax, anim.bounds)
        colours = {ln.get_color() for ln in ax.get_lines() if len(ln.get_xdata()) > 1}
        assert {pictures.robot_colour(0)} <= colours or t == 0.0
    anim.close()
    assert legends[0] == legends[1] == legends[2]  # the same entries in the same order in every frame
    assert {"R1: trajectory and footprint", "R2: trajectory and footprint", "collision between robots",
            "no plan (robot waited)", "S: safety window"} <= set(legends[0])
    assert marked == [0, 1, 2]  # each event appears when it happens, where it happened
