"""Robot models: soundness of the reach over-approximations by sampling the real dynamics, and config errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from symexp_cli.errors import InputError
from symexp_cli.robots.robot import load_robot
from symexp_cli.symbolic.grid import Grid
from symexp_cli.symbolic.reach import cos_range, reach_box, sin_range

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = {name: ROOT / "configs" / "robots" / f"{name}.yaml" for name in ("r1_unicycle", "r2_omni")}
SAMPLES = 1_000_000


def _robot(name, **overrides):
    robot = load_robot(ROBOTS[name])
    return robot.with_overrides(**overrides) if overrides else robot


def _true_successor(robot, x, u, w):
    """The real dynamics written out by hand (not the model class): the exact arc of a differential drive
    that holds (v, omega) for tau, integrated in closed form (x + (v / omega) (sin(th + omega tau) - sin th),
    a straight line at omega = 0), plus w; for the omni robot x + tau u + w."""
    tau = robot.sampling_time
    if robot.model.name == "unicycle":
        v, om, th = u[:, 0], u[:, 1], x[:, 2]
        turning = om != 0.0
        r = np.where(turning, v / np.where(turning, om, 1.0), 0.0)
        dx = np.where(turning, r * (np.sin(th + om * tau) - np.sin(th)), tau * v * np.cos(th))
        dy = np.where(turning, r * (np.cos(th) - np.cos(th + om * tau)), tau * v * np.sin(th))
        return np.stack([x[:, 0] + dx + w[:, 0], x[:, 1] + dy + w[:, 1], th + om * tau + w[:, 2]], axis=1)
    return x + tau * u + w


@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("method", ["interval", "growth_bound"])
def test_reach_box_contains_every_sampled_successor(name, method):
    """10^6 random (cell, input, disturbance, point) samples of the true dynamics (exact arcs for R1): every
    successor lies in the reach box and in the cells the half-open rule assigns to it. Zero escapes."""
    robot = _robot(name, disturbance=np.full(2 if name != "r1_unicycle" else 3, 0.01))
    rng = np.random.default_rng(1234)
    n = robot.model.n
    shape = (80, 80) + ((63,) if n == 3 else ())
    lower = np.array([-4.0, -4.0] + ([-math.pi] if n == 3 else []))
    grid = Grid(lower=lower, eta=robot.eta, shape=shape, periodic=robot.periodic)
    cells = np.stack([rng.integers(0, s, SAMPLES) for s in shape], axis=1)
    lo, hi = grid.cell_box(cells)
    # points anywhere in the half-open cell, a tenth of them exactly on its closed lower faces
    frac = rng.random((SAMPLES, n))
    frac[: SAMPLES // 10] = 0.0
    x = lo + frac * (hi - lo)
    inputs = robot.inputs
    u = inputs[rng.integers(0, len(inputs), SAMPLES)]
    w = (rng.random((SAMPLES, n)) * 2 - 1) * robot.disturbance
    w[: SAMPLES // 20] = np.sign(w[: SAMPLES // 20]) * robot.disturbance  # disturbances at their bound
    rlo, rhi = reach_box(robot.model, lo, hi, u, robot.sampling_time, robot.disturbance, method)
    xn = _true_successor(robot, x, u, w)
    assert np.all(xn >= rlo) and np.all(xn <= rhi), "a sampled successor escaped its reach box"
    first, last = grid.box_to_cells(rlo, rhi)
    succ_cell = np.floor((xn - grid.lower) / grid.eta).astype(np.int64)
    assert np.all(succ_cell >= first) and np.all(succ_cell <= last), "a successor's cell is not covered"


def test_interval_is_tighter_than_growth_bound():
    robot = _robot("r1_unicycle")
    lo = np.array([[0.0, 0.0, 0.3]])
    hi = lo + robot.eta
    u = np.array([[0.22, 0.05]])
    ilo, ihi = reach_box(robot.model, lo, hi, u, 1.0, robot.disturbance, "interval")
    glo, ghi = reach_box(robot.model, lo, hi, u, 1.0, robot.disturbance, "growth_bound")
    assert np.all(ilo >= glo - 1e-12) and np.all(ihi <= ghi + 1e-12)
    assert np.any(ihi - ilo < ghi - glo - 1e-6)


@settings(max_examples=300, deadline=None)
@given(st.floats(-20, 20), st.floats(0, 7))
def test_cos_and_sin_ranges_are_exact(a, width):
    t = np.linspace(a, a + width, 20001)
    for fn, ref in ((cos_range, np.cos), (sin_range, np.sin)):
        lo, hi = fn(np.array([a]), np.array([a + width]))
        vals = ref(t)
        assert lo[0] <= vals.min() + 1e-12 and hi[0] >= vals.max() - 1e-12
        assert lo[0] >= vals.min() - 1e-6 and hi[0] <= vals.max() + 1e-6  # and tight


def test_paper_input_grids():
    r1 = _robot("r1_unicycle")
    assert r1.inputs.shape == (23 * 23, 2)
    assert np.isclose(r1.input_axes[0].min(), -0.22) and np.isclose(r1.input_axes[1].max(), 0.11)
    assert np.any(np.all(r1.inputs == 0.0, axis=1))
    r2 = _robot("r2_omni")
    assert r2.inputs.shape == (23 * 23, 2) and r2.model.n == 2
    assert math.isclose(r1.eta[2] * 63, 2 * math.pi)


@pytest.mark.parametrize("mutation, key", [
    (lambda d: d.pop("radius"), "radius"),
    (lambda d: d.update(model="tank"), "model"),
    (lambda d: d.update(eta=[0.1, 0.1, 0.1]), "eta"),          # does not divide 2*pi
    (lambda d: d.update(eta=[0.1, -0.1, 0.0997331]), "eta"),
    (lambda d: d["inputs"].pop("omega"), "inputs.omega"),
    (lambda d: d["inputs"]["v"].update(step=0.03), "inputs.v"),
    (lambda d: d.update(sampling_time="fast"), "sampling_time"),
    (lambda d: d.update(reach="exact"), "reach"),
    (lambda d: d.update(disturbance=[0.1, 0.1]), "disturbance"),
])
def test_config_errors_name_file_and_key(tmp_path, mutation, key):
    data = yaml.safe_load(ROBOTS["r1_unicycle"].read_text())
    mutation(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and key in str(err.value)
