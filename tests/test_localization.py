"""Controllers for robots that act on a pose estimate within a bound of the true pose (issue 22): the robust
abstraction sampled against the true dynamics, the verifier's checks of the error bound and of the grid.

The true motion is the closed form of tests/test_arc_model.py (``true_arc``), independent of both box codes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.fileio import write_npz
from symexp_cli.formats.controller_file import Controller
from symexp_cli.maps.map_files import load_map
from symexp_cli.robots.robot import load_robot, robot_config_from_dict
from symexp_cli.symbolic.abstraction import successor_stencils
from symexp_cli.symbolic.controller_files import controller_arrays
from symexp_cli.symbolic.grid import Grid, grid_for_robot
from symexp_cli.symbolic.synthesis import synthesize
from symexp_cli.verify.controller import Specification, verify_controller

from test_arc_model import true_arc

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "configs" / "robots" / "r1_unicycle.yaml"
R2 = ROOT / "configs" / "robots" / "r2_omni.yaml"
BLOCKS = ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"
ERROR = [0.05, 0.05, 0.05]


def with_error(path, error=ERROR, **changes):
    data = yaml.safe_load(Path(path).read_text())
    data["localization"] = list(error)
    data.update(changes)
    return robot_config_from_dict(data, path)


def _cells_of(points, grid):
    return np.floor((points[:, :2] - grid.lower[:2]) / grid.eta[:2]).astype(np.int64)


def _in_range(off, lo, hi):
    return (off >= lo) & (off <= hi)


RATE = [0.01, 0.01, 0.005]  # a smooth localizer: m/s, m/s, rad/s


@pytest.mark.parametrize("count", [100_000, pytest.param(1_000_000, marks=pytest.mark.long)])
@pytest.mark.parametrize("robot_file,rate", [(R1, None), (R2, None), (R1, RATE)])
def test_robust_stencils_hold_every_true_state_within_the_error_of_the_estimate(robot_file, rate, count):
    """The controller knows only the estimate's cell. For random estimates in a cell, true states within the
    error box of them (a tenth at the box's corners), inputs, disturbances and next estimates within the error
    of the next true state (and, for a rate-bounded localizer, within the rate of the current error): the next
    estimate's cell lies in the stencil's successor box, and every true position of the step (start, between
    the samples, end) in its check box. 0 escapes."""
    robot = with_error(robot_file, **({} if rate is None else {"localization_rate": rate}))
    n = robot.model.n
    e = np.asarray(robot.localization_error)
    shape = (40, 40) + ((63,) if n == 3 else ())
    lower = np.array([0.0, 0.0] + ([-math.pi] if n == 3 else []))
    grid = Grid(lower=lower, eta=robot.eta, shape=shape, periodic=robot.periodic)
    inputs = robot.inputs
    st = successor_stencils(robot, grid, inputs, intersample=True)
    rng = np.random.default_rng(22)
    k = rng.integers(0, shape[2], count) if n == 3 else np.zeros(count, dtype=np.int64)
    ui = rng.integers(0, len(inputs), count)
    estimate = np.stack([rng.random(count) * grid.eta[0], rng.random(count) * grid.eta[1]]
                        + ([-math.pi + (k + rng.random(count)) * grid.eta[2]] if n == 3 else []), axis=1)

    def error(m):
        err = (rng.random((m, n)) * 2 - 1) * e
        err[: m // 10] = np.sign(err[: m // 10]) * e
        return err

    err = error(count)
    true = estimate - err
    w = (rng.random((count, n)) * 2 - 1) * robot.disturbance
    u = inputs[ui]
    tau = robot.sampling_time
    s = rng.random(count) * tau
    if n == 3:
        between, end = true_arc(true, u, s, w, tau), true_arc(true, u, np.full(count, tau), w, tau)
    else:
        between = true + s[:, None] * u + (s / tau)[:, None] * w
        end = true + tau * u + w
    if rate is None:
        next_err = error(count)
    else:  # the error moves by at most its rate, within its bound (a tenth at the largest change)
        step = robot.localization_step
        change = (rng.random((count, n)) * 2 - 1) * step
        change[: count // 10] = np.sign(change[: count // 10]) * step
        next_err = np.clip(err + change, -e, e)
    next_estimate = end + next_err

    succ, check = st.succ[k, ui], st.check[k, ui]
    off = _cells_of(next_estimate, grid)
    ok = _in_range(off[:, 0], succ[:, 0], succ[:, 1]) & _in_range(off[:, 1], succ[:, 2], succ[:, 3])
    if n == 3:
        h = np.floor((next_estimate[:, 2] + math.pi) / grid.eta[2]).astype(np.int64)
        dk = (h - k - succ[:, 4]) % shape[2]
        ok &= dk <= (succ[:, 5] - succ[:, 4])
    assert int((~ok).sum()) == 0
    for points in (true, between, end):
        off = _cells_of(points, grid)
        inside = _in_range(off[:, 0], check[:, 0], check[:, 1]) & _in_range(off[:, 1], check[:, 2], check[:, 3])
        assert int((~inside).sum()) == 0
    # the error is not vacuous: exact-pose stencils miss some of these next estimates
    exact = successor_stencils(load_robot(robot_file), grid, inputs, intersample=True).succ[k, ui]
    off = _cells_of(next_estimate, grid)
    missed = ~(_in_range(off[:, 0], exact[:, 0], exact[:, 1]) & _in_range(off[:, 1], exact[:, 2], exact[:, 3]))
    assert missed.sum() > (count // 100 if rate is None else 0)


def test_a_rate_bound_lets_the_unicycle_turn_with_a_heading_error():
    """R1 turns at most 0.11 rad per step, one heading cell and 0.01 rad: with an error that may jump by
    2 x 0.05 rad from one sample to the next no turn makes certain progress and the winning domain collapses
    to the target's neighbourhood; with the error's rate bounded (0.005 rad/s) it is nearly as large as
    without an error."""
    blocks = load_map(BLOCKS)
    target = (5.0, 5.6, 0.4, 1.0)
    robot = load_robot(R1)
    grid = grid_for_robot(robot, np.array([4.0, 0.1]), np.array([5.9, 2.0]), margin=0.0)  # beside the target
    free = synthesize(blocks, robot, target, grid=grid)
    jumpy = synthesize(blocks, with_error(R1), target, grid=grid)
    smooth = synthesize(blocks, with_error(R1, localization_rate=RATE), target, grid=grid)
    n_free, n_jumpy, n_smooth = ((c.value >= 0).sum() for c in (free, jumpy, smooth))
    assert jumpy.value.max() <= 2 and n_jumpy < 0.15 * n_free  # the target and a step around it, no more
    assert n_smooth > 0.8 * n_free and smooth.value.max() > 30
    user = with_error(R1)  # a robot file without the rate: the smooth controller assumes too much
    verdict = verify_controller(Controller(controller_arrays(smooth)), blocks, spec=Specification(user, target))
    assert not verdict.ok and "changes by at most" in verdict.message
    assert verify_controller(Controller(controller_arrays(smooth)), blocks,
                             spec=Specification(with_error(R1, localization_rate=RATE), target)).ok


def test_zero_error_gives_exactly_the_stencils_of_a_robot_without_one():
    robot = load_robot(R1)
    grid = Grid(lower=np.array([0.0, 0.0, -math.pi]), eta=robot.eta, shape=(10, 10, 63), periodic=robot.periodic)
    a = successor_stencils(robot, grid, robot.inputs)
    b = successor_stencils(with_error(R1, [0.0, 0.0, 0.0]), grid, robot.inputs)
    assert np.array_equal(a.succ, b.succ) and np.array_equal(a.check, b.check)


TARGET = (4.6, 5.6, 0.4, 1.4)


@pytest.fixture(scope="module")
def blocks():
    return load_map(BLOCKS)


@pytest.fixture(scope="module")
def robust(blocks):
    return synthesize(blocks, with_error(R2), TARGET)


@pytest.fixture(scope="module")
def exact(blocks):
    return synthesize(blocks, load_robot(R2), TARGET)


def test_a_controller_is_certified_for_the_error_it_was_made_for(blocks, robust, exact):
    """verify --robot certifies a controller against the error bound of the user's robot file: one made with
    the bound passes, and for a robot with a smaller bound too; one made without it is rejected."""
    assert (robust.value >= 0).sum() > 0 and (robust.value >= 0).sum() < (exact.value >= 0).sum()
    user = with_error(R2)
    assert verify_controller(Controller(controller_arrays(robust)), blocks, spec=Specification(user, TARGET)).ok
    assert verify_controller(Controller(controller_arrays(robust)), blocks,
                             spec=Specification(load_robot(R2), TARGET)).ok
    verdict = verify_controller(Controller(controller_arrays(exact)), blocks, spec=Specification(user, TARGET))
    assert not verdict.ok and "localization error bound" in verdict.message


def test_the_verifier_rejects_a_controller_that_only_holds_without_the_error(blocks, exact):
    """A controller made for exact poses, relabelled as if made for the error bound: the verifier's own
    grown-cell checks find the cell whose true states (or next estimates) it does not hold."""
    arrays = controller_arrays(exact)
    arrays["model"] = np.array(with_error(R2).to_json())
    verdict = verify_controller(Controller(arrays), blocks)
    assert not verdict.ok and verdict.counterexample is not None


def test_the_robust_controller_drives_the_true_robot_to_the_target_on_estimates(blocks, robust):
    """Closed loop on the true dynamics with estimates at the error bound (random corners, re-drawn every
    step): the input is looked up for the estimate, the true robot never meets an obstacle cell of the
    inflated map and ends with its true position in the target, within the start value's number of steps."""
    robot = with_error(R2)
    e = robot.localization_error
    ctrl = Controller(controller_arrays(robust))
    occ = np.asarray(blocks.occ)
    res = blocks.resolution
    rng = np.random.default_rng(5)
    domain = np.argwhere(robust.value > 3)
    starts = domain[rng.choice(len(domain), 20, replace=False)]
    for cell in starts:
        lo, hi = robust.grid.cell_box(cell[None, :])
        estimate = lo[0] + rng.random(2) * (hi[0] - lo[0])
        true = estimate + rng.choice([-1.0, 1.0], 2) * e * rng.random(2)
        steps = ctrl.value(estimate)
        for _ in range(steps):
            u = ctrl.input(estimate)
            if u is None:
                break
            w = rng.choice([-1.0, 1.0], 2) * robot.disturbance
            for g in np.linspace(0, 1, 11):  # the straight motion, footprint box clear of true obstacles
                p = true + g * (u * robot.sampling_time + w)
                r0, r1 = int((p[1] - robot.radius) // res), int((p[1] + robot.radius) // res)
                c0, c1 = int((p[0] - robot.radius) // res), int((p[0] + robot.radius) // res)
                assert not occ[r0:r1 + 1, c0:c1 + 1].any()
            true = true + u * robot.sampling_time + w
            estimate = true + rng.choice([-1.0, 1.0], 2) * e
        x0, x1, y0, y1 = TARGET
        assert x0 <= true[0] <= x1 and y0 <= true[1] <= y1


def _covering_62_of_63(blocks):
    """A controller whose heading grid has 62 cells of 2 pi / 63, marked periodic: the band of headings in
    [pi - 2 pi / 63, pi) is in no cell (issue 22 item 3)."""
    robot = load_robot(R1)
    grid = Grid(lower=np.array([0.0, 0.0, -math.pi]), eta=robot.eta, shape=(120, 120, 62), periodic=robot.periodic)
    return synthesize(blocks, robot, (5.0, 5.6, 0.4, 1.0), grid=grid)


def test_the_verifier_rejects_a_periodic_grid_that_does_not_cover_the_period(blocks, tmp_path):
    ctrl = _covering_62_of_63(blocks)
    verdict = verify_controller(Controller(controller_arrays(ctrl)), blocks,
                                spec=Specification(load_robot(R1), (5.0, 5.6, 0.4, 1.0)))
    assert not verdict.ok and "62 cells" in verdict.message
    write_npz(tmp_path / "R1.npz", **controller_arrays(ctrl))
    result = CliRunner().invoke(main, ["verify", str(tmp_path / "R1.npz"), "--map", str(BLOCKS), "--robot", str(R1),
                                       "--target", "5.0,5.6,0.4,1.0"])
    assert result.exit_code == 1 and "62 cells" in result.output
