"""Composition with the distance function and the joint reach controller (paper III-C, III-D; DESIGN 3).

The corrected conditions (margin (eta_i + eta_j)/2, every successor), the per-robot structure (hold sets,
parking, universes), decoupling, agreement of the joint search with a plain fixed point, heterogeneous teams
of two and three robots on the true dynamics with disturbances, the fallback to lower-ranked targets and
the matching of controller files to robots.
"""

from __future__ import annotations

import functools
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symexp_cli.composition import controlled_robot as M
from symexp_cli.composition import decoupling as F
from symexp_cli.composition.compose import compose, compose_plans, match_controllers
from symexp_cli.composition.controlled_robot import RobotController, prepare_robot
from symexp_cli.composition.distance import (
    EPS,
    box_distance,
    dist,
    dist_hat,
    paper_margin,
    safety_condition,
    sound_margin,
)
from symexp_cli.composition.team_arrays import team_arrays
from symexp_cli.errors import InputError, SymexpFailure
from symexp_cli.fileio import write_npz
from symexp_cli.formats.joint_file import JointController, load_joint
from symexp_cli.maps.map_files import load_map
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.robot import robot_config_from_dict
from symexp_cli.robots.team import team_from_dict
from symexp_cli.symbolic.controller_files import controller_arrays
from symexp_cli.symbolic.synthesis import synthesize
from symexp_cli.verify.joint import verify_joint

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
BLOCKS = ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"


def room(width: float, height: float, res: float = 0.05) -> OccupancyMap:
    """An empty room with walls 0.1 m thick (our own map)."""
    occ = np.zeros((int(round(height / res)), int(round(width / res))), np.int8)
    occ[:2, :] = 1
    occ[-2:, :] = 1
    occ[:, :2] = 1
    occ[:, -2:] = 1
    return OccupancyMap(occ, res, (0.0, 0.0))


def make_team(cases, gamma=0.5):
    """``cases``: (id, robot file stem, target box, start pose)."""
    return team_from_dict({"robots": [{"id": rid, "robot": str(ROBOTS / f"{name}.yaml"), "start": list(start)}
                                      for rid, name, _, start in cases], "gamma": gamma})


def controllers_for(occ_map, team, cases):
    return {rid: RobotController.from_synthesis(synthesize(occ_map, team.entry(rid).robot, box))
            for rid, _, box, _ in cases}


def composed(occ_map, cases, gamma=0.5, **kw):
    """Compose, and re-check the result independently (every test that makes a joint controller does)."""
    team = make_team(cases, gamma)
    poses = {rid: np.array(start, float) for rid, _, _, start in cases}
    comp = compose(controllers_for(occ_map, team, cases), team, poses, occ_map=occ_map, **kw)
    verdict = verify_joint(JointController(comp.to_arrays()), occ_map, team)
    assert verdict.ok, verdict.message
    return comp, team, poses


# Two robots whose direct paths cross: R1 (unicycle) east along the bottom of arena_blocks, R2 (omni) north
# from below its path into the east strip.
PAIR = [("R1", "r1_unicycle", (5.0, 5.6, 0.4, 1.0), (2.6, 1.5, 0.0)),
        ("R2", "r2_omni", (4.85, 5.15, 4.0, 4.3), (4.5, 0.5, 0.0))]
# Three robots in a 5 m room: R2 goes north across the paths of R1 (east) and R3 (west).
TRIPLE = [("R1", "r1_unicycle", (3.7, 4.3, 2.2, 2.8), (0.9, 2.5, 0.0)),
          ("R2", "r2_omni", (2.35, 2.65, 4.15, 4.45), (2.5, 0.7, 0.0)),
          ("R3", "r3_omni", (0.75, 1.05, 3.65, 3.95), (4.2, 3.8, 0.0))]
# Two omni robots in an X in the 1.3 m high south room of lse_arena: one must wait for the other.
CROSS_X = [("R2", "r2_omni", (3.35, 3.65, 1.05, 1.35), (0.4, 0.35, 0.0)),
           ("R3", "r3_omni", (3.35, 3.65, 0.25, 0.55), (0.4, 1.2, 0.0))]


@pytest.fixture(scope="module")
def blocks():
    return load_map(BLOCKS)


@pytest.fixture(scope="module")
def pair(blocks):
    return composed(blocks, PAIR) + (blocks,)


