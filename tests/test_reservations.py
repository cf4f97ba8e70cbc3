"""Coordination by time-indexed reservations (``reservations``, ``reservations.coordination``, ``plans``, ``verify.plans``):
robots pass each other in a corridor, every composed file passes the independent verifier, mutants do not,
and the plans keep the robots apart on the true dynamics at the disturbance bound."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.formats.plan_file import JointPlans
from symexp_cli.maps.map_files import save_npz
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.reservations.coordination import plan_team
from symexp_cli.reservations.tubes import plans_to_arrays
from symexp_cli.robots.team import load_team
from symexp_cli.sim.world import Simulator
from symexp_cli.symbolic.domains import domain_for
from symexp_cli.symbolic.synthesis import synthesize
from symexp_cli.verify.controller import obstacle_cells_direct
from symexp_cli.verify.plans import verify_plans

ROOT = Path(__file__).resolve().parents[1]
DUO = ROOT / "configs" / "teams" / "duo.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"


def corridor(width=1.4, length=6.0, wall=0.2, res=0.05, hall=None) -> OccupancyMap:
    """A straight corridor ``length x width`` (m) inside walls; ``hall`` = (x0, x1, height) opens a hall above."""
    cols, rows = int(round((length + 2 * wall) / res)), int(round((width + 2 * wall) / res))
    if hall is not None:
        rows += int(round(hall[2] / res))
    occ = np.ones((rows, cols), np.int8)
    w = int(round(wall / res))
    occ[w:w + int(round(width / res)), w:cols - w] = 0
    if hall is not None:
        x0, x1 = int(round(hall[0] / res)), int(round(hall[1] / res))
        occ[w:rows - w, x0:x1] = 0
    return OccupancyMap(occ, res, (0.0, 0.0))


SWAP = {"R1": ((0.6, 0.9, 0.0), (5.5, 5.9, 0.7, 1.1)), "R2": ((5.8, 0.9), (0.5, 0.9, 0.7, 1.1))}


def _bases(world, team, cases):
    out = {}
    for rid, (start, box) in cases.items():
        robot = team.entry(rid).robot
        pose = np.r_[start, [0.0] * (3 - len(start))][: robot.model.n]
        out[rid] = synthesize(world, robot, box, grid=domain_for(world, robot, pose, box).grid)
    return out


def _poses(cases):
    return {rid: np.r_[np.asarray(start, float), [0.0] * (3 - len(start))] for rid, (start, _) in cases.items()}


@pytest.fixture(scope="module")
def swap(tmp_path_factory):
    world = corridor()
    team = load_team(DUO)
    poses = _poses(SWAP)
    plans, stats = plan_team(_bases(world, team, SWAP), team, poses, world, max_wall=60)
    ids = team.ids
    d = np.array([[0.0 if a == b else team.d_ij(a, b) for b in ids] for a in ids])
    arrays = plans_to_arrays(plans, d, ids, stats["order"], world.digest, stats)
    return world, team, poses, plans, arrays


def _run(world, team, poses, jp, seed, steps=200):
    """Execute the joint file on the simulator's true dynamics, every disturbance at its bound."""
    rng = np.random.default_rng(seed)
    sim = Simulator(world, team, poses, rng, np.random.default_rng(seed + 1000), disturbance="extreme")
    worst_sep = np.inf
    for k in range(steps):
        inputs = [jp.input(rid, k, sim.poses[q]) for q, rid in enumerate(team.ids)]
        assert all(u is not None for u in inputs), f"a robot left its tube at step {k}"
        if all(jp.value(rid, k, sim.poses[q]) == 0 for q, rid in enumerate(team.ids)):
            return sim, worst_sep, k
        out = sim.step(inputs)
        assert not out.obstacle_events and not out.pair_events
        worst_sep = min(worst_sep, out.min_separation_inf)
    raise AssertionError("the robots did not all park in their targets")


def test_two_robots_swap_ends_of_a_corridor(swap):
    """The most ordinary passing situation: a unicycle and an omni robot swap the ends of a 1.4 m x 6 m
    corridor. The independent verifier accepts the file, and 20 seeded runs at the disturbance bound end with
    both robots parked in their targets, never closer than d_ij, never touching a wall."""
    world, team, poses, plans, arrays = swap
    jp = JointPlans(arrays)
    verdict = verify_plans(jp, world, team)
    assert verdict.ok, verdict.message
    assert {p.mode for p in plans.values()} & {"delay", "full"}  # somebody had to yield
    d = team.d_ij("R1", "R2")
    for seed in range(20):
        sim, sep, k = _run(world, team, poses, jp, seed)
        assert sep >= d - 1e-9
        for q, rid in enumerate(team.ids):
            x0, x1, y0, y1 = plans[rid].target
            assert x0 <= sim.poses[q, 0] <= x1 and y0 <= sim.poses[q, 1] <= y1


def _mutant(arrays, **changes):
    out = {k: np.array(v, copy=True) for k, v in arrays.items()}
    for key, fn in changes.items():
        out[key] = fn(out[key])
    return JointPlans(out)


