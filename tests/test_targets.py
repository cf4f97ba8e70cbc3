"""The SFTD (paper III-A): Theorem 3.1 by sampling with code independent of the detector, the pieces
(frontiers, submaps, box tests), the targets.json layout, and `symexp targets` on every real map and ROS format fixture."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import FORMAT_SAMPLES, real_map_dirs
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from symexp_cli.cli import main
from symexp_cli.errors import InputError
from symexp_cli.fileio import write_npz
from symexp_cli.maps.frontiers import frontier_cells
from symexp_cli.maps.geodesic import geodesic_submaps
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.maps.raster import summed_area_table
from symexp_cli.robots.team import load_team
from symexp_cli.targets.sftd import check_poses, detect_targets
from symexp_cli.targets.windows import box_is_clear, cells_in_box, safety_window, target_windows

ROOT = Path(__file__).resolve().parents[1]
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"
MAPS = ROOT / "maps"
# Every YAML of the real maps (copied from ROS repositories) and of the ROS format fixtures.
REAL_YAMLS = sorted([y for d in real_map_dirs() for y in d.glob("*.yaml")] + list(FORMAT_SAMPLES.glob("*/*.yaml")))


@pytest.fixture(scope="module")
def team():
    return load_team(PAPER3)


# ------------------------------------------------------------------------------------------------ helpers
def auto_poses(occ_map, ids, min_sep=1.0, radius=0.113):
    """Poses on the free cells of largest clearance whose footprint box is on free cells, at least ``min_sep``
    apart (relaxed down to distinct cells, then to shared cells, on maps too small for the team)."""
    occ = np.asarray(occ_map.occ)
    res = occ_map.resolution
    half = int(np.floor(0.5 + radius / res))  # the box footprint of a cell centre meets cells c-half..c+half
    blocked = ndimage.maximum_filter((occ != 0).astype(np.uint8), size=2 * half + 1, mode="constant", cval=1)
    clearance = ndimage.distance_transform_edt(np.pad(occ == 0, 1))[1:-1, 1:-1]
    clearance[blocked > 0] = -1
    order = np.argsort(-clearance, axis=None, kind="stable")
    rows, cols = np.unravel_index(order, clearance.shape)
    ok = clearance[rows, cols] > 0
    rows, cols = rows[ok][:200000], cols[ok][:200000]
    for sep in (min_sep, min_sep / 4, res, 0.0):
        picks = []
        for r, c in zip(rows, cols):
            if all(max(abs(r - a), abs(c - b)) * res >= sep for a, b in picks):
                picks.append((r, c))
                if len(picks) == len(ids):
                    x, y = occ_map.cell_center(np.array([p[0] for p in picks]), np.array([p[1] for p in picks]))
                    return {rid: np.array([x[k], y[k], 0.0]) for k, rid in enumerate(ids)}
        if sep == 0.0 and picks:
            picks = (picks * len(ids))[: len(ids)]
            x, y = occ_map.cell_center(np.array([p[0] for p in picks]), np.array([p[1] for p in picks]))
            return {rid: np.array([x[k], y[k], 0.0]) for k, rid in enumerate(ids)}
    raise AssertionError("no room for a robot on this map")


def partial(occ_map, poses, reach=1.5):
    """The map as the robots might know it after a first look: unknown beyond ``reach`` m of every robot."""
    x, y = occ_map.cell_centers()
    near = np.zeros(occ_map.shape, dtype=bool)
    for p in poses.values():
        near |= np.hypot(x - p[0], y - p[1]) <= reach
    occ = np.where(near, np.asarray(occ_map.occ), -1).astype(np.int8)
    return OccupancyMap(occ, occ_map.resolution, occ_map.origin)


def footprint_hits(occ_map, points, radius):
    """For each point ``(N, 2)``: does a disc / a box of half-side ``radius`` centred there meet a map cell that
    is not free (or lie partly outside the map)? Brute force over the neighbouring cells, closed squares."""
    occ = np.asarray(occ_map.occ)
    rows, cols = occ.shape
    res = occ_map.resolution
    ox, oy = occ_map.origin
    px, py = points[:, 0], points[:, 1]
    c0 = np.floor((px - ox) / res).astype(np.int64)
    r0 = np.floor((py - oy) / res).astype(np.int64)
    k = int(np.ceil(radius / res)) + 1
    disc = np.zeros(len(points), dtype=bool)
    box = np.zeros(len(points), dtype=bool)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            rr, cc = r0 + dr, c0 + dc
            x0, y0 = ox + cc * res, oy + rr * res
            gx = np.maximum(np.maximum(x0 - px, px - (x0 + res)), 0.0)
            gy = np.maximum(np.maximum(y0 - py, py - (y0 + res)), 0.0)
            inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
            blocked = ~inside | (occ[np.clip(rr, 0, rows - 1), np.clip(cc, 0, cols - 1)] != 0)
            disc |= blocked & (gx * gx + gy * gy <= radius * radius)
            box |= blocked & (gx <= radius) & (gy <= radius)
    return disc, box


def count_cells(occ_map, box, value):
    """Cells of class ``value`` whose square overlaps the box ``[[x0, y0], [x1, y1]]`` with positive area."""
    occ = np.asarray(occ_map.occ)
    res = occ_map.resolution
    ox, oy = occ_map.origin
    col_lo = ox + np.arange(occ.shape[1]) * res
    row_lo = oy + np.arange(occ.shape[0]) * res
    cols = (col_lo + res > box[0][0]) & (col_lo < box[1][0])
    rows = (row_lo + res > box[0][1]) & (row_lo < box[1][1])
    return int((occ[np.ix_(rows, cols)] == value).sum())


def check_theorem_3_1(occ_map, team, result, rng, states=16, first_speed=None):
    """Every reported target, sampled: from states in T (corners included, random heading) under EVERY input a
    plan may use at its first step (all of them, or those within ``first_speed``) and disturbances within the
    bound (random and extreme), the footprint stays on known free cells at the sample instants and at the
    midpoint; F holds unknown cells; T and S overlap no unknown cell."""
    from symexp_cli.robots.robot import first_step_inputs

    checked = 0
    for entry in team.robots:
        robot = entry.robot
        inputs = robot.inputs
        allowed = first_step_inputs(robot, inputs, first_speed)
        if allowed is not None:
            inputs = inputs[allowed]
        tau = robot.sampling_time
        for t in result.targets[entry.id]:
            T = np.asarray(t.T)
            corners = np.array([[T[0, 0], T[0, 1]], [T[1, 0], T[0, 1]], [T[0, 0], T[1, 1]], [T[1, 0], T[1, 1]]])
            xy = np.vstack([corners, rng.uniform(T[0], T[1], size=(states, 2))])
            x = np.zeros((len(xy), robot.model.n))
            x[:, :2] = xy
            if robot.model.n > 2:
                x[:, 2] = rng.uniform(-np.pi, np.pi, size=len(xy))
            xs = np.repeat(x, len(inputs), axis=0)
            us = np.tile(inputs, (len(x), 1))
            w = rng.uniform(-1, 1, size=xs.shape)
            w[: len(w) // 4] = np.sign(w[: len(w) // 4])  # a quarter at the disturbance bound's corners
            nxt = robot.model.post(xs, us, tau) + w * robot.disturbance
            pts = np.vstack([xy, nxt[:, :2], 0.5 * (xs[:, :2] + nxt[:, :2])])
            disc, box = footprint_hits(occ_map, pts, robot.radius)
            assert not disc.any(), f"{entry.id} rank {t.rank}: disc footprint meets an obstacle/unknown cell"
            assert not box.any(), f"{entry.id} rank {t.rank}: box footprint meets an obstacle/unknown cell"
            S = np.asarray(t.S)
            assert (nxt[:, :2] >= S[0] - 1e-12).all() and (nxt[:, :2] <= S[1] + 1e-12).all()
            unknown = count_cells(occ_map, t.F, -1)
            assert unknown > 0 and unknown == t.unknown_cells
            assert count_cells(occ_map, t.T, -1) == count_cells(occ_map, t.S, -1) == 0
            checked += 1
    return checked


def check_layout(doc, occ_map, team):
    """targets.json exactly as DESIGN section 2 says, ranked, non-overlapping T windows."""
    assert list(doc) == ["format", "map_digest", "complete", "robots"] and doc["format"] == "symexp-targets/1"
    assert doc["map_digest"] == occ_map.digest
    assert list(doc["robots"]) == team.ids
    assert doc["complete"] == (not any(doc["robots"].values()))
    for rid, entries in doc["robots"].items():
        assert len(entries) <= team.targets_per_robot
        for q, e in enumerate(entries, start=1):
            assert list(e) == ["rank", "center", "T", "S", "F", "unknown_cells", "geodesic_m"]
            assert e["rank"] == q
            (tx0, ty0), (tx1, ty1) = e["T"]
            widths = [2 * t for t in target_windows(team.entry(rid).robot, team.tau_win)]
            assert any(tx1 - tx0 == pytest.approx(w) and ty1 - ty0 == pytest.approx(w) for w in widths)
            assert [(tx0 + tx1) / 2, (ty0 + ty1) / 2] == pytest.approx(e["center"])
            (fx0, fy0), (fx1, fy1) = e["F"]
            assert fx0 < tx0 < tx1 < fx1 and fy0 < ty0 < ty1 < fy1
            assert e["unknown_cells"] > 0 and e["geodesic_m"] >= 0
        def width(e):
            return round(e["T"][1][0] - e["T"][0][0], 9)

        keys = [(-width(e), e["unknown_cells"], e["geodesic_m"]) for e in entries]
        assert keys == sorted(keys), "ranked by window size, then unknown cells in F, then geodesic distance"
        for a in entries:
            for b in entries:
                if a is not b:
                    gap = max(abs(a["center"][0] - b["center"][0]), abs(a["center"][1] - b["center"][1]))
                    assert gap >= min(width(a), width(b)) - 1e-9, "near-duplicate targets"


# ------------------------------------------------------------------------------------------------ pieces
def test_frontier_cells():
    occ = np.array([[0, 0, 0, 0],
                    [0, 1, -1, 0],
                    [0, 0, 0, 1]], dtype=np.int8)
    expected = np.array([[False, True, True, True],
                         [False, False, False, True],
                         [False, True, True, False]])
    np.testing.assert_array_equal(frontier_cells(occ), expected)
    assert not frontier_cells(np.zeros((3, 3), np.int8)).any()  # the map edge is not a frontier


def test_geodesic_submaps_split_by_distance_through_free_space():
    free = np.ones((5, 9), dtype=bool)
    free[:4, 4] = False  # a wall in column 4 with a gap in row 4
    owner, dist = geodesic_submaps(free, np.array([[0, 0], [0, 8]]))
    assert owner[0, 3] == 0 and owner[0, 5] == 1
    assert dist[0, 1] == 1 and dist[1, 1] == pytest.approx(np.sqrt(2))
    assert dist[4, 4] == pytest.approx(3 * np.sqrt(2) + 2)  # the last diagonal would cut the wall's corner
    assert (owner[~free] == -1).all() and np.isinf(dist[~free]).all()
    # An enclosed pocket no robot can reach is nobody's; equal distances go to the lower index.
    free2 = np.ones((5, 5), dtype=bool)
    free2[1:4, 1:4] = False
    free2[2, 2] = True
    owner2, dist2 = geodesic_submaps(free2, np.array([[0, 0], [4, 4]]))
    assert owner2[2, 2] == -1 and np.isinf(dist2[2, 2])
    assert owner2[0, 4] == 0 and owner2[4, 0] == 0
    # No corner cutting between two non-free cells.
    free3 = np.array([[True, False], [False, True]])
    owner3, _ = geodesic_submaps(free3, np.array([[0, 0]]))
    assert owner3[1, 1] == -1


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-0.3, 1.3), st.floats(-0.3, 1.3), st.floats(0.0, 0.6),
       st.floats(0.0, 0.6))
def test_box_tests_match_brute_force(seed, x0, y0, w, h):
    rng = np.random.default_rng(seed)
    occ = rng.choice(np.array([-1, 0, 0, 0, 0, 1], dtype=np.int8), size=(12, 10))
    m = OccupancyMap(occ, 0.1, (0.0, 0.0))
    box = np.array([[x0, y0], [x0 + w, y0 + h]])
    col_lo, row_lo = np.arange(10) * 0.1, np.arange(12) * 0.1
    meets_c = (col_lo <= box[1, 0]) & (col_lo + 0.1 >= box[0, 0])  # closed squares meet the closed box
    meets_r = (row_lo <= box[1, 1]) & (row_lo + 0.1 >= box[0, 1])
    inside = box[0, 0] >= 0 and box[0, 1] >= 0 and box[1, 0] <= 1.0 and box[1, 1] <= 1.2
    brute = inside and not (occ[np.ix_(meets_r, meets_c)] != 0).any()
    clear = box_is_clear(summed_area_table(occ != 0), occ.shape, 0.1, (0.0, 0.0), box)
    assert brute or not clear  # sound: never clear when a blocked cell touches the box
    on_edge = np.isclose(np.round(box / 0.1) * 0.1, box, rtol=0, atol=1e-6).any()
    if not on_edge:  # and exact away from cell boundaries
        assert clear == brute
        unknown = cells_in_box(summed_area_table(occ == -1), occ.shape, 0.1, (0.0, 0.0), box)
        assert unknown == count_cells(m, box, -1)


@pytest.mark.parametrize("robot_index", [0, 1])
def test_safety_window_contains_sampled_successors(team, robot_index):
    robot = team.robots[robot_index].robot
    T = np.array([[1.0, 2.0], [1.3, 2.3]])
    S = safety_window(robot, T)
    rng = np.random.default_rng(1)
    x = np.zeros((4000, robot.model.n))
    x[:, :2] = rng.uniform(T[0], T[1], size=(4000, 2))
    if robot.model.n > 2:
        x[:, 2] = rng.uniform(-np.pi, np.pi, 4000)
    u = robot.inputs[rng.integers(0, len(robot.inputs), 4000)]
    w = rng.uniform(-1, 1, size=x.shape) * robot.disturbance
    nxt = robot.model.post(x, u, robot.sampling_time) + w
    assert (nxt[:, :2] >= S[0]).all() and (nxt[:, :2] <= S[1]).all()
    # Tight: the fastest input and the largest disturbance reach S's edges.
    reach = robot.sampling_time * np.abs(robot.inputs[:, 0]).max() + robot.disturbance[0]
    np.testing.assert_allclose(S, [T[0] - reach, T[1] + reach], atol=1e-6)


# ------------------------------------------------------------------------------------------------ Theorem 3.1
def _theorem_cases():
    cases = [("arena_rooms", MAPS / "arena_rooms" / "arena_rooms.yaml", "start"),
             ("arena_blocks", MAPS / "arena_blocks" / "arena_blocks.yaml", "auto"),
             ("nav2_depot", MAPS / "nav2_depot" / "depot.yaml", "auto")]
    for name in ("aws_bookstore", "ergodic_maze", "willow_2010", "aws_warehouse_005"):
        (path,) = (MAPS / name).glob("*.yaml")
        cases.append((name, path, "native"))
    return cases


@pytest.mark.parametrize("name, path, mode", _theorem_cases())
def test_theorem_3_1_by_sampling(team, name, path, mode):
    full = load_map(path)
    if mode == "start":
        poses = team.start_poses()
    else:
        poses = auto_poses(full, team.ids)
    occ_map = full if mode == "native" else partial(full, poses)
    check_poses(occ_map, team, poses)
    result = detect_targets(occ_map, team, poses)
    check_layout(result.to_json(), occ_map, team)
    assert not result.complete
    checked = check_theorem_3_1(occ_map, team, result, np.random.default_rng(abs(hash(name)) % 2**32),
                                first_speed=team.first_step_speed)
    assert checked >= 3
    for k, rid in enumerate(result.ids):  # every target's centre lies in its own robot's submap
        for t in result.targets[rid]:
            r, c = occ_map.cell_of(t.center[0], t.center[1])
            assert result.owner[r, c] == k


@pytest.mark.parametrize("first_speed", [None, 0.04])
def test_theorem_3_1_in_a_pillar_hall(team, first_speed):
    """Between pillars 0.6 m apart the team's 0.3 m target window does not fit: smaller windows do, and
    Theorem 3.1 holds for them by sampling, for the inputs the next plan may use at its first step (all of
    them, or the slow ones the planner restricts itself to)."""
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    from test_exploration import _pillar_hall

    hall = _pillar_hall()
    occ = np.asarray(hall.occ).copy()
    occ[:, 40:] = np.where(occ[:, 40:] == 0, -1, occ[:, 40:])  # the east part not yet seen
    occ_map = OccupancyMap(occ, hall.resolution, hall.origin)
    poses = {"R1": np.array([0.5, 0.5, 0.0]), "R2": np.array([1.5, 0.5, 0.0]), "R3": np.array([0.5, 1.5, 0.0])}
    result = detect_targets(occ_map, team, poses, first_speed=first_speed)
    widths = {round(float(t.T[1, 0] - t.T[0, 0]), 6) for ts in result.targets.values() for t in ts}
    if first_speed is None:  # a full-speed first step needs a 0.9 m clear square: nothing fits
        assert not widths
        return
    assert widths and min(widths) < 2 * team.tau_win - 1e-9
    assert check_theorem_3_1(occ_map, team, result, np.random.default_rng(5), first_speed=first_speed) >= 3


def test_no_target_without_room_for_the_safety_window(team):
    """A 0.3 m corridor ending in unknown: frontier cells, room for the robots, but none for T and S."""
    occ = np.ones((40, 60), dtype=np.int8)
    occ[17:23, 2:40] = 0       # y in [0.85, 1.15] at 0.05 m/cell
    occ[10:30, 40:58] = -1     # unknown beyond its end
    m = OccupancyMap(occ, 0.05, (0.0, 0.0))
    poses = {rid: np.array([0.5 + 0.5 * k, 1.0, 0.0]) for k, rid in enumerate(team.ids)}
    check_poses(m, team, poses)
    result = detect_targets(m, team, poses)
    assert result.frontier.any() and result.complete


# ------------------------------------------------------------------------------------------------ CLI
def _run(args, **kw):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False, **kw)


@pytest.fixture(scope="module")
def rooms_partial(tmp_path_factory, team):
    """arena_rooms as known after a first look from the paper team's start poses, as map.npz."""
    m = partial(load_map(MAPS / "arena_rooms" / "arena_rooms.yaml"), team.start_poses())
    path = tmp_path_factory.mktemp("rooms") / "map.npz"
    write_npz(path, occ=m.occ, resolution=m.resolution, origin=np.asarray(m.origin), digest=m.digest)
    assert load_map(path) == m
    return path


