"""The simulator with localization error (issue 22; ``sim.localization``, ``sim.sensing.update_map``,
``maps.merge.merge_certified``, the world and the episode).

The independent checks are the true map and the true poses: every cell a map calls free must be free in the
ground truth, for scans taken at random true poses and registered at estimates anywhere within the bound (its
corners included), and every estimate the planner sees must lie within the bound of the true pose.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from scipy import ndimage

from symexp_cli.angles import wrap_angle
from symexp_cli.cli import main
from symexp_cli.cli.simulate_cmd import simulate
from symexp_cli.experiments.planners import get_planner
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.merge import merge_certified, merge_maps
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.robot import SensorConfig
from symexp_cli.robots.team import load_team
from symexp_cli.sim.episode import run_episode
from symexp_cli.sim.localization import LOCALIZATION_MODES, Localizer
from symexp_cli.sim.sensing import beam_angles, cast_rays, measure, scan, solid_cells, update_map

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"
BOOKSTORE = ROOT / "maps" / "aws_bookstore" / "map.yaml"
BOUND = np.array([0.05, 0.05, 0.05])


def free_poses(world, count, rng, margin=0.15):
    """Random true poses at least ``margin`` from every non-free cell of the true map."""
    dist = ndimage.distance_transform_edt(np.asarray(world.occ) == 0) * world.resolution
    rows, cols = np.nonzero(dist > margin)
    pick = rng.integers(0, len(rows), count)
    x = world.origin[0] + (cols[pick] + rng.random(count)) * world.resolution
    y = world.origin[1] + (rows[pick] + rng.random(count)) * world.resolution
    return np.stack([x, y, rng.uniform(-math.pi, math.pi, count)], axis=1)


def estimate_within(pose, bound, rng, extreme):
    """An estimate of ``pose`` within ``bound``: at a random corner of the error box, or uniform in it."""
    unit = np.where(rng.random(3) < 0.5, -1.0, 1.0) if extreme else rng.uniform(-1.0, 1.0, 3)
    est = np.asarray(pose, dtype=float) + unit * bound
    est[2] = wrap_angle(est[2])
    return est


# ------------------------------------------------------------------------------------------------ localizer
@pytest.mark.parametrize("mode", LOCALIZATION_MODES)
def test_the_localizer_stays_within_its_bound_and_is_correlated_in_time(mode):
    """2000 instants, four robots with different bounds (one exact): every estimate within its bound of the
    true pose (headings wrapped across +-pi), the exact robot's estimate the true pose itself, errors that
    move little between instants (correlated), and each mode's character."""
    bounds = np.array([[0.05, 0.05, 0.05], [0.1, 0.02, 0.0], [0.0, 0.0, 0.0], [0.03, 0.03, 0.2]])
    loc = Localizer(bounds, mode, np.random.default_rng(3), 0.5)
    rng = np.random.default_rng(4)
    errors = []
    for _ in range(2000):
        true = np.column_stack([rng.uniform(-5, 5, (4, 2)), rng.uniform(-math.pi, math.pi, 4)])
        true[3, 2] = math.pi - 1e-3          # the heading error crosses the wrap
        est = loc.estimate(true)
        err = est - true
        err[:, 2] = wrap_angle(err[:, 2])
        assert np.all(np.abs(err) <= bounds + 1e-12)
        assert np.array_equal(est[2], true[2]) and np.all(np.abs(est[:, 2]) <= math.pi)
        errors.append(err)
    errors = np.array(errors)                                   # (instants, robots, 3)
    assert np.allclose(loc.max_error, np.abs(errors).max(axis=0), atol=1e-12)
    e = errors[:, 0, 0] / 0.05
    jumps = np.abs(np.diff(e))
    assert np.median(jumps) < 0.2                               # correlated: most steps are small
    if mode == "uniform":   # spread over the whole box, roughly uniform (std of U(-1, 1) is 0.577)
        assert e.min() < -0.9 and e.max() > 0.9 and 0.45 < e.std() < 0.7
    elif mode == "extreme":  # always at the bound; signs persist (mean run about FLIP_S / tau = 20 instants)
        assert np.allclose(np.abs(errors[:, [0, 1, 3]][..., [0, 1]]), bounds[[0, 1, 3]][:, :2])
        runs = len(e) / max(1, int(np.count_nonzero(np.diff(np.sign(e)))))
        assert 8 < runs < 60
    else:   # drift: long stretches near a corner, and re-localization jumps back near 0
        assert np.mean(np.abs(e) > 0.95) > 0.3
        assert np.count_nonzero((np.abs(e[:-1]) > 0.9) & (np.abs(e[1:]) < 0.25)) >= 3


