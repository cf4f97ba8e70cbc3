"""The exact sampled-data unicycle: reach and sweep boxes against sampled true arcs (models, verify_reach,
abstraction.successor_stencils), why the Euler map had to go, and the simulator driving arcs.

The true motion is written out here by hand, independently of both box codes: a differential drive that
holds (v, omega) for s seconds is at ``x + (v / omega) (sin(th + omega s) - sin th)``,
``y + (v / omega) (cos th - cos(th + omega s))`` (straight at omega = 0), and the disturbance of the step
enters as ``(s / tau) w``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.models import MODELS
from symexp_cli.robots.robot import load_robot
from symexp_cli.robots.team import load_team
from symexp_cli.sim.world import Simulator
from symexp_cli.symbolic import reach
from symexp_cli.symbolic.abstraction import successor_stencils
from symexp_cli.symbolic.grid import Grid
from symexp_cli.verify import reach as verify_reach

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "configs" / "robots" / "r1_unicycle.yaml"
R2 = ROOT / "configs" / "robots" / "r2_omni.yaml"
SAMPLES = 1_000_000


def true_arc(x, u, s, w, tau):
    """States ``(N, 3)`` at times ``s`` ``(N,)`` of the step (closed form, with ``(s / tau) w``)."""
    v, om, th = u[:, 0], u[:, 1], x[:, 2]
    turning = om != 0.0
    r = np.where(turning, v / np.where(turning, om, 1.0), 0.0)
    dx = np.where(turning, r * (np.sin(th + om * s) - np.sin(th)), s * v * np.cos(th))
    dy = np.where(turning, r * (np.cos(th) - np.cos(th + om * s)), s * v * np.sin(th))
    g = (s / tau)[:, None]
    return np.stack([x[:, 0] + dx, x[:, 1] + dy, th + om * s], axis=1) + g * w


def true_omni(x, u, s, w, tau):
    return x + s[:, None] * u + (s / tau)[:, None] * w


def samples(robot, count, seed, wide_omega=False):
    """Random cells (on a grid with headings over two periods), points in them (a tenth on the lower faces),
    inputs, disturbances (a twentieth at their bound) and times in [0, tau] (a tenth at tau)."""
    rng = np.random.default_rng(seed)
    n = robot.model.n
    shape = (80, 80) + ((63,) if n == 3 else ())
    lower = np.array([-4.0, -4.0] + ([-math.pi] if n == 3 else []))
    grid = Grid(lower=lower, eta=robot.eta, shape=shape, periodic=robot.periodic)
    cells = np.stack([rng.integers(0, s, count) for s in shape], axis=1)
    lo, hi = grid.cell_box(cells)
    if n == 3:  # headings beyond one period too: the interval code must not assume [-pi, pi)
        shift = 2 * math.pi * rng.integers(-1, 2, count)
        lo[:, 2] += shift
        hi[:, 2] += shift
    frac = rng.random((count, n))
    frac[: count // 10] = 0.0
    x = lo + frac * (hi - lo)
    inputs = robot.inputs
    u = inputs[rng.integers(0, len(inputs), count)]
    if wide_omega:  # turn rates up to 2 rad/s: large bulges, wide heading sweeps
        u = u * np.array([1.0, 18.0])
    w = (rng.random((count, n)) * 2 - 1) * robot.disturbance
    w[: count // 20] = np.sign(w[: count // 20]) * robot.disturbance
    s = rng.random(count) * robot.sampling_time
    s[-count // 10:] = robot.sampling_time
    return grid, lo, hi, x, u, w, s


def escapes(points, lo, hi):
    return int(((points < lo) | (points > hi)).any(axis=1).sum())


@pytest.mark.parametrize("method", ["interval", "growth_bound"])
def test_exact_arcs_never_escape_the_reach_boxes(method):
    """10^6 (cell, input, disturbance, point) samples of the exact arc at s = tau: 0 escapes from the
    model's reach box and from the cells the half-open rule gives it."""
    robot = load_robot(R1).with_overrides(disturbance=[0.01, 0.01, 0.004])
    grid, lo, hi, x, u, w, _ = samples(robot, SAMPLES, 7)
    tau = robot.sampling_time
    xn = true_arc(x, u, np.full(len(x), tau), w, tau)
    rlo, rhi = reach.reach_box(robot.model, lo, hi, u, tau, robot.disturbance, method)
    assert escapes(xn, rlo, rhi) == 0
    first, last = grid.box_to_cells(rlo, rhi)
    cell = np.floor((xn[:, :2] - grid.lower[:2]) / grid.eta[:2]).astype(np.int64)
    assert np.all(cell >= first[:, :2]) and np.all(cell <= last[:, :2])


