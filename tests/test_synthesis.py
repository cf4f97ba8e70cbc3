"""Reach controllers: exactness of pruning, independent verification, mutation and closed-loop tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from symexp_cli.fileio import write_npz
from symexp_cli.formats.controller_file import Controller, load
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.robot import load_robot
from symexp_cli.symbolic.controller_files import controller_arrays
from symexp_cli.symbolic.reach import reach_box
from symexp_cli.symbolic.synthesis import synthesize
from symexp_cli.verify.controller import verify_controller

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "configs" / "robots" / "r1_unicycle.yaml"
R2 = ROOT / "configs" / "robots" / "r2_omni.yaml"
BLOCKS = ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"
BLOCKS_TARGET = (5.0, 5.6, 0.4, 1.0)


@pytest.fixture(scope="module")
def blocks_map():
    return load_map(BLOCKS)


def _coarse(robot):
    """A coarser unicycle grid (0.2 m, 2*pi/21) so the exhaustive tests stay fast."""
    eta = [0.2, 0.2] + ([2 * np.pi / 21] if robot.model.n == 3 else [])
    return robot.with_overrides(eta=eta)


def _fine(robot):
    """The 0.1 m grid (2*pi/63 headings): the unexhaustive tests' usual size."""
    return robot.with_overrides(eta=[0.1, 0.1] + list(robot.eta[2:]))


def corner(occ_map, x0, y0, size):
    """The ``size`` x ``size`` m window of ``occ_map`` whose lower-left corner is ``(x0, y0)`` (on cell edges)."""
    res = occ_map.resolution
    c0, r0, n = (int(round((v - o) / res)) for v, o in ((x0, occ_map.origin[0]), (y0, occ_map.origin[1]),
                                                        (size, 0.0)))
    return OccupancyMap(np.asarray(occ_map.occ)[r0:r0 + n, c0:c0 + n], res, (x0, y0))


def open_target(occ_map, half=0.3):
    """A target box of side 2*half around the most open known-free point of a map (deterministic)."""
    free = np.asarray(occ_map.occ) == 0
    dist = ndimage.distance_transform_edt(free)
    r, c = np.unravel_index(np.argmax(dist), dist.shape)
    x = occ_map.origin[0] + (c + 0.5) * occ_map.resolution
    y = occ_map.origin[1] + (r + 0.5) * occ_map.resolution
    return (x - half, x + half, y - half, y + half)


# ------------------------------------------------------------------------------------------------ exactness
@pytest.mark.parametrize("robot_path", [R1, R2])
@pytest.mark.parametrize("method", ["interval", "growth_bound"])
def test_pruning_keeps_values_exactly(blocks_map, robot_path, method):
    """On the 3 m south-east corner of arena_blocks (two walls and the foot of a block): the unpruned game
    over all 529 inputs of R1 is what makes this test slow, and it grows with the map."""
    robot = _fine(load_robot(robot_path))
    if method == "interval":
        robot = _coarse(robot)  # the growth bound is too coarse for 0.2 m cells: every box holds its own cell
    occ_map = corner(blocks_map, 3.0, 0.0, 3.0)
    assert np.any(np.asarray(occ_map.occ)[20:-1, 10:20] == 1)  # the block, not only walls
    target = (4.4, 5.6, 0.4, 1.6)
    pruned = synthesize(occ_map, robot, target, method=method)
    full = synthesize(occ_map, robot, target, method=method, prune=False)
    assert pruned.stats["inputs_after_pruning"] < full.stats["inputs_after_pruning"]
    assert pruned.winning_cells > pruned.stats["target_cells"] > 0
    np.testing.assert_array_equal(pruned.value, full.value)


def test_intersample_safety_only_removes_states(blocks_map):
    robot = _coarse(load_robot(R1))
    strict = synthesize(blocks_map, robot, BLOCKS_TARGET)
    paper = synthesize(blocks_map, robot, BLOCKS_TARGET, intersample=False)
    assert np.all(paper.value[strict.value >= 0] >= 0)
    assert paper.winning_cells >= strict.winning_cells
    verdict = verify_controller(Controller(controller_arrays(paper)), blocks_map)
    assert verdict.ok, verdict.message