@pytest.mark.parametrize("mode", LOCALIZATION_MODES)
def test_a_rate_bound_limits_every_change_of_the_error(mode):
    """With ``localization_rate`` the error moves by at most rate * tau per instant and component, in every
    mode, and stays within its bound; at the extreme it slides from side to side at the rate."""
    bounds = np.array([[0.05, 0.05, 0.05], [0.1, 0.02, 0.2]])
    rates = np.array([[0.01, 0.01, 0.005], [np.inf, 0.004, 0.02]])
    tau = 0.5
    loc = Localizer(bounds, mode, np.random.default_rng(5), tau, rates)
    true = np.zeros((2, 3))
    errors = np.array([loc.estimate(true) for _ in range(3000)])
    assert np.all(np.abs(errors) <= bounds + 1e-12)
    steps = np.abs(np.diff(errors, axis=0))
    assert np.all(steps <= rates * tau + 1e-12)
    if mode == "extreme":   # full-rate slides happen, and the error spends most of its time at the bound
        assert np.isclose(steps[:, 0, 0].max(), 0.005) and np.mean(np.isclose(np.abs(errors[:, 0, 0]), 0.05)) > 0.5


def test_the_localizer_is_seeded_and_a_zero_bound_draws_nothing():
    bounds = np.array([[0.05, 0.05, 0.05]])
    a, b = (Localizer(bounds, "uniform", np.random.default_rng(9), 1.0) for _ in range(2))
    poses = np.array([[1.0, 2.0, 0.5]])
    assert all(np.array_equal(a.estimate(poses), b.estimate(poses)) for _ in range(20))
    rng = np.random.default_rng(9)
    zero = Localizer(np.zeros((2, 3)), "drift", rng, 1.0)
    assert not zero.any_error and zero.estimate(np.ones((2, 3))).tolist() == np.ones((2, 3)).tolist()
    assert rng.random() == np.random.default_rng(9).random()
    with pytest.raises(ValueError):
        Localizer(bounds, "gaussian", rng, 1.0)


# ---------------------------------------------------------------------------------------- the mapping rule
@pytest.fixture(scope="module")
def bookstore():
    return load_map(BOOKSTORE)


@pytest.mark.parametrize("noise, bound, per_scan, share", [(0.0, BOUND, 100, 0.2), (0.1, (0.01, 0.01, 0.005), 100, 0.2),
                                                           (0.02, (0.15, 0.15, 0.25), -1, 0.01)])
def test_scans_at_estimates_never_free_a_true_obstacle_on_a_real_map(bookstore, noise, bound, per_scan, share):
    """aws_bookstore, 160 scans from random true poses, each registered at an estimate within the bound of it
    (half of them at a corner of the error box), into a fresh map and into one accumulated map: no cell that
    reflects a beam in the true map is ever free (a typical bound; range noise dominating; a large bound,
    where the rotation about the estimate dominates). The rule is not vacuous: with the first two every scan
    frees cells, and the accumulated map knows a share of the free space."""
    bound = np.asarray(bound)
    rng = np.random.default_rng(11)
    truth = np.asarray(bookstore.occ)
    obstacle = solid_cells(truth)
    sensor = SensorConfig(range=8.0, beams=360, noise=noise)
    accumulated = np.full(truth.shape, -1, dtype=np.int8)
    for k, pose in enumerate(free_poses(bookstore, 160, rng)):
        est = estimate_within(pose, bound, rng, extreme=k % 2 == 0)
        fresh = np.full(truth.shape, -1, dtype=np.int8)
        for own in (fresh, accumulated):
            scan(truth, obstacle, own, bookstore.resolution, bookstore.origin, pose, sensor, rng, estimate=est,
                 localization=bound)
        assert not np.any((fresh == 0) & obstacle), k
        assert (fresh == 0).sum() > per_scan
    assert not np.any((accumulated == 0) & obstacle)
    assert (accumulated == 0).sum() > share * (truth == 0).sum()