@pytest.fixture(scope="module")
def triple():
    occ_map = room(5.0, 5.0)
    return composed(occ_map, TRIPLE) + (occ_map,)


# ------------------------------------------------------------------------------------- distance function
def test_lemma_3_8_as_printed_is_unsound_and_the_sound_margin_is_not():
    """Two cells meeting the paper's condition, with concrete points inside them that violate the distance."""
    eta = np.array([0.1, 0.1])
    d = 0.3
    c_i, c_j = np.array([1.0, 1.0]), np.array([1.35, 1.0])
    assert dist(c_i, c_j, d) - paper_margin(eta, eta) >= -1e-12  # Lemma 3.8's premise holds ...
    p_i, p_j = c_i + [0.0499, 0.0], c_j - [0.0499, 0.0]          # ... yet these points of the two cells:
    assert np.all(np.abs(p_i - c_i) < eta / 2) and np.all(np.abs(p_j - c_j) < eta / 2)
    assert dist(p_i, p_j, d) < -0.04                              # are 0.25 m apart, not >= d
    assert dist_hat(c_i, c_j, d, eta, eta) < 0                    # the corrected margin rejects the pair
    assert sound_margin(eta, eta) == pytest.approx(0.1) and paper_margin(eta, eta) == pytest.approx(0.05)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4), st.lists(st.floats(0, 1), min_size=4, max_size=4),
       st.sampled_from([(0.1, 0.1), (0.05, 0.2), (0.2, 0.2)]), st.floats(0.2, 0.6))
def test_sound_margin_holds_for_every_pair_of_points(centres, fractions, etas, d):
    eta_i, eta_j = np.full(2, etas[0]), np.full(2, etas[1])
    c_i, c_j = np.array(centres[:2]), np.array(centres[2:])
    p_i = c_i + (np.array(fractions[:2]) - 0.5) * eta_i
    p_j = c_j + (np.array(fractions[2:]) - 0.5) * eta_j
    if dist_hat(c_i, c_j, d, eta_i, eta_j) >= 0:
        assert dist(p_i, p_j, d) >= -1e-12
    lo_i, hi_i = c_i - eta_i / 2, c_i + eta_i / 2
    lo_j, hi_j = c_j - eta_j / 2, c_j + eta_j / 2
    assert np.max(np.abs(p_i - p_j)) >= box_distance(lo_i, hi_i, lo_j, hi_j) - 1e-12


def test_definition_3_10_needs_every_successor():
    """The paper keeps an input if the max over successors of the change of dist is large enough; the
    disturbance picks the successor, so one with a small change breaks Lemma 3.11. The min is sound."""
    eta = np.array([0.1, 0.1])
    d, gamma = 0.3, 0.5
    c_i, c_j = np.array([0.0, 0.0]), np.array([0.6, 0.0])
    h_now = dist_hat(c_i, c_j, d, eta, eta)                      # 0.2
    successors_j = [np.array([0.8, 0.0]), np.array([0.35, 0.0])]  # robot j may end in either cell
    h_next = [dist_hat(c_i, s, d, eta, eta) for s in successors_j]
    paper = max(h - h_now for h in h_next) >= -gamma * h_now     # the printed condition accepts the input
    assert paper and not safety_condition(h_now, min(h_next), gamma)
    assert min(h_next) < 0                                       # and the bad successor is unsafe


