"""`symexp verify` certifies the user's specification, and its reach check is its own (symexp_cli.verify,
symexp_cli.verify_reach, the verify command).

* Weakened files (disturbance 0, radius 0.01, the whole plane as target, inter-sample off, the Euler model)
  are rejected against the user's robot file and target with exit 1 and a one-line reason.
* Bugs injected into synthesis's reach code (models) give wrong controllers; sampling the true dynamics
  from the controller's own cells shows they are wrong, and `verify` rejects them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.fileio import write_npz
from symexp_cli.formats.controller_file import Controller
from symexp_cli.maps.map_files import load_map
from symexp_cli.robots import models
from symexp_cli.robots.robot import load_robot
from symexp_cli.symbolic import abstraction, reach
from symexp_cli.symbolic.controller_files import controller_arrays
from symexp_cli.symbolic.synthesis import synthesize
from symexp_cli.verify.controller import Specification, verify_controller

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "configs" / "robots" / "r1_unicycle.yaml"
R2 = ROOT / "configs" / "robots" / "r2_omni.yaml"
PAPER3 = ROOT / "configs" / "teams" / "paper3.yaml"
BLOCKS = ROOT / "maps" / "arena_blocks" / "arena_blocks.yaml"
TARGET = (5.0, 5.6, 0.4, 1.0)
TARGET_ARG = "5.0,5.6,0.4,1.0"


def coarse(robot):
    """0.1 m cells, 2 pi / 21 headings: small enough for a quick synthesis, fine enough to win."""
    return robot.with_overrides(eta=[0.1, 0.1] + ([2 * math.pi / 21] if robot.model.n == 3 else []))


@pytest.fixture(scope="module")
def blocks():
    return load_map(BLOCKS)


@pytest.fixture(scope="module")
def r1_ctrl(blocks, tmp_path_factory):
    ctrl = synthesize(blocks, coarse(load_robot(R1)), TARGET)
    path = tmp_path_factory.mktemp("ctrl") / "R1.npz"
    write_npz(path, **controller_arrays(ctrl))
    return path


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def rewrite(src, dst, model=None, **arrays):
    """A copy of a controller file with some stored fields changed (as a tamperer would)."""
    with np.load(src, allow_pickle=False) as data:
        out = {k: data[k] for k in data.files}
    if model is not None:
        stored = json.loads(str(out["model"]))
        stored.update(model)
        out["model"] = np.array(json.dumps(stored, sort_keys=True))
    out.update({k: np.asarray(v) for k, v in arrays.items()})
    np.savez(dst, **out)
    return dst


def test_a_faithful_file_is_certified_and_the_specification_printed(r1_ctrl):
    result = run("verify", r1_ctrl, "--map", BLOCKS, "--robot", R1, "--target", TARGET_ARG)
    assert result.exit_code == 0, result.output
    assert "certified against" in result.output and "radius 0.113" in result.output
    assert "disturbance [0.005, 0.005, 0.002]" in result.output and "target [5.0, 5.6, 0.4, 1.0]" in result.output
    data = json.loads(run("verify", r1_ctrl, "--map", BLOCKS, "--robot", R1, "--json").output)
    assert data["ok"] and data["specification"]["model"] == "unicycle" and not data["self_consistent_only"]
    # the team's robot R1 is the same robot file
    assert run("verify", r1_ctrl, "--map", BLOCKS, "--team", PAPER3, "--id", "R1",
               "--target", TARGET_ARG).exit_code == 0


def test_without_a_specification_it_is_self_consistent_only(r1_ctrl):
    result = run("verify", r1_ctrl, "--map", BLOCKS)
    assert result.exit_code == 0 and "self-consistent only" in result.output
    assert json.loads(run("verify", r1_ctrl, "--map", BLOCKS, "--json").output)["self_consistent_only"]


@pytest.mark.parametrize("model, arrays, reason", [
    ({"disturbance": [0.0, 0.0, 0.0]}, {}, "disturbance"),
    ({"radius": 0.01}, {}, "radius"),
    ({}, {"target": [-1e9, 1e9, -1e9, 1e9]}, "target"),
    ({}, {"intersample": False}, "inter-sample"),
    ({"model": "unicycle_euler"}, {}, "dynamics"),
    ({"sampling_time": 0.5}, {}, "sampling time"),
    ({"inputs": {"v": {"min": -0.44, "max": 0.44, "step": 0.04}, "omega": {"min": -0.11, "max": 0.11,
                                                                          "step": 0.01}}},
     {"inputs": None}, "input v"),
])
def test_a_weakened_file_is_rejected_against_the_users_files(r1_ctrl, tmp_path, model, arrays, reason):
    """Each of these passed `verify` before: the file was only checked against what it stores."""
    if "inputs" in arrays:  # faster inputs than the robot has: scale the stored input table too
        with np.load(r1_ctrl) as data:
            arrays = {"inputs": data["inputs"] * np.array([2.0, 1.0])}
    weak = rewrite(r1_ctrl, tmp_path / "weak.npz", model=model or None, **arrays)
    result = run("verify", weak, "--map", BLOCKS, "--robot", R1, "--target", TARGET_ARG)
    assert result.exit_code == 1, result.output
    message = result.output.strip().splitlines()[-1]
    assert "weaker than the specification" in message and reason in message
    # team member form
    assert run("verify", weak, "--map", BLOCKS, "--team", PAPER3, "--id", "R1",
               "--target", TARGET_ARG).exit_code == 1


def test_no_intersample_is_accepted_only_when_not_required(blocks, tmp_path):
    ctrl = synthesize(blocks, coarse(load_robot(R1)), TARGET, intersample=False)
    path = tmp_path / "paper.npz"
    write_npz(path, **controller_arrays(ctrl))
    assert run("verify", path, "--map", BLOCKS, "--robot", R1).exit_code == 1
    assert run("verify", path, "--map", BLOCKS, "--robot", R1, "--no-intersample").exit_code == 0


def test_a_controller_for_a_smaller_target_is_certified_for_a_wider_one_not_the_reverse(r1_ctrl):
    assert run("verify", r1_ctrl, "--map", BLOCKS, "--robot", R1, "--target", "4.9,5.7,0.3,1.1").exit_code == 0
    result = run("verify", r1_ctrl, "--map", BLOCKS, "--robot", R1, "--target", "5.0,5.3,0.4,1.0")
    assert result.exit_code == 1 and "target" in result.output


def test_a_controller_made_for_a_smaller_disturbance_is_rejected(blocks, tmp_path):
    """Synthesized (correctly) for disturbance 0, so its file is honest about it: rejected for the robot."""
    robot = coarse(load_robot(R1)).with_overrides(disturbance=[0.0, 0.0, 0.0])
    path = tmp_path / "calm.npz"
    write_npz(path, **controller_arrays(synthesize(blocks, robot, TARGET)))
    assert run("verify", path, "--map", BLOCKS).exit_code == 0
    result = run("verify", path, "--map", BLOCKS, "--robot", R1)
    assert result.exit_code == 1 and "disturbance" in result.output


# ------------------------------------------------------------------------------------- injected reach bugs
def sampled_violations(ctrl: Controller, robot, per_cell=400, seed=0) -> int:
    """Sample states in every domain cell with value > 0, apply the stored input with the *true* dynamics
    (exact arcs written out here, disturbances at random and at the bound) and count successors that land
    outside the domain or in a cell whose value is not smaller. Independent of both reach codes."""
    rng = np.random.default_rng(seed)
    nx, ny, nk = ctrl.shape
    value = ctrl.values.reshape(nx, ny, nk)
    cells = np.argwhere(value > 0)
    cells = np.repeat(cells, per_cell, axis=0)
    lower, eta = ctrl.lower, ctrl.eta
    x = lower + (cells + rng.random(cells.shape)) * eta
    u = ctrl.inputs[ctrl.best_input.reshape(nx, ny, nk)[tuple(cells.T)]]
    w = np.sign(rng.random(x.shape) - 0.5) * robot.disturbance
    tau = robot.sampling_time
    v, om, th = u[:, 0], u[:, 1], x[:, 2]
    turning = om != 0.0
    r = np.where(turning, v / np.where(turning, om, 1.0), 0.0)
    nxt = np.stack([x[:, 0] + np.where(turning, r * (np.sin(th + om * tau) - np.sin(th)), tau * v * np.cos(th)),
                    x[:, 1] + np.where(turning, r * (np.cos(th) - np.cos(th + om * tau)), tau * v * np.sin(th)),
                    th + om * tau], axis=1) + w
    idx = np.floor((nxt - lower) / eta).astype(np.int64)
    idx[:, 2] %= nk
    inside = (idx[:, 0] >= 0) & (idx[:, 0] < nx) & (idx[:, 1] >= 0) & (idx[:, 1] < ny)
    idx = np.where(inside[:, None], idx, 0)
    succ_value = value[tuple(idx.T)]
    bad = ~inside | (succ_value < 0) | (succ_value >= value[tuple(cells.T)])
    return int(bad.sum())


def _sorting_bug(lo, hi, u, tau):
    """The unicycle's interval reach with the classic bug: the chord times the cos range is not re-sorted for
    a negative chord (reversing), so the box is flipped and misses the true successors."""
    v, om = u[:, 0], u[:, 1]
    c = models.chord_length(v, om, tau)
    shift = 0.5 * tau * om
    cmin, cmax = reach.cos_range(lo[:, 2] + shift, hi[:, 2] + shift)
    smin, smax = reach.sin_range(lo[:, 2] + shift, hi[:, 2] + shift)
    rlo = np.stack([lo[:, 0] + c * cmin, lo[:, 1] + c * smin, lo[:, 2] + tau * om], axis=1)
    rhi = np.stack([hi[:, 0] + c * cmax, hi[:, 1] + c * smax, hi[:, 2] + tau * om], axis=1)
    return rlo, rhi


def _no_disturbance(original):
    def reach_box(model, lo, hi, u, tau, disturbance, method="interval"):
        return original(model, lo, hi, u, tau, np.zeros_like(np.asarray(disturbance, dtype=float)), method)
    return reach_box


@pytest.mark.parametrize("bug", ["sorting", "no_disturbance", "euler"])
def test_verify_catches_a_wrong_controller_from_a_reach_bug(blocks, monkeypatch, bug):
    robot = coarse(load_robot(R1))
    honest = Controller(controller_arrays(synthesize(blocks, robot, TARGET)))
    assert sampled_violations(honest, robot) == 0
    assert verify_controller(honest, blocks, spec=Specification(load_robot(R1), TARGET)).ok
    with monkeypatch.context() as patch:
        if bug == "sorting":
            patch.setitem(reach.INTERVAL, "unicycle", _sorting_bug)
        elif bug == "no_disturbance":
            patch.setattr(abstraction, "reach_box", _no_disturbance(reach.reach_box))
        else:  # the paper's Euler boxes used for the arc robot (the bug the exact arc model fixed)
            patch.setitem(reach.INTERVAL, "unicycle", reach.INTERVAL["unicycle_euler"])
        wrong = Controller(controller_arrays(synthesize(blocks, robot, TARGET)))
    # the wrong controller is wrong on the true dynamics (independent of both reach codes) ...
    assert sampled_violations(wrong, robot) > 0
    # ... and both verifier forms reject it (the verifier's boxes do not come from models)
    assert not verify_controller(wrong, blocks).ok
    assert not verify_controller(wrong, blocks, spec=Specification(load_robot(R1), TARGET)).ok