@pytest.mark.long
@pytest.mark.parametrize("path", ["aws_bookstore/map.yaml", "nav2_warehouse/warehouse.yaml",
                                  "willow_full/willow-full-0.05.yaml", "arena_blocks/arena_blocks.yaml"])
def test_many_scans_at_estimates_never_free_a_true_obstacle(path):
    """The sampling above at length: 1500 scans per map (0.02-0.05 m cells), noise 0.03, bounds drawn per
    scan up to [0.1, 0.1, 0.1], estimates at corners of the error box or uniform in it."""
    world = load_map(ROOT / "maps" / path)
    truth = np.asarray(world.occ)
    obstacle = solid_cells(truth)
    rng = np.random.default_rng(16)
    sensor = SensorConfig(range=8.0, beams=360, noise=0.03)
    for k, pose in enumerate(free_poses(world, 1500, rng)):
        bound = rng.uniform(0.0, 0.1, 3)
        est = estimate_within(pose, bound, rng, extreme=k % 2 == 0)
        own = np.full(truth.shape, -1, dtype=np.int8)
        scan(truth, obstacle, own, world.resolution, world.origin, pose, sensor, rng, estimate=est,
             localization=bound)
        assert not np.any((own == 0) & obstacle), (k, pose, est, bound)


@pytest.mark.parametrize("beams, bound, near", [(360, BOUND, 0.4), (30, (0.002, 0.002, 0.001), 0.1)])
def test_thin_poles_between_beams_are_never_freed(beams, bound, near):
    """Poles one cell wide on a 0.2 m lattice in an open hall, seen from random poses with the estimate at a
    corner of the error box: the poles fall between beams, and the per-beam rule at the estimate frees some
    of them in most scans; the scan-as-a-whole rule frees none, and still frees the clearing around the
    robot. With 30 beams and an almost exact pose the beam density (condition (a)) is what keeps the poles."""
    res, bound = 0.05, np.asarray(bound)
    truth = np.zeros((160, 160), dtype=np.int8)
    truth[[0, -1], :] = truth[:, [0, -1]] = 1
    poles = np.zeros_like(truth, dtype=bool)
    poles[20:140:4, 20:140:4] = True
    poles[60:100, 60:100] = False                  # a clearing for the robot
    truth[poles] = 1
    world = OccupancyMap(truth, res, (0.0, 0.0))
    obstacle = solid_cells(truth)
    rng = np.random.default_rng(12)
    naive_wrong = 0
    for k in range(60):
        pose = np.array([rng.uniform(3.6, 4.4), rng.uniform(3.6, 4.4), rng.uniform(-math.pi, math.pi)])
        est = estimate_within(pose, bound, rng, extreme=True)
        ranges, hits = measure(cast_rays(truth, res, world.origin, pose, beams, 8.0, obstacle=obstacle), 0.0, 8.0,
                               None)
        own = np.full(truth.shape, -1, dtype=np.int8)
        update_map(own, res, world.origin, est, ranges, hits, 0.0, bound)
        assert not np.any((own == 0) & obstacle), k
        naive = np.full(truth.shape, -1, dtype=np.int8)
        update_map(naive, res, world.origin, est, ranges, hits)      # as if the estimate were exact
        naive_wrong += bool(np.any((naive == 0) & obstacle))
        centres = (np.arange(160) + 0.5) * res
        close = np.hypot(*np.meshgrid(centres - est[0], centres - est[1], indexing="xy")) < near
        assert np.all(own[close] == 0)             # the clearing around the robot is free
    assert naive_wrong > 30