# ------------------------------------------------------------------------------------------------- verify
@pytest.fixture(scope="module")
def r1_controller(blocks_map):
    return synthesize(blocks_map, _fine(load_robot(R1)), BLOCKS_TARGET)


def test_verify_accepts_synthesized_controllers(blocks_map, r1_controller):
    for ctrl in (r1_controller, synthesize(blocks_map, load_robot(R2), BLOCKS_TARGET)):
        verdict = verify_controller(Controller(controller_arrays(ctrl)), blocks_map)
        assert verdict.ok, verdict.message
        assert verdict.checked_cells == ctrl.winning_cells


def _mutated(ctrl, **arrays):
    data = controller_arrays(ctrl)
    data.update(arrays)
    return Controller(data)


def test_verify_rejects_a_lowered_value(blocks_map, r1_controller):
    value = r1_controller.value.copy()
    cells = np.argwhere(value >= 2)
    rng = np.random.default_rng(0)
    for cell in cells[rng.choice(len(cells), 5, replace=False)]:
        mutated = value.copy()
        mutated[tuple(cell)] -= 1
        verdict = verify_controller(_mutated(r1_controller, value=mutated), blocks_map)
        assert not verdict.ok and verdict.counterexample["cell"] == list(cell)


def test_verify_rejects_a_changed_input(blocks_map, r1_controller):
    """Change a cell's input to one whose successors (computed here by hand) do not all have smaller values."""
    robot = r1_controller.robot
    grid = r1_controller.grid
    value = r1_controller.value
    rng = np.random.default_rng(1)
    cells = np.argwhere(value >= 3)
    for cell in cells[rng.choice(len(cells), 5, replace=False)]:
        lo, hi = grid.cell_box(cell)
        v = value[tuple(cell)]
        for u_index in rng.permutation(len(r1_controller.inputs)):
            rlo, rhi = reach_box(robot.model, lo, hi, r1_controller.inputs[u_index][None], 1.0, robot.disturbance)
            first, last = grid.box_to_cells(rlo, rhi)
            xs = range(first[0, 0], last[0, 0] + 1)
            ys = range(first[0, 1], last[0, 1] + 1)
            ks = [k % grid.shape[2] for k in range(first[0, 2], last[0, 2] + 1)]
            inside = all(0 <= a < grid.shape[0] and 0 <= b < grid.shape[1] for a in xs for b in ys)
            if not inside or max(value[a, b, k] for a in xs for b in ys for k in ks) >= v or min(
                    value[a, b, k] for a in xs for b in ys for k in ks) < 0:
                break
        best = r1_controller.best_input.copy()
        best[tuple(cell)] = u_index
        assert not verify_controller(_mutated(r1_controller, best_input=best), blocks_map).ok


def test_verify_rejects_an_obstacle_added_to_the_map(blocks_map, r1_controller):
    cell = np.argwhere(r1_controller.value >= 1)[1000]
    centre = r1_controller.grid.cell_center(cell).ravel()
    occ = blocks_map.occ.copy()
    r = int((centre[1] - blocks_map.origin[1]) / blocks_map.resolution)
    c = int((centre[0] - blocks_map.origin[0]) / blocks_map.resolution)
    occ[r, c] = 1
    changed = OccupancyMap(occ=occ, resolution=blocks_map.resolution, origin=blocks_map.origin)
    ctrl = Controller(controller_arrays(r1_controller))
    assert not verify_controller(ctrl, changed).ok  # the digest no longer matches
    verdict = verify_controller(ctrl, changed, check_digest=False)
    assert not verdict.ok and "obstacle" in verdict.message


# -------------------------------------------------------------------------------------------- closed loop
def _bad_squares(occ_map):
    """Lower-left corners of every occupied/unknown map cell, plus a ring of outside cells."""
    occ = np.pad(np.asarray(occ_map.occ), 1, constant_values=-1)
    rows, cols = np.nonzero(occ != 0)
    res = occ_map.resolution
    return (occ_map.origin[0] + (cols - 1) * res, occ_map.origin[1] + (rows - 1) * res, res)