# -------------------------------------------------------------------------------------- per-robot plans
def test_move_hulls_cover_the_arc_between_samples():
    """Between samples the unicycle drives an arc; turning through the heading 0 it dips below both its start
    and its end point (by ``R (1 - cos a)``), so the hull of the cell and the successor box is not enough.
    Checked against the model's exact motion, sampled densely along the step, from every corner of the cell
    (no disturbance, so no reach box rounds a neighbour cell in)."""
    import yaml

    config = yaml.safe_load((ROBOTS / "r1_unicycle.yaml").read_text())
    config["disturbance"] = [0.0, 0.0, 0.0]
    robot = robot_config_from_dict(config)
    occ_map = room(3.0, 2.0)
    ctrl = RobotController.from_synthesis(synthesize(occ_map, robot, (2.3, 2.7, 0.8, 1.2)))
    plan = prepare_robot("R1", ctrl, np.array([0.62, 0.97, -0.045]), occ_map)
    grid, model, tau = ctrl.grid, robot.model, robot.sampling_time
    fractions = np.linspace(0.0, 1.0, 201)
    cell_of_move = np.repeat(np.arange(plan.size), np.diff(plan.mv_ptr))
    worst, checked = -np.inf, 0
    for m in np.nonzero(plan.m_kind != M.KIND_PARK)[0]:
        idx = np.array(np.unravel_index(plan.cells[cell_of_move[m]], grid.shape))
        lo = grid.lower + idx * grid.eta
        if not lo[2] <= 0.0 < lo[2] + grid.eta[2]:  # the heading cell around 0, where the arc dips
            continue
        x0, x1, y0, y1 = plan.m_hull[m]
        u = ctrl.inputs[plan.m_input[m]]
        for corner in itertools.product(*[(a, a + e * (1 - 1e-9)) for a, e in zip(lo, grid.eta)]):
            p = model.motion(np.array(corner), u, tau, np.zeros(3), fractions)
            worst = max(worst, x0 - p[:, 0].min(), p[:, 0].max() - x1, y0 - p[:, 1].min(), p[:, 1].max() - y1)
            checked += 1
    assert checked > 100
    assert worst <= 0.0, f"the arc leaves a move's hull by {worst * 1000:.2f} mm"


def test_hold_sets_parking_universes_and_own_games(blocks):
    robots = {name: team_from_dict({"robots": [{"id": "X", "robot": str(ROBOTS / f"{name}.yaml"),
                                                "start": [0, 0]}]}).entry("X").robot
              for name in ("r1_unicycle", "r2_omni")}
    omni = RobotController.from_synthesis(synthesize(blocks, robots["r2_omni"], (4.85, 5.15, 4.0, 4.3)))
    plan = prepare_robot("R2", omni, np.array([4.5, 0.5]), blocks)
    assert plan.goal_kind == "hold" and plan.hold_cells == plan.stats["target_cells"] >= 4
    uni = RobotController.from_synthesis(synthesize(blocks, robots["r1_unicycle"], (5.0, 5.6, 0.4, 1.0)))
    park = prepare_robot("R1", uni, np.array([2.6, 1.5, 0.0]), blocks)
    # the unicycle cannot stay inside a 0.6 m box in the abstraction: it parks with its zero input
    assert park.goal_kind == "park" and park.hold_cells == 0
    assert np.all(uni.inputs[park.park_input] == 0)
    for p in (plan, park):
        assert p.single_value[p.start_local] == p.stats["start_value"] or p.goal_kind == "hold"
        cells = np.repeat(np.arange(p.size), np.diff(p.mv_ptr))
        # the universe is closed: every successor of every move is a universe cell
        assert p.m_succ.min() >= 0 and p.m_succ.max() < p.size
        # progress moves decrease the potential, waits do not increase it, goal moves stay in the goal
        worst = np.maximum.reduceat(p.phi[p.m_succ], p.m_sp[:-1])
        assert np.all(worst[p.m_kind == M.KIND_PROGRESS] < p.phi[cells[p.m_kind == M.KIND_PROGRESS]])
        assert np.all(worst[p.m_kind == M.KIND_WAIT] <= p.phi[cells[p.m_kind == M.KIND_WAIT]])
        assert np.all(worst[p.m_kind >= M.KIND_GOAL] == 0)
        # the own game is a ranking function on the universe
        for l in np.nonzero(p.single_value > 0)[0][:500]:
            m = p.single_move[l]
            assert p.single_value[p.m_succ[p.m_sp[m]:p.m_sp[m + 1]]].max() < p.single_value[l]


def test_far_apart_robots_are_decoupled_and_cost_no_joint_game(blocks):
    far = [("R1", "r1_unicycle", (5.0, 5.6, 0.4, 1.0), (5.0, 3.5, -math.pi / 2)),
           ("R2", "r2_omni", (0.65, 0.95, 0.65, 0.95), (0.8, 3.0, 0.0)),
           ("R3", "r3_omni", (2.6, 2.9, 5.2, 5.5), (2.75, 3.0, 0.0))]
    comp, team, poses = composed(blocks, far)
    assert comp.stats["decoupling"] == [["R1"], ["R2"], ["R3"]]
    assert comp.tables == [] and comp.stats["explored_states"] == 0
    jc = JointController(comp.to_arrays())
    assert jc.decoupled.all()
    assert jc.value(poses) == max(p.single_value[p.start_local] for p in comp.plans)