@pytest.mark.parametrize("size", [10.0, 4.0])
def test_the_rule_frees_everything_within_its_density_radius_and_marks_every_hit(size):
    """An empty hall (10 m, and a 4 m room), the robot near the middle, the estimate at a corner of the error
    box: every cell within 2 m of the estimate becomes free (the density radius for 360 beams at 0.05 m is
    2.9 m, less the growth by the error) and none beyond 3 m; the true hit cell of every beam within 2.5 m
    (from the true pose and range) is marked occupied, and hits beyond the density radius mark nothing."""
    res = 0.05
    n = int(round(size / res))
    truth = np.zeros((n, n), dtype=np.int8)
    truth[[0, -1], :] = truth[:, [0, -1]] = 1
    obstacle = solid_cells(truth)
    rng = np.random.default_rng(13)
    centres = (np.arange(n) + 0.5) * res
    for _ in range(6):
        pose = np.array([size / 2 + rng.uniform(-0.5, 0.5), size / 2 + rng.uniform(-0.5, 0.5),
                         rng.uniform(-math.pi, math.pi)])
        est = estimate_within(pose, BOUND, rng, extreme=True)
        own = np.full(truth.shape, -1, dtype=np.int8)
        true = cast_rays(truth, res, (0.0, 0.0), pose, 360, 8.0, obstacle=obstacle)
        ranges, hits = measure(true, 0.0, 8.0, None)
        update_map(own, res, (0.0, 0.0), est, ranges, hits, 0.0, BOUND)
        dist = np.hypot(*np.meshgrid(centres - est[0], centres - est[1], indexing="xy"))
        assert np.all(own[dist < min(2.0, size / 2 - 0.8)] == 0) and not np.any(own[dist > 3.0] == 0)
        assert not np.any(own[dist > 3.6] == 1)
        angles = beam_angles(pose[2], 360)
        near = np.nonzero(hits & (true < 2.5))[0]
        assert len(near) > (200 if size == 4.0 else -1)
        for k in near:
            point = pose[:2] + (true[k] + 1e-7) * np.array([math.cos(angles[k]), math.sin(angles[k])])
            c, r = np.floor(point / res).astype(int)
            assert obstacle[r, c] and own[r, c] == 1


def test_exact_scans_from_grid_corners_never_free_a_true_obstacle():
    """Exact ranges and poses, 200 scans from grid corners of arena_rooms (as the teams' starts are): diagonal
    beams pass cell corners, where the DDA enters two cells at the same distance and the reflecting one may be
    either. Both are hit candidates and neither is freed (the rule before issue 22 freed the first, a true
    obstacle, in about a quarter of such scans; the max merge hid it when another robot marked it occupied)."""
    world = load_map(ROOMS)
    truth = np.asarray(world.occ)
    obstacle = solid_cells(truth)
    rng = np.random.default_rng(15)
    free = np.argwhere(truth == 0)
    for r, c in free[rng.integers(0, len(free), 200)]:
        pose = (world.origin[0] + c * world.resolution, world.origin[1] + r * world.resolution, 0.0)
        ranges, hits = measure(cast_rays(truth, world.resolution, world.origin, pose, 360, 8.0, obstacle=obstacle),
                               0.0, 8.0, None)
        own = np.full(truth.shape, -1, dtype=np.int8)
        update_map(own, world.resolution, world.origin, pose, ranges, hits)
        assert not np.any((own == 0) & obstacle), pose


