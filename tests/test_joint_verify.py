"""The independent re-check of joint controller files (DESIGN section 4): composed files pass, mutated ones
fail, and `symexp compose` / `symexp verify` work end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.composition.compose import compose
from symexp_cli.composition.controlled_robot import RobotController
from symexp_cli.formats.joint_file import JointController
from symexp_cli.maps.map_files import load_map, save_npz
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.robots.team import team_from_dict
from symexp_cli.symbolic.synthesis import synthesize
from symexp_cli.verify.joint import verify_joint

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
BLOCKS = ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"

PAIR = [("R1", "r1_unicycle", (5.0, 5.6, 0.4, 1.0), (2.6, 1.5, 0.0)),
        ("R2", "r2_omni", (4.85, 5.15, 4.0, 4.3), (4.5, 0.5, 0.0))]
# three robots on arena_blocks: R1 and R2 cross, R3 passes R2's target before R2 gets there
CHAIN = PAIR + [("R3", "r3_omni", (4.35, 4.65, 5.2, 5.5), (5.4, 3.0, 0.0))]


def team_for(cases, gamma=0.5, overrides=None):
    data = {"robots": [{"id": rid, "robot": str(ROBOTS / f"{name}.yaml"), "start": list(start)}
                       for rid, name, _, start in cases], "gamma": gamma}
    if overrides:
        data["distance"] = {"overrides": overrides}
    return team_from_dict(data)


@pytest.fixture(scope="module")
def blocks():
    return load_map(BLOCKS)


def _compose(occ_map, cases):
    team = team_for(cases)
    ctrls = {rid: RobotController.from_synthesis(synthesize(occ_map, team.entry(rid).robot, box))
             for rid, _, box, _ in cases}
    poses = {rid: np.array(start, float) for rid, _, _, start in cases}
    return compose(ctrls, team, poses, occ_map=occ_map), team


@pytest.fixture(scope="module")
def pair(blocks):
    comp, team = _compose(blocks, PAIR)
    return comp.to_arrays(), team


@pytest.fixture(scope="module")
def chain(blocks):
    comp, team = _compose(blocks, CHAIN)
    return comp.to_arrays(), team


def _mutated(arrays, **changes):
    data = dict(arrays)
    data.update(changes)
    return JointController(data)


def test_composed_controllers_pass(blocks, pair, chain):
    for arrays, team in (pair, chain):
        verdict = verify_joint(JointController(arrays), blocks, team)
        assert verdict.ok, verdict.message
        assert verdict.checked_cells >= sum(len(arrays[f"t{t}_keys"]) for t in range(int(arrays["n_tables"])))
    assert int(pair[0]["n_tables"]) >= 1 and int(chain[0]["n_tables"]) >= 1
    assert not JointController(chain[0]).decoupled.any()


@pytest.mark.parametrize("which", ["pair", "chain"])
def test_a_changed_joint_input_is_rejected(blocks, pair, chain, which):
    arrays, team = pair if which == "pair" else chain
    jc = JointController(arrays)
    rng = np.random.default_rng(0)
    rejected = 0
    for t, tab in enumerate(jc.tables):
        if len(tab.robots) < len(jc.ids):
            continue
        for row in rng.choice(len(tab.keys), 3, replace=False):
            q = tab.robots[rng.integers(len(tab.robots))]
            part = jc.robots[q]
            stored = int(tab.input[row, q])
            # the input driving this robot fastest the other way: its successors cannot all have smaller values
            u_new = int(np.argmin(part.inputs @ np.sign(part.inputs[stored] + 1e-9)))
            assert u_new != stored
            inputs = tab.input.copy()
            inputs[row, q] = u_new
            verdict = verify_joint(_mutated(arrays, **{f"t{t}_input": inputs}), blocks, team)
            assert not verdict.ok
            rejected += 1
    assert rejected == 3


@pytest.mark.parametrize("which", ["pair", "chain"])
def test_a_lowered_joint_value_is_rejected(blocks, pair, chain, which):
    arrays, team = pair if which == "pair" else chain
    jc = JointController(arrays)
    rng = np.random.default_rng(1)
    t = max(range(len(jc.tables)), key=lambda t: len(jc.tables[t].robots))
    tab = jc.tables[t]
    rows = np.nonzero(tab.value >= 2)[0]
    for row in rng.choice(rows, 2, replace=False):
        value = tab.value.copy()
        value[row] -= 1
        verdict = verify_joint(_mutated(arrays, **{f"t{t}_value": value}), blocks, team)
        assert not verdict.ok and "smaller value" in verdict.message


def test_a_larger_d_ij_than_built_for_is_rejected(blocks, chain):
    arrays, team = chain
    assert verify_joint(JointController(arrays), blocks, team).ok
    stricter = team_for(CHAIN, overrides={"R1-R2": 0.6})
    verdict = verify_joint(JointController(arrays), blocks, stricter)
    assert not verdict.ok and ("R1" in verdict.message or "table" in verdict.message)
    # the file's own d, raised in place, is rejected too (no team given)
    d = arrays["d"].copy()
    d[1, 2] = d[2, 1] = 0.8
    assert not verify_joint(_mutated(arrays, d=d), blocks).ok
    # a larger gamma is fine (weaker condition), a smaller one need not be
    assert verify_joint(JointController(arrays), blocks, team_for(CHAIN, gamma=1.0)).ok


def test_a_shrunk_future_mask_is_rejected(blocks, pair):
    arrays, team = pair
    jc = JointController(arrays)
    q = 1
    mask = jc.robots[q].mask.copy()
    l = jc.robots[q].local(jc.robots[q].flat_cell(jc.robots[q].start))
    words = np.nonzero(mask[l])[0]
    w = words[len(words) // 2]
    low = mask[l, w] & (~mask[l, w] + np.uint64(1))  # its lowest set bit
    mask[l, w] &= ~low
    assert not verify_joint(_mutated(arrays, **{f"r{q}_mask": mask}), blocks, team).ok


def test_a_false_decoupling_claim_is_rejected(blocks, pair):
    arrays, team = pair
    groups = np.array([0, 1])  # claim R1 and R2 never interact: their masks say otherwise
    verdict = verify_joint(_mutated(arrays, groups=groups, decoupled=np.array([True, True])), blocks, team)
    assert not verdict.ok


def test_an_own_table_that_does_not_rank_is_rejected(blocks, pair):
    arrays, team = pair
    value = arrays["r1_value"].copy()
    cells = np.nonzero(value >= 3)[0]
    value[cells[len(cells) // 2]] = 1
    assert not verify_joint(_mutated(arrays, r1_value=value), blocks, team).ok


def test_a_new_obstacle_is_rejected(blocks, pair):
    arrays, team = pair
    jc = JointController(arrays)
    tab = jc.tables[0]
    part = jc.robots[0]
    flat = tab.states[len(tab.keys) // 2, 0]
    i, j = np.unravel_index(flat, part.shape)[:2]
    x = part.lower[0] + (i + 0.5) * part.eta[0]
    y = part.lower[1] + (j + 0.5) * part.eta[1]
    occ = blocks.occ.copy()
    occ[int((y - blocks.origin[1]) / blocks.resolution), int((x - blocks.origin[0]) / blocks.resolution)] = 1
    changed = OccupancyMap(occ=occ, resolution=blocks.resolution, origin=blocks.origin)
    assert not verify_joint(jc, changed, team).ok                       # the digest
    verdict = verify_joint(jc, changed, team, check_digest=False)
    assert not verdict.ok and "obstacle" in verdict.message


def test_a_team_of_other_robots_is_rejected(blocks, pair):
    arrays, team = pair
    swapped = team_for([("R1", "r2_omni", None, (0, 0)), ("R2", "r1_unicycle", None, (0, 0, 0))])
    assert not verify_joint(JointController(arrays), blocks, swapped).ok


# --------------------------------------------------------------------------------------------------- CLI
def test_cli_compose_then_verify(tmp_path):
    runner = CliRunner()
    occ_map = load_map(BLOCKS)
    map_path = tmp_path / "map.npz"
    save_npz(occ_map, map_path)
    team_path = tmp_path / "team.yaml"
    team_path.write_text(yaml.safe_dump(
        {"robots": [{"id": rid, "robot": str(ROBOTS / f"{name}.yaml"), "start": list(start)}
                    for rid, name, _, start in PAIR], "gamma": 0.5}))
    poses_path = tmp_path / "poses.json"
    poses_path.write_text(json.dumps({rid: list(start) for rid, _, _, start in PAIR}))
    ctrl = tmp_path / "ctrl"
    for rid, name, (x0, x1, y0, y1), start in PAIR:
        result = runner.invoke(main, ["synth", str(map_path), "--robot", str(ROBOTS / f"{name}.yaml"),
                                      "--target", f"{x0},{x1},{y0},{y1}", "-o", str(ctrl / f"{rid}.npz")])
        assert result.exit_code == 0, result.output
    joint = tmp_path / "joint.npz"
    result = runner.invoke(main, ["compose", "--coordination", "paper", str(ctrl / "R2.npz"), str(ctrl / "R1.npz"), "--team", str(team_path),
                                  "--poses", str(poses_path), "--map", str(map_path), "-o", str(joint), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["groups"] == [["R1", "R2"]] and summary["start_value"] > 0
    result = runner.invoke(main, ["verify", str(joint), "--map", str(map_path), "--team", str(team_path), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout.strip().splitlines()[-1])["ok"]
    # a stricter team: exit 1 with the counterexample
    strict = tmp_path / "strict.yaml"
    data = yaml.safe_load(team_path.read_text())
    data["distance"] = {"overrides": {"R1-R2": 0.9}}
    strict.write_text(yaml.safe_dump(data))
    result = runner.invoke(main, ["verify", str(joint), "--map", str(map_path), "--team", str(strict)])
    assert result.exit_code == 1 and "symexp: failed" in result.output
    # no controller for a robot: bad usage, exit 2
    result = runner.invoke(main, ["compose", "--coordination", "paper", str(ctrl / "R1.npz"), "--team", str(team_path), "--poses",
                                  str(poses_path), "-o", str(tmp_path / "x.npz")])
    assert result.exit_code == 2 and "no controller for robot" in result.output
    # a pose outside a controller's domain: exit 1, nothing written
    far = tmp_path / "far.json"
    far.write_text(json.dumps({"R1": [2.6, 1.5, 0.0], "R2": [1.75, 2.0]}))  # R2 inside a block
    out = tmp_path / "y.npz"
    result = runner.invoke(main, ["compose", "--coordination", "paper", str(ctrl / "R1.npz"), str(ctrl / "R2.npz"), "--team", str(team_path),
                                  "--poses", str(far), "--map", str(map_path), "-o", str(out)])
    assert result.exit_code == 1 and not out.exists()


def test_sampling_instants_only_is_recorded_and_checked_as_such(blocks):
    team = team_for(PAIR)
    ctrls = {rid: RobotController.from_synthesis(synthesize(blocks, team.entry(rid).robot, box))
             for rid, _, box, _ in PAIR}
    poses = {rid: np.array(start, float) for rid, _, _, start in PAIR}
    comp = compose(ctrls, team, poses, occ_map=blocks, intersample=False)
    jc = JointController(comp.to_arrays())
    assert not jc.intersample
    verdict = verify_joint(jc, blocks, team)
    assert verdict.ok, verdict.message


def test_a_halved_d_in_the_file_is_rejected_by_verify_team(blocks, chain, tmp_path):
    """The loader splits robots into components with the file's d, so that d is what is checked; a file whose
    d was halved after composing is rejected against the team (it used to pass, checked with the team's d)."""
    arrays, team = chain
    d = arrays["d"].copy() / 2.0
    verdict = verify_joint(_mutated(arrays, d=d), blocks, team)
    assert not verdict.ok and "below the team's" in verdict.message
    path = tmp_path / "halved.npz"
    np.savez(path, **{**dict(arrays), "d": d})
    team_path = tmp_path / "team.yaml"
    team_path.write_text(yaml.safe_dump({"robots": [{"id": rid, "robot": str(ROBOTS / f"{name}.yaml"),
                                                     "start": list(start)} for rid, name, _, start in CHAIN],
                                         "gamma": 0.5}))
    result = CliRunner().invoke(main, ["verify", str(path), "--map", str(BLOCKS), "--team", str(team_path)])
    assert result.exit_code == 1 and "below the team's" in result.output