def test_the_verifier_rejects_mutated_files(swap):
    """A changed input, a shrunken tube (a hull or a row removed), a lowered value and a d below the team's
    are each rejected by the verifier, which recomputes everything from the model and the map."""
    world, team, _, plans, arrays = swap
    q = team.ids.index(max(plans, key=lambda r: len(plans[r].k)))
    p = f"r{q}_"
    moving = np.nonzero(arrays[p + "action"] >= 0)[0]
    row = int(moving[len(moving) // 2])

    inputs = arrays[p + "inputs"]

    def change_input(a):  # the input farthest from the stored one
        a[row] = int(np.argmax(np.abs(inputs - inputs[a[row]]).sum(axis=1)))
        return a

    def shrink_hull(h):
        h[row, 1] = h[row, 0] + 1e-3
        return h

    def lower_value(v):
        v[row] = 0
        return v

    mutants = {"input": _mutant(arrays, **{p + "action": change_input}),
               "hull": _mutant(arrays, **{p + "hull": shrink_hull}),
               "value": _mutant(arrays, **{p + "value": lower_value}),
               "d": _mutant(arrays, d=lambda d: d * 0.5)}
    keep = np.ones(len(arrays[p + "k"]), bool)
    last = int(np.nonzero(arrays[p + "k"] == arrays[p + "k"].max() - 1)[0][0])
    keep[last] = False
    mutants["row"] = _mutant(arrays, **{p + key: (lambda a: a[keep]) for key in ("k", "cell", "value", "action", "hull")})
    for name, jp in mutants.items():
        verdict = verify_plans(jp, world, team)
        assert not verdict.ok, name
    # the untouched file passes, and a wall added on the map breaks it
    assert verify_plans(JointPlans(arrays), world, team).ok
    occ = np.asarray(world.occ).copy()
    occ[14:22, 60:64] = 1
    assert not verify_plans(JointPlans(arrays), OccupancyMap(occ, world.resolution, world.origin), team,
                            check_digest=False).ok


def test_three_robots_one_crossing(tmp_path):
    """Two robots swap the ends of the corridor while a third comes down from a hall and crosses it: the
    verifier accepts the file, and 20 seeded runs at the disturbance bound end with every robot parked in its
    target, never closer than d_ij."""
    world = corridor(hall=(2.6, 3.8, 2.0))
    team = load_team(PAPER3)
    cases = {**SWAP, "R3": ((3.2, 2.9), (3.0, 3.3, 0.3, 0.6))}
    poses = _poses(cases)
    plans, stats = plan_team(_bases(world, team, cases), team, poses, world, max_wall=120)
    ids = team.ids
    d = np.array([[0.0 if a == b else team.d_ij(a, b) for b in ids] for a in ids])
    jp = JointPlans(plans_to_arrays(plans, d, ids, stats["order"], world.digest, stats))
    assert verify_plans(jp, world, team).ok
    for seed in range(20):
        sim, sep, _ = _run(world, team, poses, jp, seed)
        assert sep >= min(d[d > 0]) - 1e-9
        for q, rid in enumerate(team.ids):
            x0, x1, y0, y1 = plans[rid].target
            assert x0 <= sim.poses[q, 0] <= x1 and y0 <= sim.poses[q, 1] <= y1


def test_cli_compose_verify_and_budget(tmp_path, swap):
    """`symexp compose` (reservations, the default) writes a file `symexp verify --team` accepts; a
    budget too small to plan exits 1 and writes nothing."""
    world, team, poses, plans, _ = swap
    save_npz(world, tmp_path / "map.npz")
    (tmp_path / "poses.json").write_text(json.dumps({k: v.tolist() for k, v in poses.items()}))
    runner = CliRunner()
    specs = []
    for rid, (start, box) in SWAP.items():
        robot = team.entry(rid).path
        args = ["synth", str(tmp_path / "map.npz"), "--robot", robot, "--target=" + ",".join(map(str, box)),
                "--start", ",".join(map(str, start)), "-o", str(tmp_path / f"{rid}.npz")]
        assert runner.invoke(main, args).exit_code == 0
        specs.append(str(tmp_path / f"{rid}.npz"))
    base = ["compose", *specs, "--team", str(DUO), "--poses", str(tmp_path / "poses.json"), "--map",
            str(tmp_path / "map.npz")]
    result = runner.invoke(main, base + ["-o", str(tmp_path / "joint.npz"), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output.strip().splitlines()[-1])
    assert summary["coordination"] == "reservations"
    result = runner.invoke(main, ["verify", str(tmp_path / "joint.npz"), "--map", str(tmp_path / "map.npz"),
                                  "--team", str(DUO)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(main, base + ["-o", str(tmp_path / "late.npz"), "--max-wall", "0.001"])
    assert result.exit_code == 1 and not (tmp_path / "late.npz").exists()


def test_a_windowed_controller_verifies_on_the_full_map(tmp_path):
    """Synthesizing on a local window only removes moves: the controller is sound on the whole map."""
    from symexp_cli.formats.controller_file import Controller
    from symexp_cli.maps.map_files import load_map
    from symexp_cli.symbolic.controller_files import controller_arrays
    from symexp_cli.verify.controller import verify_controller

    world = load_map(ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml")
    robot = load_team(PAPER3).entry("R2").robot
    box = (5.0, 5.3, 0.4, 0.7)
    w = domain_for(world, robot, np.array([3.0, 0.6]), box)
    ctrl = synthesize(world, robot, box, grid=w.grid)
    full = synthesize(world, robot, box)
    assert ctrl.grid.size < full.grid.size and ctrl.winning_cells > 0
    verdict = verify_controller(Controller(controller_arrays(ctrl)), world)
    assert verdict.ok, verdict.message
    assert obstacle_cells_direct(world, ctrl.grid, robot.radius).any()


def test_a_first_step_speed_bound_holds_in_every_game(tmp_path):
    """Robots standing in targets whose safety window was computed for slow first steps: the corridor swap
    planned with a first-step speed bound of 0.04 m/s uses no faster first input in either robot's plan, even
    where the robot's static controller would start faster (checked on the rows themselves and by the
    verifier)."""
    world = corridor()
    team = load_team(DUO)
    poses = _poses(SWAP)
    bound = 0.04
    plans, stats = plan_team(_bases(world, team, SWAP), team, poses, world, max_wall=60,
                             first_speed={rid: bound for rid in SWAP})
    for rid, plan in plans.items():
        first = plan.action[(plan.k == 0) & (plan.action >= 0)]
        speeds = np.asarray(plan.inputs)[first][:, [q for q, name in enumerate(plan.robot.model.input_names)
                                                     if name.startswith("v")]]
        assert np.all(np.abs(speeds) <= bound + 1e-12), rid
    ids = team.ids
    d = np.array([[0.0 if a == b else team.d_ij(a, b) for b in ids] for a in ids])
    verdict = verify_plans(JointPlans(plans_to_arrays(plans, d, ids, stats["order"], world.digest, stats)), world,
                           team)
    assert verdict.ok, verdict.message


def test_a_compacted_tube_keeps_away_from_robots_parked_for_ever():
    """A recorded decision (tests/fixtures/compaction_escape/SOURCE.txt) where the narrowed static loop led R3
    into a cell whose only move came within 0.225 m of R2's parking place (d = 0.326): planned again, the
    independent verifier accepts every pair at every step."""
    folder = ROOT / "tests" / "fixtures" / "compaction_escape"
    from symexp_cli.maps.map_files import load_map
    from symexp_cli.reservations.coordination import plan_robot, reserved_from_file
    from symexp_cli.symbolic.controller_files import controller_from_file

    team = load_team(PAPER3)
    world = load_map(folder / "map.npz")
    reserved = reserved_from_file(folder / "reserved.npz")
    start = np.asarray(json.loads((folder / "poses.json").read_text())["R3"], float)
    plan, info = plan_robot("R3", controller_from_file(folder / "R3.npz"), start, world,
                            [(p, team.d_ij("R3", o)) for o, p in reserved.items()])
    assert plan is not None, info
    plans = {**reserved, "R3": plan}
    ids = team.ids
    d = np.array([[0.0 if a == b else team.d_ij(a, b) for b in ids] for a in ids])
    verdict = verify_plans(JointPlans(plans_to_arrays(plans, d, ids, ["R1", "R2", "R3"], world.digest)), world, team)
    assert verdict.ok, verdict.message


def test_a_robot_resting_in_its_start_cell_is_exempt_from_the_map_it_cannot_certify_not_from_the_others(swap):
    """A robot parked for ever where it stands cannot run into a static obstacle, even where the map is too
    conservative to certify its cell (a wall's hit band grown by a localization error): the verifier accepts
    such a row. The exemption is the static map's only: a robot that moves out of such a cell, or another
    robot within d_ij of it, is still rejected."""
    from symexp_cli.reservations.tubes import parked_plan

    world, team, poses, plans, arrays = swap
    rid, other = team.ids
    robots = {e.id: e for e in team.robots}
    y = 0.2 + robots[rid].radius + 0.01  # the footprint clears the wall by 1 cm: its cell meets obstacle cells
    start = np.array([3.0, y, 0.0])
    parked = parked_plan(rid, robots[rid].robot, start, world.digest)
    grid = parked.grid
    assert obstacle_cells_direct(world, grid, robots[rid].radius)[tuple(grid.cell_of(start[None, : grid.ndim])[0, :2])]
    d = np.array([[0.0 if a == b else team.d_ij(a, b) for b in team.ids] for a in team.ids])

    def verdict(other_xy):
        far = parked_plan(other, robots[other].robot, np.array([*other_xy, 0.0]), world.digest)
        return verify_plans(JointPlans(plans_to_arrays({rid: parked, other: far}, d, team.ids, list(team.ids),
                                                       world.digest, {})), world, team)

    assert verdict((1.0, 1.2)).ok, verdict((1.0, 1.2)).message
    assert not verdict((3.0 + 0.5 * team.d_ij(rid, other), y + 0.1)).ok  # a neighbour closer than d_ij