# ---------------------------------------------------------------------------------------------- the merge
def test_with_exact_ranges_and_poses_the_two_merges_agree_and_with_noise_free_wins():
    """Three robots' maps on arena_rooms from 40 scans each (half of the poses on grid corners, where beams
    pass corners): without noise or pose error the paper's max rule and the certified merge give the same
    map; with noise and pose error the certified merge keeps every free cell (none of them a true obstacle)
    where the max rule lets another robot's occupied mark win."""
    world = load_map(ROOMS)
    truth = np.asarray(world.occ)
    obstacle = solid_cells(truth)
    rng = np.random.default_rng(14)
    for noise, bound in ((0.0, np.zeros(3)), (0.05, BOUND)):
        sensor = SensorConfig(range=8.0, beams=360, noise=noise)
        maps = []
        for _ in range(3):
            own = np.full(truth.shape, -1, dtype=np.int8)
            for k, pose in enumerate(free_poses(world, 40, rng)):
                if k % 2:
                    pose[:2] = np.round((pose[:2] - world.origin) / world.resolution) * world.resolution + world.origin
                    pose[2] = 0.0
                est = estimate_within(pose, bound, rng, extreme=True)
                scan(truth, obstacle, own, world.resolution, world.origin, pose, sensor, rng, estimate=est,
                     localization=bound)
            maps.append(OccupancyMap(own, world.resolution, world.origin))
        certified = np.asarray(merge_certified(maps).occ)
        paper = np.asarray(merge_maps(maps).occ)
        assert not np.any((certified == 0) & obstacle)
        if noise == 0.0:
            assert np.array_equal(certified, paper)
        else:
            free_anywhere = np.any([np.asarray(m.occ) == 0 for m in maps], axis=0)
            assert np.array_equal(certified == 0, free_anywhere)
            assert np.count_nonzero(free_anywhere & (paper == 1)) > 0


# -------------------------------------------------------------------------------------------------- episodes
class GoTo:
    """A planner driving each robot towards a fixed point with a saturated proportional law, on the poses it
    is given (omni: the velocity; unicycle: turn, then drive)."""

    name = "goto"

    def __init__(self, goals, steps):
        self.goals, self.steps = goals, steps

    def reset(self, team, world, rng, episode_dir):
        self.models = [e.robot.model.input_names for e in team.robots]

    def act(self, step, merged_map, poses):
        if step >= self.steps:
            return [np.zeros(2) for _ in poses], True, {}
        inputs = []
        for names, pose, goal in zip(self.models, poses, self.goals):
            d = np.asarray(goal) - pose[:2]
            if names == ("v", "omega"):
                turn = float(wrap_angle(math.atan2(d[1], d[0]) - pose[2]))
                inputs.append(np.array([0.15 if abs(turn) < 0.3 else 0.0, float(np.clip(turn, -0.11, 0.11))]))
            else:
                inputs.append(np.clip(0.5 * d, -0.2, 0.2))
        return inputs, False, {"round": 1}


class Recording:
    """Wraps a planner and keeps what it was given: the poses and the merged map's free cells."""

    def __init__(self, inner):
        self.inner, self.name, self.poses, self.free = inner, inner.name, [], []

    def reset(self, team, world, rng, episode_dir):
        self.inner.reset(team, world, rng, episode_dir)

    def act(self, step, merged_map, poses):
        self.poses.append(np.array(poses))
        self.free.append(np.asarray(merged_map.occ) == 0)
        return self.inner.act(step, merged_map, poses)


def team_with(tmp_path, localization=None, noise=0.0, starts=None, rate=None, ids=("R1", "R2", "R3")):
    """The paper's robots ``ids`` with a localization bound (and rate) and lidar noise (starts off the grid's
    corners)."""
    starts = starts or {"R1": [1.013, 1.007, 0.1], "R2": [3.011, 1.017], "R3": [3.019, 3.009]}
    robots = []
    for rid, name in (("R1", "r1_unicycle"), ("R2", "r2_omni"), ("R3", "r3_omni")):
        if rid not in ids:
            continue
        data = yaml.safe_load((ROBOTS / f"{name}.yaml").read_text())
        data["sensor"]["noise"] = noise
        if localization is not None:
            data["localization"] = [float(v) for v in localization]
        if rate is not None:
            data["localization_rate"] = [float(v) for v in rate]
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(data))
        robots.append({"id": rid, "robot": f"{name}.yaml", "start": starts[rid]})
    (tmp_path / "team.yaml").write_text(yaml.safe_dump({"robots": robots}))
    return load_team(tmp_path / "team.yaml")