# ------------------------------------------------------------------------- the joint search, checked
def _reference_value(plans, arrays, gamma):
    """The joint reach game by plain recursion over every allowed joint move (no move order, no pruning)."""
    n = len(plans)
    dilated = [[None if i == j else arrays.dil[arrays.dil_off[i, j]: arrays.dil_off[i, j] + plans[i].size]
                for j in range(n)] for i in range(n)]
    masks = [p.masks for p in plans]

    def pair_ok(a, la, ma, b, lb, mb):
        pa, pb = plans[a], plans[b]
        d = arrays.d[a, b]
        h_now = dist_hat(pa.centers[la], pb.centers[lb], d, pa.grid.eta, pb.grid.eta)
        ca, cb = pa.centers[pa.m_succ[pa.m_sp[ma]:pa.m_sp[ma + 1]]], pb.centers[pb.m_succ[pb.m_sp[mb]:pb.m_sp[mb + 1]]]
        # dist_hat is the inf-norm gap less constants, so its minimum over all successor pairs is at the pair
        # of smallest gap (found with numpy: the scalar loop over every pair dominated this test's time)
        gaps = np.abs(ca[:, None, :2] - cb[None, :, :2]).max(axis=2)
        near_a, near_b = np.unravel_index(np.argmin(gaps), gaps.shape)
        h_next = dist_hat(ca[near_a], cb[near_b], d, pa.grid.eta, pb.grid.eta)
        ha, hb = pa.m_hull[ma], pb.m_hull[mb]
        hull = box_distance(ha[[0, 2]], ha[[1, 3]], hb[[0, 2]], hb[[1, 3]])
        return safety_condition(h_now, h_next, gamma) and hull >= d + EPS

    @functools.lru_cache(maxsize=None)
    def value(state):
        present = [r for r in range(n) if state[r] >= 0]
        comps = F.coupling_components([plans[r] for r in present], [state[r] for r in present],
                                      [[dilated[a][b] for b in present] for a in present],
                                      [masks[r] for r in present])
        if len(comps) > 1:
            out = 0
            for comp in comps:
                robots = [present[i] for i in comp]
                v = (plans[robots[0]].single_value[state[robots[0]]] if len(robots) == 1 else
                     value(tuple(state[r] if r in robots else -1 for r in range(n))))
                if v < 0:
                    return -1
                out = max(out, int(v))
            return out
        best = -1
        moves = [range(plans[r].mv_ptr[state[r]], plans[r].mv_ptr[state[r] + 1]) for r in present]
        for combo in itertools.product(*moves):
            if not any(plans[r].m_kind[m] == M.KIND_PROGRESS for r, m in zip(present, combo)):
                continue
            if not all(pair_ok(a, state[a], ma, b, state[b], mb)
                       for (a, ma), (b, mb) in itertools.combinations(zip(present, combo), 2)):
                continue
            worst = 0
            for succ in itertools.product(*[plans[r].m_succ[plans[r].m_sp[m]:plans[r].m_sp[m + 1]]
                                            for r, m in zip(present, combo)]):
                full = [-1] * n
                for r, l in zip(present, succ):
                    full[r] = int(l)
                v = value(tuple(full))
                if v < 0:
                    worst = -1
                    break
                worst = max(worst, v)
            if worst >= 0 and (best < 0 or worst + 1 < best):
                best = worst + 1
        return best

    return value(tuple(p.start_local for p in plans))


@pytest.mark.parametrize("max_progress, winnable", [(2, True), (1, False)])
def test_joint_search_agrees_with_a_plain_fixed_point(max_progress, winnable):
    occ_map = room(3.0, 3.0)
    cases = [("R2", "r2_omni", (2.25, 2.55, 2.25, 2.55), (0.6, 0.6, 0.0)),
             ("R3", "r3_omni", (2.25, 2.55, 0.45, 0.75), (0.6, 2.4, 0.0))]
    team = make_team(cases)
    ctrls = controllers_for(occ_map, team, cases)
    plans = [prepare_robot(rid, ctrls[rid], np.array(start), occ_map, max_progress=max_progress, max_wait=1)
             for rid, _, _, start in cases]
    d = np.array([[0.0, team.d_ij("R2", "R3")], [team.d_ij("R3", "R2"), 0.0]])
    blocks = F.block_grid_for(plans)
    for p in plans:
        p.masks = F.future_masks(p, blocks)
    reference = _reference_value(plans, team_arrays(plans, d, blocks), team.gamma)
    assert (reference >= 0) == winnable
    for strategy in ("priority", "concurrent"):
        if winnable:
            comp = compose_plans(plans, d, team.gamma, strategy=strategy)
            assert comp.stats["start_value"] >= reference  # a winning strategy, not necessarily the fastest
        else:
            with pytest.raises(SymexpFailure, match="no joint strategy"):
                compose_plans(plans, d, team.gamma, strategy=strategy)