def test_cli_writes_targets_json_and_png(tmp_path, rooms_partial, team):
    out, png = tmp_path / "targets.json", tmp_path / "targets.png"
    res = _run(["targets", rooms_partial, "--team", PAPER3, "-o", out, "--png", png, "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["complete"] is False and set(summary["targets"]) == {"R1", "R2", "R3"}
    assert summary["timing_s"] < 1.0
    doc = json.loads(out.read_text())
    check_layout(doc, load_map(rooms_partial), team)
    assert summary["targets"] == {rid: len(v) for rid, v in doc["robots"].items()}
    import cv2

    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 82 and img.shape[1] > 102
    # The same through stdout.
    res = _run(["targets", rooms_partial, "--team", PAPER3, "-o", "-"])
    assert res.exit_code == 0 and json.loads(res.stdout) == doc
    assert not list(tmp_path.glob(".*"))  # atomic writes leave no temporary files


def test_cli_targets_feed_synth_and_synth_rejects_another_maps_targets(tmp_path, rooms_partial):
    out = tmp_path / "targets.json"
    assert _run(["targets", rooms_partial, "--team", PAPER3, "-o", out]).exit_code == 0
    ctrl = tmp_path / "R2.npz"
    res = _run(["synth", rooms_partial, "--robot", ROOT / "configs/robots/r2_omni.yaml", "--targets", out,
                "--id", "R2", "--rank", "1", "--start", "3.0,1.0", "-o", ctrl])
    assert res.exit_code == 0, res.output
    assert _run(["verify", ctrl, "--map", rooms_partial]).exit_code == 0
    res = _run(["synth", MAPS / "arena_rooms" / "arena_rooms.yaml", "--robot", ROOT / "configs/robots/r2_omni.yaml",
                "--targets", out, "--id", "R2", "-o", tmp_path / "other.npz"])
    assert res.exit_code == 2
    assert "map digest does not match" in res.stderr and str(out) in res.stderr
    assert not (tmp_path / "other.npz").exists()


@pytest.mark.parametrize("name", ["lse_arena", "nav2_empty_room", "arena_blocks"])
def test_fully_known_map_means_exploration_complete(tmp_path, name, team):
    path = sorted((MAPS / name).glob("*.yaml"))[0]
    m = load_map(path)
    poses = tmp_path / "poses.yaml"
    poses.write_text(yaml.safe_dump({k: [float(v) for v in p[:2]] for k, p in auto_poses(m, team.ids).items()}))
    out = tmp_path / "t.json"
    res = _run(["targets", path, "--team", PAPER3, "--poses", poses, "-o", out])
    assert res.exit_code == 0, res.output
    assert "exploration complete: no safe frontier target" in res.stderr
    doc = json.loads(out.read_text())
    assert doc["complete"] is True and doc["robots"] == {"R1": [], "R2": [], "R3": []}


def test_cli_bad_inputs_exit_2_naming_the_file(tmp_path, rooms_partial):
    def fails(poses, *fragments, extra=()):
        path = tmp_path / "poses.yaml"
        path.write_text(yaml.safe_dump(poses))
        res = _run(["targets", rooms_partial, "--team", PAPER3, "--poses", path, "-o", tmp_path / "t.json", *extra])
        assert res.exit_code == 2, res.output
        line = res.stderr.strip()
        assert "\n" not in line and str(path) in line
        for fragment in fragments:
            assert fragment in line
        assert not (tmp_path / "t.json").exists()

    good = {"R1": [1.0, 1.0], "R2": [3.0, 1.0], "R3": [3.0, 3.0]}
    fails(good | {"R4": [1.0, 1.0]}, "R4", "not in the team")
    fails(good | {"R2": [30.0, 1.0]}, "R2", "outside the map")
    fails(good | {"R2": [2.0, 1.0]}, "R2", "within the robot radius")   # inside the west wall
    fails(good | {"R3": [0.15, 3.0]}, "R3", "within the robot radius")  # 0.05 m from the wall
    fails(good | {"R1": [4.6, 3.5]}, "R1", "within the robot radius")   # in the unknown north-east
    # The team's own start poses are checked too and the team file is named.
    res = _run(["targets", MAPS / "lse_arena/lse_arena.yaml", "--team", PAPER3, "-o", tmp_path / "t.json"])
    assert res.exit_code == 2 and str(PAPER3) in res.stderr and "R3" in res.stderr  # (3, 3) is off the 4 x 3 map
    res = _run(["targets", rooms_partial, "--team", PAPER3, "--json"])
    assert res.exit_code == 2  # --json needs -o FILE
    res = _run(["targets", tmp_path / "missing.yaml", "--team", PAPER3])
    assert res.exit_code == 2 and "missing.yaml" in res.stderr


@pytest.mark.parametrize("path", REAL_YAMLS, ids=[p.parent.name for p in REAL_YAMLS])
def test_cli_on_every_real_map(tmp_path, path, team):
    """`symexp targets` as a new user would run it, with the team placed in free space of each map."""
    map_arg = path
    try:
        m = load_map(path)
    except InputError as exc:  # a rotated map: rejected with one line naming it; ingest --ignore-yaw first
        assert "yaw" in str(exc)
        res = _run(["targets", path, "--team", PAPER3])
        assert res.exit_code == 2 and str(path) in res.stderr
        map_arg = tmp_path / "map.npz"
        assert _run(["ingest", path, "--ignore-yaw", "-o", map_arg]).exit_code == 0
        m = load_map(map_arg)
    poses = tmp_path / "poses.json"
    placed = auto_poses(m, team.ids)
    poses.write_text(json.dumps({k: [float(v) for v in p] for k, p in placed.items()}))
    out = tmp_path / "targets.json"
    res = _run(["targets", map_arg, "--team", PAPER3, "--poses", poses, "-o", out, "--json"])
    apart = min(np.abs(placed[a][:2] - placed[b][:2]).max() - team.d_ij(a, b)
                for a in team.ids for b in team.ids if a < b)
    if apart < 0:  # a map too small for the team: refused with one line naming the poses file
        assert res.exit_code == 2 and str(poses) in res.stderr and "d_ij" in res.stderr and not out.exists()
        return
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    check_layout(doc, m, team)
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["complete"] == doc["complete"]
    if not np.any(np.asarray(m.occ) == -1):
        assert doc["complete"]


def test_installed_command_runs_as_a_subprocess(tmp_path):
    out = tmp_path / "targets.json"
    proc = subprocess.run([sys.executable, "-m", "symexp_cli", "targets", str(MAPS / "arena_rooms/arena_rooms.yaml"),
                           "--team", str(PAPER3), "-o", str(out), "--json"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["complete"] is True  # arena_rooms is fully known inside its walls
    assert json.loads(out.read_text())["complete"] is True