GOALS = [(1.6, 1.8), (3.6, 1.5), (3.6, 3.5)]


def digests(folder: Path) -> dict:
    return {name: hashlib.sha256((folder / name).read_bytes()).hexdigest()[:16]
            for name in ("trajectory.csv", "events.jsonl", "final_map.pgm")}


def test_a_zero_bound_gives_the_episode_of_the_code_before_localization(tmp_path):
    """The default (no localization key, and an explicit 0) reproduces, byte for byte, the trajectory,
    events and final map that the simulator without a localizer (main at 3029b9f; the same events and map
    since 0cf82f0) wrote for this episode (starts off the grid's corners, where that code's exact-range rule
    was sound), and writes no estimates.csv."""
    world = load_map(ROOMS)
    before = {"trajectory.csv": "dd730ad0c92ae1eb", "events.jsonl": "3276c61e8259de39",
              "final_map.pgm": "9833d2366d8c0d1d"}
    for localization in (None, [0.0, 0.0, 0.0]):
        team = team_with(tmp_path, localization)
        out = tmp_path / f"ep_{localization is None}"
        episode = run_episode(world, team, GoTo(GOALS, 30), out, seed=7, max_time=40.0, disturbance="extreme")
        assert digests(out) == before
        assert not (out / "estimates.csv").exists() and episode["files"]["estimates"] is None
        assert episode["metrics"]["localization_error_max"] == {i: [0.0, 0.0, 0.0] for i in team.ids}


def read_estimates(folder: Path):
    with open(folder / "estimates.csv") as f:
        rows = list(csv.DictReader(f))
    return rows


@pytest.mark.parametrize("mode", ["extreme", "drift"])
def test_the_planner_sees_estimates_and_the_map_stays_certified(tmp_path, mode):
    """A frontier episode with localization [0.05, 0.05, 0.05] and lidar noise 0.02: the planner is given the
    estimates recorded in estimates.csv (not the true poses of trajectory.csv, but within the bound of them),
    every merged map it sees calls only true free cells free, free cells never turn non-free, and the
    metrics give the realized error (within the bound, and at it for ``extreme``)."""
    world = load_map(ROOMS)
    team = team_with(tmp_path, BOUND, noise=0.02)
    planner = Recording(get_planner("frontier"))
    out = tmp_path / "ep"
    episode = run_episode(world, team, planner, out, seed=2, max_time=40.0, localization=mode)
    assert episode["inputs"]["localization"] == mode and episode["files"]["estimates"] == "estimates.csv"
    obstacle = solid_cells(world.occ)
    for before, after in zip(planner.free, planner.free[1:]):
        assert not np.any(before & ~after)
    assert not any(np.any(free & obstacle) for free in planner.free)
    est = read_estimates(out)
    with open(out / "trajectory.csv") as f:
        traj = list(csv.DictReader(f))
    assert [(r["t"], r["robot"]) for r in est] == [(r["t"], r["robot"]) for r in traj]
    given = np.concatenate(planner.poses)
    recorded = np.array([[float(r[k]) for k in "xy"] + [float(r["theta"])] for r in est])
    assert np.allclose(given, recorded[: len(given)], atol=1e-6)
    truth = np.array([[float(r[k]) for k in "xy"] + [float(r["theta"])] for r in traj])
    err = np.abs(recorded - truth)
    err[:, 2] = np.abs(wrap_angle(recorded[:, 2] - truth[:, 2]))
    assert np.all(err <= BOUND + 2e-6) and np.mean(np.any(err > 1e-4, axis=1)) > 0.9
    realized = np.array(list(episode["metrics"]["localization_error_max"].values()))
    assert np.all(realized <= BOUND + 1e-9)
    if mode == "extreme":
        assert np.allclose(realized, BOUND)