def test_robots_that_start_too_close_for_the_sound_margin_are_refused():
    occ_map = room(3.0, 3.0)
    cases = [("R2", "r2_omni", (2.25, 2.55, 2.25, 2.55), (1.0, 1.0, 0.0)),
             ("R3", "r3_omni", (2.25, 2.55, 0.45, 0.75), (1.0, 1.39, 0.0))]
    with pytest.raises(SymexpFailure, match="too close"):
        composed(occ_map, cases)


# --------------------------------------------------------------------------- closed loop, true dynamics
def _true_step(robot, x, u, w):
    tau = robot.sampling_time
    if robot.model.n == 3:
        return np.array([x[0] + tau * u[0] * np.cos(x[2]) + w[0], x[1] + tau * u[0] * np.sin(x[2]) + w[1],
                         x[2] + tau * u[1] + w[2]])
    return x + tau * u + w


def _clearance(occ_map, points):
    """Euclidean distance from each point to the nearest occupied/unknown/outside map square."""
    occ = np.pad(np.asarray(occ_map.occ), 1, constant_values=-1)
    rows, cols = np.nonzero(occ != 0)
    res = occ_map.resolution
    x0 = occ_map.origin[0] + (cols - 1) * res
    y0 = occ_map.origin[1] + (rows - 1) * res
    dx = np.maximum(np.maximum(x0[None, :] - points[:, :1], 0), points[:, :1] - (x0[None, :] + res))
    dy = np.maximum(np.maximum(y0[None, :] - points[:, 1:2], 0), points[:, 1:2] - (y0[None, :] + res))
    return np.sqrt(dx * dx + dy * dy).min(axis=1)


def run_closed_loop(jc, team, poses, occ_map, rng, substeps=20):
    """Execute the joint controller on the true dynamics with disturbances drawn at and within the bound
    (a parked robot is at rest: no disturbance). Returns the sampled paths ``{id: (steps + 1, n)}``."""
    states = {rid: np.asarray(poses[rid], float)[: team.entry(rid).robot.model.n] for rid in jc.ids}
    budget = jc.value(states)
    assert budget > 0
    paths = {rid: [s.copy()] for rid, s in states.items()}
    for _ in range(budget):
        if all(jc.in_goal(states).values()):
            break
        inputs = jc.inputs(states)
        goal = jc.in_goal(states)
        for q, rid in enumerate(jc.ids):
            robot = team.entry(rid).robot
            u = inputs[rid]
            assert u is not None, f"{rid} left the joint controller's domain"
            parked = goal[rid] and jc.robots[q].goal_kind == "park"
            w = np.zeros(robot.model.n) if parked else (
                rng.choice([-1.0, 1.0, rng.uniform(-1, 1)], size=robot.model.n) * robot.disturbance)
            states[rid] = _true_step(robot, states[rid], u, w)
            paths[rid].append(states[rid].copy())
    assert all(jc.in_goal(states).values()), f"not every robot reached its goal within {budget} steps"
    for rid, s in states.items():
        xmin, xmax, ymin, ymax = jc.robots[jc.ids.index(rid)].target
        assert xmin <= s[0] <= xmax and ymin <= s[1] <= ymax
    paths = {rid: np.array(p) for rid, p in paths.items()}
    steps = len(next(iter(paths.values()))) - 1
    t = np.linspace(0.0, 1.0, substeps + 1)
    fine = {rid: (p[:-1, None, :2] + t[None, :, None] * (p[1:, None, :2] - p[:-1, None, :2])).reshape(-1, 2)
            for rid, p in paths.items()}
    for a, b in itertools.combinations(jc.ids, 2):
        d = team.d_ij(a, b)
        sampled = np.max(np.abs(paths[a][:, :2] - paths[b][:, :2]), axis=1)
        between = np.max(np.abs(fine[a] - fine[b]), axis=1)
        assert sampled.min() >= d, f"{a}-{b} closer than d_ij at a sample ({sampled.min():.3f} < {d:.3f})"
        assert between.min() >= d, f"{a}-{b} closer than d_ij between samples ({between.min():.3f} < {d:.3f})"
    for rid in jc.ids:
        clearance = _clearance(occ_map, fine[rid])
        assert clearance.min() > team.entry(rid).robot.radius, f"{rid} touched an obstacle"
    return paths, steps