@pytest.mark.parametrize("count", [SAMPLES // 10, pytest.param(SAMPLES, marks=pytest.mark.long)])
@pytest.mark.parametrize("wide_omega", [False, True])
def test_intermediate_arc_points_lie_in_the_sweep_box(wide_omega, count):
    """States along the arc, s uniform in [0, tau], disturbance (s / tau) w: 0 escapes from the model's and
    the verifier's sweep boxes; the verifier's reach box holds the end points too. 10^5 samples in `make
    test`, 10^6 in `make check-long` (the two sweep boxes cost about 30 s per 10^6 on one core)."""
    robot = load_robot(R1)
    _, lo, hi, x, u, w, s = samples(robot, count, 11, wide_omega)
    tau = robot.sampling_time
    xs = true_arc(x, u, s, w, tau)
    slo, shi = reach.sweep_box(robot.model, lo, hi, u, tau, robot.disturbance)
    assert escapes(xs, slo, shi) == 0
    vlo, vhi = verify_reach.sweep_box("unicycle", lo, hi, u, tau, robot.disturbance)
    assert escapes(xs, vlo, vhi) == 0
    end = true_arc(x, u, np.full(len(x), tau), w, tau)
    rlo, rhi = verify_reach.reach_box("unicycle", lo, hi, u, tau, robot.disturbance)
    assert escapes(end, rlo, rhi) == 0


def test_the_hull_of_cell_and_reach_box_misses_the_bulge_the_sweep_box_holds():
    """Why a sweep box: heading cell just below pi/2, turning left, the robot first moves right of its cell
    and back, and that x lies beyond both the cell and the reach box."""
    robot = load_robot(R1).with_overrides(disturbance=[0.0, 0.0, 0.0])
    m, tau = robot.model, robot.sampling_time
    eta = robot.eta
    lo = np.array([[0.0, 0.0, math.pi / 2 - 0.5 * eta[2]]])
    hi = lo + eta
    u = np.array([[0.22, 0.11]])
    x = np.array([[eta[0] * (1 - 1e-9), 0.0, lo[0, 2]]])
    s = np.linspace(0, tau, 2001)
    path = true_arc(np.repeat(x, len(s), 0), np.repeat(u, len(s), 0), s, np.zeros((len(s), 3)), tau)
    rlo, rhi = reach.reach_box(m, lo, hi, u, tau, robot.disturbance)
    hull_hi = np.maximum(hi, rhi)[0, 0]
    assert path[:, 0].max() > hull_hi + 1e-3          # a millimetre and more outside the hull
    slo, shi = reach.sweep_box(m, lo, hi, u, tau, robot.disturbance)
    assert path[:, 0].max() <= shi[0, 0]


@pytest.mark.parametrize("method", ["interval", "growth_bound"])
def test_the_euler_model_is_escaped_by_exact_arcs(method):
    """The paper's Euler map (kept as unicycle_euler): the real robot's arcs leave its reach boxes, by more
    than R1's disturbance bound. This is why R1's model is the exact arc."""
    robot = load_robot(R1)
    euler = MODELS["unicycle_euler"]()
    _, lo, hi, x, u, w, _ = samples(robot, 200_000, 3)
    tau = robot.sampling_time
    xn = true_arc(x, u, np.full(len(x), tau), w, tau)
    rlo, rhi = reach.reach_box(euler, lo, hi, u, tau, robot.disturbance, method)
    assert escapes(xn, rlo, rhi) > 100
    worst = np.maximum(rlo - xn, xn - rhi)[:, :2].max()
    assert worst > robot.disturbance[0]
    # and the same boxes for the Euler map itself hold (the test can tell the two apart)
    xe = euler.post(x, u, tau) + w
    assert escapes(xe, rlo, rhi) == 0


def test_verify_reach_holds_the_omni_and_euler_motions():
    robot = load_robot(R2)
    _, lo, hi, x, u, w, s = samples(robot, 200_000, 5)
    tau = robot.sampling_time
    xs = true_omni(x, u, s, w, tau)
    assert escapes(xs, *verify_reach.sweep_box("omni", lo, hi, u, tau, robot.disturbance)) == 0
    end = true_omni(x, u, np.full(len(x), tau), w, tau)
    assert escapes(end, *verify_reach.reach_box("omni", lo, hi, u, tau, robot.disturbance)) == 0
    r1 = load_robot(R1)
    _, lo, hi, x, u, w, s = samples(r1, 200_000, 6)
    th = x[:, 2]
    step = np.stack([tau * u[:, 0] * np.cos(th), tau * u[:, 0] * np.sin(th), tau * u[:, 1]], axis=1)
    straight = x + (s / tau)[:, None] * (step + w)
    assert escapes(straight, *verify_reach.sweep_box("unicycle_euler", lo, hi, u, tau, r1.disturbance)) == 0


def test_stencil_check_offsets_cover_every_cell_the_arc_passes():
    """Sampled arcs from cells of the origin column: every intermediate position's cell offset lies in the
    stencil's check box, every end cell in its successor box."""
    robot = load_robot(R1)
    grid = Grid(lower=np.array([0.0, 0.0, -math.pi]), eta=robot.eta, shape=(40, 40, 63), periodic=robot.periodic)
    inputs = robot.inputs
    st = successor_stencils(robot, grid, inputs, intersample=True)
    rng = np.random.default_rng(2)
    count = 400_000
    k = rng.integers(0, 63, count)
    ui = rng.integers(0, len(inputs), count)
    x = np.stack([rng.random(count) * grid.eta[0], rng.random(count) * grid.eta[1],
                  -math.pi + (k + rng.random(count)) * grid.eta[2]], axis=1)
    w = (rng.random((count, 3)) * 2 - 1) * robot.disturbance
    s = rng.random(count) * robot.sampling_time
    tau = robot.sampling_time
    off = np.floor(true_arc(x, inputs[ui], s, w, tau)[:, :2] / grid.eta[:2]).astype(np.int64)
    check = st.check[k, ui]
    assert np.all(off[:, 0] >= check[:, 0]) and np.all(off[:, 0] <= check[:, 1])
    assert np.all(off[:, 1] >= check[:, 2]) and np.all(off[:, 1] <= check[:, 3])
    end = np.floor(true_arc(x, inputs[ui], np.full(count, tau), w, tau)[:, :2] / grid.eta[:2]).astype(np.int64)
    succ = st.succ[k, ui]
    assert np.all(end[:, 0] >= succ[:, 0]) and np.all(end[:, 0] <= succ[:, 1])
    assert np.all(end[:, 1] >= succ[:, 2]) and np.all(end[:, 1] <= succ[:, 3])
    # the check box holds the successor box and the source cell
    assert np.all(st.check[..., 0] <= np.minimum(st.succ[..., 0], 0))
    assert np.all(st.check[..., 3] >= np.maximum(st.succ[..., 3], 0))


# ------------------------------------------------------------------------------------------- simulator
def _world(res=0.01, size=3.0, blocks=()):
    n = int(round(size / res))
    occ = np.zeros((n, n), dtype=np.int8)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1
    for x0, x1, y0, y1 in blocks:
        occ[int(y0 / res):int(y1 / res), int(x0 / res):int(x1 / res)] = 1
    return OccupancyMap(occ, res, (0.0, 0.0))


def _team(tmp_path, start, omega_max=0.11, disturbance=(0.0, 0.0, 0.0)):
    data = yaml.safe_load(R1.read_text())
    data["disturbance"] = list(disturbance)
    data["inputs"]["omega"] = {"min": -omega_max, "max": omega_max, "step": omega_max}
    (tmp_path / "r1.yaml").write_text(yaml.safe_dump(data))
    (tmp_path / "team.yaml").write_text(yaml.safe_dump({"robots": [{"id": "R1", "robot": "r1.yaml",
                                                                    "start": list(start)}]}))
    return load_team(tmp_path / "team.yaml")


def test_simulator_drives_the_exact_arc_and_keeps_a_resting_robot_still(tmp_path):
    team = _team(tmp_path, [1.0, 1.0, 0.3], disturbance=(0.005, 0.005, 0.002))
    rng = np.random.default_rng(0)
    sim = Simulator(_world(), team, None, rng, rng, disturbance="extreme")
    u = np.array([0.22, 0.11])
    start = sim.poses[0].copy()
    sim.step([u])
    w = sim.step_w[0]
    assert np.all(np.abs(w) == np.array([0.005, 0.005, 0.002]))
    expect = true_arc(start[None, :], u[None, :], np.array([1.0]), w[None, :], 1.0)[0]
    assert np.allclose(sim.poses[0], expect, atol=1e-12)
    euler = start[:2] + np.array([math.cos(0.3), math.sin(0.3)]) * 0.22 + w[:2]
    assert np.abs(sim.poses[0, :2] - euler).max() > 0.005   # not the Euler end point
    rest = sim.poses[0].copy()
    for _ in range(5):
        sim.step([np.zeros(2)])
    assert np.array_equal(sim.poses[0], rest)


def test_simulator_checks_contact_along_the_arc_not_the_chord(tmp_path):
    """A fast turn (omega 2 rad/s) bulges 5 cm off its chord: an obstacle beside the chord, clear of both
    end points and of the chord itself, stops the robot."""
    team = _team(tmp_path, [1.0, 1.0, 0.0], omega_max=2.0)
    u = np.array([0.22, 2.0])
    start = np.array([[1.0, 1.0, 0.0]])
    s = np.linspace(0, 1, 2001)
    path = true_arc(np.repeat(start, len(s), 0), np.repeat(u[None, :], len(s), 0), s, np.zeros((len(s), 3)), 1.0)
    mid = path[len(s) // 2, :2]                           # the point of the arc farthest from its chord
    centre = np.array([1.0, 1.0 + 0.22 / 2.0])            # the arc's circle (radius v / omega = 0.11)
    normal = (mid - centre) / np.linalg.norm(mid - centre)
    r = 0.113
    spot = mid + normal * (r - 0.01)                      # 1 cm inside the footprint at mid-step
    world = _world(blocks=[(spot[0] - 0.005, spot[0] + 0.005, spot[1] - 0.005, spot[1] + 0.005)])
    chord = np.linspace(path[0, :2], path[-1, :2], 2001)
    from symexp_cli.maps.raster import distance_to_obstacles
    from symexp_cli.sim.sensing import solid_cells

    obstacle = solid_cells(world.occ)
    assert distance_to_obstacles(obstacle, world.resolution, world.origin, chord).min() > r  # chord is clear
    assert distance_to_obstacles(obstacle, world.resolution, world.origin, path[:, :2]).min() < r
    rng = np.random.default_rng(0)
    sim = Simulator(world, team, None, rng, rng)
    out = sim.step([u])
    assert out.blocked_obstacle[0] and out.obstacle_events == [0]
    assert distance_to_obstacles(obstacle, world.resolution, world.origin, sim.poses[:, :2])[0] >= r - 1e-9
    assert out.min_clearance[0] > -1e-6


def test_the_sweep_box_keeps_faces_the_robot_moves_away_from():
    """Tightness (soundness is sampled above): the disturbance is bounded inside the motion, so a robot
    driving away from a face faster than the disturbance pushes does not reach over it; only about 2% of
    R1's stencils check cells beyond the hull of the cell and the successor box (the arc's real bulges)."""
    robot = load_robot(R1)
    grid = Grid(lower=np.array([0.0, 0.0, -math.pi]), eta=robot.eta, shape=(40, 40, 63), periodic=robot.periodic)
    st = successor_stencils(robot, grid, robot.inputs, intersample=True)
    s, c = st.succ, st.check
    hull = np.stack([np.minimum(s[..., 0], 0), np.maximum(s[..., 1], 0),
                     np.minimum(s[..., 2], 0), np.maximum(s[..., 3], 0)], axis=-1)
    assert np.all(c[..., [0, 2]] <= hull[..., [0, 2]]) and np.all(c[..., [1, 3]] >= hull[..., [1, 3]])
    assert (c != hull).any(axis=-1).mean() < 0.05
    # reversing at full speed, heading cell around 0: nothing ahead of the cell is checked
    k = int(np.floor((0.0 + math.pi) / grid.eta[2]))
    u = int(np.argmin(np.abs(robot.inputs[:, 0] + 0.22) + np.abs(robot.inputs[:, 1])))
    assert c[k, u, 1] == 0 and c[k, u, 0] < 0