@pytest.mark.long
def test_twenty_frontier_episodes_with_localization_error_keep_their_maps_certified(tmp_path):
    """20 seeds of the frontier baseline with localization [0.05, 0.05, 0.05] (extreme) and lidar noise 0.02
    on arena_rooms, 300 s: no merged map the planner ever sees calls a true obstacle free, and no known-free
    cell turns non-free."""
    world = load_map(ROOMS)
    obstacle = solid_cells(world.occ)
    team = team_with(tmp_path, BOUND, noise=0.02)
    for seed in range(20):
        planner = Recording(get_planner("frontier"))
        run_episode(world, team, planner, tmp_path / f"ep{seed}", seed=seed, max_time=300.0, localization="extreme")
        assert not any(np.any(free & obstacle) for free in planner.free), seed
        assert all(not np.any(a & ~b) for a, b in zip(planner.free, planner.free[1:])), seed


@pytest.mark.parametrize("ids, max_time", [(("R2", "R3"), 12.0),
                                           pytest.param(("R1", "R2", "R3"), 120.0, marks=pytest.mark.long)])
def test_a_symbolic_episode_runs_on_estimates(tmp_path, ids, max_time):
    """The symbolic planner with localization [0.03, 0.03, 0.03], rate [0.01, 0.01, 0.005] and
    --localization extreme (the omni pair 12 s; the paper team 120 s in the long run): it is given the
    estimates, every map it sees is certified, and on the true poses no robot touches anything and every pair
    keeps d_ij (infinity norm)."""
    world = load_map(ROOMS)
    team = team_with(tmp_path, [0.03, 0.03, 0.03], rate=[0.01, 0.01, 0.005], ids=ids)
    planner = Recording(get_planner("symbolic"))
    planner.deadline = None
    out = tmp_path / "ep"
    m = run_episode(world, team, planner, out, seed=0, max_time=max_time, localization="extreme")["metrics"]
    recorded = np.array([[float(r[k]) for k in "xy"] for r in read_estimates(out)])
    assert np.allclose(np.concatenate(planner.poses)[:, :2], recorded[: len(ids) * len(planner.poses)], atol=1e-6)
    assert not any(np.any(free & solid_cells(world.occ)) for free in planner.free)
    assert m["robot_obstacle_collisions"] == 0 and m["robot_robot_collisions"] == 0 and m["min_clearance_m"] >= 0
    assert m["min_separation_inf_m"] >= min(team.d_ij(a, b) for a in team.ids for b in team.ids if a != b) - 1e-9
    assert max(m["path_length_m"].values()) > 0.5


def test_cli_localization_option(tmp_path):
    """``simulate --localization drift`` records the mode and the estimates; the choices are the library's;
    a bad mode is refused with exit 2 naming the option."""
    assert tuple(simulate.params[[p.name for p in simulate.params].index("localization")].type.choices) == \
        LOCALIZATION_MODES
    team_with(tmp_path, [0.02, 0.02, 0.02])
    runner = CliRunner()
    args = ["simulate", str(ROOMS), "--team", str(tmp_path / "team.yaml"), "--planner", "frontier",
            "--max-time", "5", "-o", str(tmp_path / "ep")]
    result = runner.invoke(main, ["-q", *args, "--localization", "drift"])
    assert result.exit_code == 0, result.output
    episode = json.loads((tmp_path / "ep" / "episode.json").read_text())
    assert episode["inputs"]["localization"] == "drift" and (tmp_path / "ep" / "estimates.csv").is_file()
    bad = runner.invoke(main, ["-q", *args[:-1], str(tmp_path / "ep2"), "--localization", "gaussian"])
    assert bad.exit_code == 2 and "--localization" in bad.output and not (tmp_path / "ep2").exists()