def _clearance(points, squares):
    """Euclidean distance from each point (N, 2) to the nearest occupied/unknown map square."""
    from scipy.spatial import cKDTree

    x0, y0, res = squares
    centres = np.stack([x0 + res / 2, y0 + res / 2], axis=1)
    tree = cKDTree(centres)
    # the nearest square lies among the squares whose centre is within (nearest centre + res/sqrt2)
    d_centre, _ = tree.query(points)
    best = np.full(len(points), np.inf)
    for n, idx in enumerate(tree.query_ball_point(points, d_centre + res)):
        px, py = points[n]
        dx = np.maximum(np.maximum(x0[idx] - px, 0), px - (x0[idx] + res))
        dy = np.maximum(np.maximum(y0[idx] - py, 0), py - (y0[idx] + res))
        best[n] = np.sqrt(dx * dx + dy * dy).min()
    return best


def _true_step(robot, x, u, w):
    tau = robot.sampling_time
    if robot.model.n == 3:
        return np.array([x[0] + tau * u[0] * np.cos(x[2]) + w[0], x[1] + tau * u[0] * np.sin(x[2]) + w[1],
                         x[2] + tau * u[1] + w[2]])
    return x + tau * u + w


@pytest.mark.parametrize("map_name, robot_path", [
    ("lse_arena/lse_arena.yaml", R1),
    ("tb3_real_arena/map.yaml", R1),
    ("aws_bookstore/map.yaml", R2),
])
def test_closed_loop_reaches_target_without_touching_obstacles(tmp_path, map_name, robot_path):
    """The refined controller C(Q(x)) on the true dynamics with disturbances at and within their bound."""
    occ_map = load_map(ROOT / "maps" / map_name)
    robot = load_robot(robot_path)
    target = open_target(occ_map)
    ctrl = synthesize(occ_map, robot, target)
    assert ctrl.winning_cells > 2 * ctrl.stats["target_cells"]
    path = tmp_path / "ctrl.npz"
    write_npz(path, **controller_arrays(ctrl))
    loaded = load(path)
    assert verify_controller(loaded, occ_map).ok
    rng = np.random.default_rng(7)
    domain = np.argwhere(ctrl.value > 0)
    squares = _bad_squares(occ_map)
    points = []
    for cell in domain[rng.choice(len(domain), 40, replace=False)]:
        lo, hi = ctrl.grid.cell_box(cell)
        x = (lo + rng.random(lo.shape) * (hi - lo)).ravel()
        budget = loaded.value(x)
        assert budget > 0
        for step in range(budget + 1):
            if loaded.value(x) == 0:
                break
            u = loaded.input(x)
            assert u is not None, f"left the domain at step {step}"
            w = rng.choice([-1.0, 1.0, rng.uniform(-1, 1)], size=robot.model.n) * robot.disturbance
            x_next = _true_step(robot, x, u, w)
            # the footprint along the straight motion between the two samples
            points.extend(x[:2] + t * (x_next[:2] - x[:2]) for t in np.linspace(0, 1, 6))
            x = x_next
        assert loaded.value(x) == 0, "did not reach the target within value(x0) steps"
        assert target[0] <= x[0] <= target[1] and target[2] <= x[1] <= target[3]
    clearance = _clearance(np.asarray(points), squares)
    assert clearance.min() > robot.radius, f"footprint touched an obstacle (clearance {clearance.min():.4f} m)"


def test_loader_matches_the_grid(tmp_path, r1_controller):
    path = tmp_path / "c.npz"
    write_npz(path, **controller_arrays(r1_controller))
    loaded = load(path)
    cell = np.argwhere(r1_controller.value > 0)[17]
    centre = r1_controller.grid.cell_center(cell).ravel()
    assert loaded.value(centre) == r1_controller.value[tuple(cell)]
    np.testing.assert_array_equal(loaded.input(centre),
                                  r1_controller.inputs[r1_controller.best_input[tuple(cell)]])
    wrapped = centre + np.array([0, 0, 2 * np.pi])
    assert loaded.value(wrapped) == loaded.value(centre)
    assert loaded.value([100.0, 100.0, 0.0]) == -1 and loaded.input([100.0, 100.0, 0.0]) is None
