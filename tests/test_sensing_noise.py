"""Lidar range noise (symexp_cli.sensing, the robot file's ``sensor.noise``): the map update never frees a true
obstacle cell for any error within the bound, hits are still marked, and episodes with noisy lidar stay safe.

The independent check is the true map itself: every cell a robot's own map calls free must be free in the
ground truth.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from symexp_cli.errors import InputError
from symexp_cli.experiments.planners import get_planner
from symexp_cli.maps.map_files import load_map
from symexp_cli.robots.robot import SensorConfig, load_robot
from symexp_cli.robots.team import load_team
from symexp_cli.sim.episode import run_episode
from symexp_cli.sim.sensing import beam_angles, cast_rays, measure, scan, solid_cells, update_map

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"


@pytest.fixture(scope="module")
def rooms():
    return load_map(ROOMS)


def free_poses(world, count, rng, margin=0.15):
    """Random poses whose position is at least ``margin`` from every obstacle cell (in the free space)."""
    from scipy import ndimage

    free = np.asarray(world.occ) == 0
    dist = ndimage.distance_transform_edt(free) * world.resolution
    rows, cols = np.nonzero(dist > margin)
    pick = rng.integers(0, len(rows), count)
    x = world.origin[0] + (cols[pick] + rng.random(count)) * world.resolution
    y = world.origin[1] + (rows[pick] + rng.random(count)) * world.resolution
    return np.stack([x, y, rng.uniform(-math.pi, math.pi, count)], axis=1)


@pytest.mark.parametrize("sensor", [
    SensorConfig(range=3.0, beams=360, noise=0.05),
    SensorConfig(range=3.0, beams=360, noise=0.06, noise_model="gaussian", noise_std=0.03),
    SensorConfig(range=8.0, beams=720, noise=0.02),
])
def test_noisy_scans_never_free_a_true_obstacle_cell(rooms, sensor):
    """300 scans from random poses, each applied to a fresh map and to one accumulated map: no cell that is
    occupied or unknown in the true map is ever marked free."""
    rng = np.random.default_rng(5)
    truth = np.asarray(rooms.occ)
    obstacle = solid_cells(truth)
    accumulated = np.full(truth.shape, -1, dtype=np.int8)
    for pose in free_poses(rooms, 300, rng):
        fresh = np.full(truth.shape, -1, dtype=np.int8)
        for own in (fresh, accumulated):
            scan(truth, obstacle, own, rooms.resolution, rooms.origin, pose, sensor, rng)
        assert not np.any((fresh == 0) & obstacle)
    assert not np.any((accumulated == 0) & obstacle)
    assert (accumulated == 0).sum() > 0.5 * (truth == 0).sum()   # and it still maps most of the free space


def test_ignoring_the_bound_frees_wall_cells(rooms):
    """Why the bound matters: the same noisy readings applied as if exact (bound 0) free true wall cells."""
    rng = np.random.default_rng(6)
    truth = np.asarray(rooms.occ)
    obstacle = solid_cells(truth)
    naive = np.full(truth.shape, -1, dtype=np.int8)
    sound = naive.copy()
    for pose in free_poses(rooms, 100, rng):
        true = cast_rays(truth, rooms.resolution, rooms.origin, pose, 360, 8.0, obstacle=obstacle)
        ranges, hits = measure(true, 0.05, 8.0, rng)
        update_map(naive, rooms.resolution, rooms.origin, pose, ranges, hits, noise=0.0)
        update_map(sound, rooms.resolution, rooms.origin, pose, ranges, hits, noise=0.05)
    assert np.any((naive == 0) & obstacle)
    assert not np.any((sound == 0) & obstacle)


@pytest.mark.parametrize("noise_model, std", [("uniform", 0.0), ("gaussian", 0.02)])
def test_every_true_hit_cell_is_marked_occupied(rooms, noise_model, std):
    """The reflecting cell of every hit beam (found from the true range) is occupied after one scan on a
    fresh map, and every measured error lies within the bound."""
    rng = np.random.default_rng(8)
    truth = np.asarray(rooms.occ)
    obstacle = solid_cells(truth)
    bound = 0.04
    for pose in free_poses(rooms, 40, rng):
        own = np.full(truth.shape, -1, dtype=np.int8)
        true = cast_rays(truth, rooms.resolution, rooms.origin, pose, 360, 8.0, obstacle=obstacle)
        ranges, hits = measure(true, bound, 8.0, rng, noise_model, std)
        assert np.all(np.abs(ranges[hits] - true[hits]) <= bound + 1e-12)
        update_map(own, rooms.resolution, rooms.origin, pose, ranges, hits, noise=bound)
        angles = beam_angles(pose[2], 360)
        for k in np.nonzero(hits & (true > 1e-6))[0]:
            point = pose[:2] + (true[k] + 1e-7) * np.array([math.cos(angles[k]), math.sin(angles[k])])
            r, c = rooms.cell_of(point[0:1], point[1:2])
            assert obstacle[r[0], c[0]] and own[r[0], c[0]] == 1


def _robot_yaml(tmp_path, sensor_noise):
    data = yaml.safe_load((ROBOTS / "r1_unicycle.yaml").read_text())
    data["sensor"] = {"range": 8.0, "beams": 360, "noise": sensor_noise}
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_noise_model_is_explicit_and_validated(tmp_path):
    assert load_robot(_robot_yaml(tmp_path, 0.02)).sensor == SensorConfig(8.0, 360, 0.02, "uniform", 0.0)
    g = load_robot(_robot_yaml(tmp_path, {"model": "gaussian", "std": 0.01, "bound": 0.03})).sensor
    assert (g.noise, g.noise_model, g.noise_std) == (0.03, "gaussian", 0.01)
    for bad, key in [({"model": "gaussian", "std": 0.01}, "sensor.noise.bound"),
                     ({"model": "gaussian", "bound": 0.03}, "sensor.noise.std"),
                     ({"model": "laplace", "bound": 0.03}, "sensor.noise.model"),
                     ({"model": "uniform", "bound": 0.03, "std": 0.01}, "sensor.noise.std"),
                     ({"bound": 0.03, "sigma": 1}, "sensor.noise"),
                     (-0.01, "sensor.noise"), (9.0, "sensor.noise")]:
        path = _robot_yaml(tmp_path, bad)
        with pytest.raises(InputError) as err:
            load_robot(path)
        assert key in str(err.value) and str(path) in str(err.value)


# ------------------------------------------------------------------------------------------------ episodes
def noisy_team(tmp_path, noise):
    robots = []
    for rid, name, start in (("R1", "r1_unicycle", [1.0, 1.0, 0.0]), ("R2", "r2_omni", [3.0, 1.0]),
                             ("R3", "r3_omni", [3.0, 3.0])):
        data = yaml.safe_load((ROBOTS / f"{name}.yaml").read_text())
        data["sensor"]["noise"] = noise
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(data))
        robots.append({"id": rid, "robot": f"{name}.yaml", "start": start})
    (tmp_path / "team.yaml").write_text(yaml.safe_dump({"robots": robots}))
    return load_team(tmp_path / "team.yaml")


def _final_free_is_true_free(world, episode_dir):
    final = np.asarray(load_map(episode_dir / "final_map.yaml").occ)
    return not np.any((final == 0) & (np.asarray(world.occ) != 0))


@pytest.mark.parametrize("seeds", [range(3), pytest.param(range(3, 20), marks=pytest.mark.long)],
                         ids=["seeds0-2", "seeds3-19"])
def test_twenty_frontier_episodes_with_noisy_lidar_never_touch_an_obstacle(rooms, tmp_path, seeds):
    """The frontier baseline with lidar noise 0.02 m, 20 seeds (3 in `make test`, the other 17 in `make
    check-long`): no robot-obstacle contact, the footprint never enters an obstacle, and no merged map ever
    calls a true obstacle cell free. (Robot-robot contacts are the baseline's own: it has no separation
    guarantee, with or without noise.)"""
    team = noisy_team(tmp_path, 0.02)
    for seed in seeds:
        out = tmp_path / f"frontier{seed}"
        metrics = run_episode(rooms, team, get_planner("frontier"), out, seed=seed, max_time=600.0)["metrics"]
        assert metrics["robot_obstacle_collisions"] == 0, seed
        assert metrics["min_clearance_m"] >= -1e-9, seed
        assert _final_free_is_true_free(rooms, out), seed


@pytest.mark.parametrize("noise, disturbance, seed, max_time", [
    (0.02, "uniform", 0, 30.0), (0.0, "extreme", 1, 30.0),
    pytest.param(0.02, "uniform", 0, 900.0, marks=pytest.mark.long),
    pytest.param(0.0, "extreme", 1, 900.0, marks=pytest.mark.long)])
def test_symbolic_episodes_with_arcs_and_noise_are_safe(rooms, tmp_path, noise, disturbance, seed, max_time):
    """The symbolic planner on the exact-arc R1 and noisy lidar or extreme disturbances (a short sample of
    the statistics; the whole episodes under ``make check-long``): no contact of either kind and every pair at
    least d_ij apart (infinity norm)."""
    team = noisy_team(tmp_path, noise)
    out = tmp_path / "symbolic"
    episode = run_episode(rooms, team, get_planner("symbolic"), out, seed=seed, max_time=max_time,
                          disturbance=disturbance)
    m = episode["metrics"]
    assert m["robot_obstacle_collisions"] == 0 and m["robot_robot_collisions"] == 0
    assert m["min_clearance_m"] >= 0.0
    d_min = min(team.d_ij(a, b) for a in team.ids for b in team.ids if a != b)
    assert m["min_separation_inf_m"] >= d_min - 1e-9
    assert _final_free_is_true_free(rooms, out)