def test_two_robots_whose_paths_cross_reach_their_targets_apart(pair, tmp_path):
    comp, team, poses, occ_map = pair
    assert comp.stats["decoupling"] == [["R1", "R2"]] and comp.tables
    path = tmp_path / "joint.npz"
    write_npz(path, **comp.to_arrays())
    jc = load_joint(path)
    rng = np.random.default_rng(3)
    for _ in range(4):
        run_closed_loop(jc, team, poses, occ_map, rng)


def test_two_robots_in_an_x_wait_for_each_other(tmp_path):
    occ_map = load_map(ROOT / "maps" / "lse_arena" / "lse_arena.yaml")
    comp, team, poses = composed(occ_map, CROSS_X)
    assert comp.stats["moves"]["wait"]                 # progress alone admits no joint strategy here
    assert comp.stats["attempts"][0]["result"] != "ok"
    single = max(p.single_value[p.start_local] for p in comp.plans)
    assert comp.stats["start_value"] > single          # somebody yields
    jc = JointController(comp.to_arrays())
    rng = np.random.default_rng(2)
    for _ in range(4):
        run_closed_loop(jc, team, poses, occ_map, rng)


def test_three_robots_whose_paths_cross_reach_their_targets_apart(triple, tmp_path):
    comp, team, poses, occ_map = triple
    assert comp.stats["decoupling"] == [["R1", "R2", "R3"]]
    assert [p.goal_kind for p in comp.plans] == ["park", "hold", "hold"]
    path = tmp_path / "joint.npz"
    write_npz(path, **comp.to_arrays())
    jc = load_joint(path)
    rng = np.random.default_rng(11)
    for _ in range(3):
        run_closed_loop(jc, team, poses, occ_map, rng)


def test_the_loader_splits_groups_as_the_composition_does(triple):
    comp, team, poses, occ_map = triple
    jc = JointController(comp.to_arrays())
    arrays = comp.arrays
    rng = np.random.default_rng(5)
    for tab in comp.tables:
        for row in rng.choice(len(tab.keys), min(40, len(tab.keys)), replace=False):
            loc = tab.local[row].copy()
            for q in tab.robots:  # a successor of the stored move, to see split states too
                p = comp.plans[q]
                m = tab.moves[row, q]
                loc[q] = rng.choice(p.m_succ[p.m_sp[m]:p.m_sp[m + 1]])
            label = np.empty(len(loc), np.int64)
            count = F.components_of(loc.astype(np.int64), arrays.off, arrays.dil, arrays.dil_off, arrays.masks, label)
            ours = sorted(tuple(int(q) for q in np.nonzero(label == c)[0]) for c in range(count))
            assert jc.components(tab.robots, loc) == ours


def test_loader_inputs_by_id_or_sequence_and_outside_the_domain(pair):
    comp, team, poses, occ_map = pair
    jc = JointController(comp.to_arrays())
    by_id = jc.inputs(poses)
    by_seq = jc.inputs([poses[rid] for rid in jc.ids])
    assert by_id.keys() == by_seq.keys() == {"R1", "R2"}
    for rid in jc.ids:
        np.testing.assert_array_equal(by_id[rid], by_seq[rid])
    assert jc.value(poses) == comp.stats["start_value"]
    far = dict(poses, R2=np.array([0.5, 5.5, 0.0]))
    assert jc.value(far) == -1 and jc.inputs(far)["R2"] is None


# ------------------------------------------------------------------------------ lower-ranked targets
def _targets_json(occ_map, boxes):
    def entry(rank, box):
        (x0, x1, y0, y1) = box
        return {"rank": rank, "center": [(x0 + x1) / 2, (y0 + y1) / 2], "T": [[x0, y0], [x1, y1]],
                "S": [[x0 - 0.3, y0 - 0.3], [x1 + 0.3, y1 + 0.3]], "F": [[x0 - 0.6, y0 - 0.6], [x1 + 0.6, y1 + 0.6]],
                "unknown_cells": 3}
    return {"map_digest": occ_map.digest,
            "robots": {rid: [entry(k + 1, box) for k, box in enumerate(options)] for rid, options in boxes.items()}}


def test_lower_ranked_targets_are_tried_when_the_best_ones_admit_no_joint_strategy():
    occ_map = room(4.0, 4.0)
    same = (1.85, 2.15, 1.85, 2.15)     # both robots' best target: the same spot, so no joint target
    cases = [("R2", "r2_omni", same, (0.6, 0.6, 0.0)), ("R3", "r3_omni", same, (3.4, 3.4, 0.0))]
    targets = _targets_json(occ_map, {"R2": [same, (0.45, 0.75, 3.25, 3.55)], "R3": [same, (3.25, 3.55, 0.45, 0.75)]})
    comp, team, poses = composed(occ_map, cases, targets=targets)
    assert comp.stats["ranks"] in ({"R2": 1, "R3": 2}, {"R2": 2, "R3": 1})
    assert comp.stats["attempts"][0]["result"] != "ok"
    assert JointController(comp.to_arrays()).value(poses) >= 0


def test_no_target_combination_works_and_the_failure_says_why():
    occ_map = room(4.0, 4.0)
    same = (1.85, 2.15, 1.85, 2.15)
    cases = [("R2", "r2_omni", same, (0.6, 0.6, 0.0)), ("R3", "r3_omni", same, (3.4, 3.4, 0.0))]
    targets = _targets_json(occ_map, {"R2": [same], "R3": [same]})
    with pytest.raises(SymexpFailure, match="no joint controller for any of 1 target combination"):
        composed(occ_map, cases, targets=targets)


# ------------------------------------------------------------------------------------------ matching
def test_controller_files_are_matched_by_id_stem_or_configuration(tmp_path, pair):
    comp, team, poses, occ_map = pair
    files = {}
    for p in comp.plans:
        ctrl = synthesize(occ_map, p.robot, p.ctrl.target)
        files[p.id] = tmp_path / f"c_{p.id}.npz"
        write_npz(files[p.id], **controller_arrays(ctrl))
    by_config = match_controllers([str(files["R2"]), str(files["R1"])], team, poses)
    assert list(by_config) == ["R1", "R2"]
    assert by_config["R1"].robot.model.name == "unicycle" and by_config["R2"].robot.model.name == "omni"
    stem = tmp_path / "R2.npz"
    stem.write_bytes(files["R2"].read_bytes())
    assert match_controllers([str(files["R1"]), str(stem)], team, poses)["R2"].source == str(stem)
    explicit = match_controllers([f"R1={files['R1']}", f"R2={files['R2']}"], team, poses)
    assert explicit["R1"].source == str(files["R1"])
    with pytest.raises(InputError, match="no controller for robot"):
        match_controllers([str(files["R1"])], team, poses)
    with pytest.raises(InputError, match="no robot of the team is left"):
        match_controllers([str(files["R1"]), str(files["R1"]), str(files["R2"])], team, poses)


def test_two_omni_robots_with_one_configuration_are_told_apart_by_their_poses(tmp_path):
    occ_map = room(4.0, 4.0)
    cases = [("R2", "r2_omni", (0.45, 0.75, 1.85, 2.15), (0.6, 0.6, 0.0)),
             ("R3", "r3_omni", (3.25, 3.55, 1.85, 2.15), (3.4, 3.4, 0.0))]
    team = make_team(cases)
    poses = {rid: np.array(start) for rid, _, _, start in cases}
    paths = []
    for rid, name, box, _ in cases:
        paths.append(tmp_path / f"ctrl_{name}.npz")
        write_npz(paths[-1], **controller_arrays(synthesize(occ_map, team.entry(rid).robot, box)))
    got = match_controllers([str(paths[1]), str(paths[0])], team, poses)  # R3's file first
    assert got["R2"].target == cases[0][2] and got["R3"].target == cases[1][2]
