"""Team configuration and poses files: the shipped teams, defaults, and errors that name the file and key."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from symexp_cli.errors import InputError
from symexp_cli.maps.map_files import load_map
from symexp_cli.robots.team import load_poses, load_team, team_from_dict
from symexp_cli.targets.sftd import check_poses

ROOT = Path(__file__).resolve().parents[1]
TEAMS = ROOT / "configs" / "teams"
ROBOTS = ROOT / "configs" / "robots"
ROOMS = ROOT / "maps" / "arena_rooms" / "arena_rooms.yaml"


def test_paper_team_is_the_papers():
    team = load_team(TEAMS / "paper3.yaml")
    assert team.ids == ["R1", "R2", "R3"]
    assert [e.robot.model.name for e in team.robots] == ["unicycle", "omni", "omni"]
    assert team.gamma == 0.5 and team.tau_win == 0.15 and team.phi_win == 0.3 and team.targets_per_robot == 5
    assert team.tau_win >= max(e.radius for e in team.robots)
    for a in team.robots:
        for b in team.robots:
            if a.id != b.id:
                assert team.d_ij(a.id, b.id) == pytest.approx(a.radius + b.radius + 0.1)
                assert team.d_ij(a.id, b.id) == team.d_ij(b.id, a.id)
    with pytest.raises(ValueError):
        team.d_ij("R1", "R1")
    assert team.entry("R1").start.shape == (3,)
    assert Path(team.entry("R2").path).resolve() == (ROBOTS / "r2_omni.yaml").resolve()


@pytest.mark.parametrize("name", ["paper3.yaml", "duo.yaml"])
def test_shipped_teams_start_in_free_space_of_arena_rooms(name):
    team = load_team(TEAMS / name)
    check_poses(load_map(ROOMS), team, team.start_poses(), TEAMS / name)
    assert load_team(TEAMS / "duo.yaml").ids == ["R1", "R2"]


def _write_team(tmp_path, data, name="team.yaml"):
    """A team file beside a copy of the robot configs, so relative robot paths resolve from the team file."""
    robots = tmp_path / "robots"
    if not robots.exists():
        shutil.copytree(ROBOTS, robots)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _base():
    return {"robots": [{"id": "A", "robot": "robots/r1_unicycle.yaml", "start": [1.0, 2.0, 4.0]},
                       {"id": "B", "robot": "robots/r2_omni.yaml", "start": [3.0, 1.0]}]}


def test_defaults_and_overrides(tmp_path):
    team = load_team(_write_team(tmp_path, _base()))
    assert team.gamma == 0.5 and team.tau_win == 0.15 and team.phi_win == 0.3 and team.targets_per_robot == 5
    assert team.d_ij("A", "B") == pytest.approx(0.113 + 0.113 + 0.1)
    np.testing.assert_allclose(team.entry("B").start, [3.0, 1.0, 0.0])
    assert -math.pi <= team.entry("A").start[2] < math.pi  # 4 rad wrapped
    assert team.entry("A").start[2] == pytest.approx(4.0 - 2 * math.pi)
    data = _base() | {"distance": {"d_margin": 0.2, "overrides": {"B-A": 0.5}}, "gamma": 1.0, "tau_win": 0.2,
                      "phi_win": 0.5, "targets_per_robot": 3}
    team = load_team(_write_team(tmp_path, data, "t2.yaml"))
    assert team.d_ij("A", "B") == team.d_ij("B", "A") == 0.5
    assert (team.gamma, team.tau_win, team.phi_win, team.targets_per_robot) == (1.0, 0.2, 0.5, 3)


def test_tau_win_default_grows_with_the_largest_radius(tmp_path):
    robots = tmp_path / "robots"
    shutil.copytree(ROBOTS, robots)
    big = yaml.safe_load((ROBOTS / "r2_omni.yaml").read_text()) | {"radius": 0.3}
    (robots / "big.yaml").write_text(yaml.safe_dump(big))
    data = {"robots": [{"id": "A", "robot": "robots/big.yaml", "start": [0, 0]}], "phi_win": 0.4}
    assert load_team(_write_team(tmp_path, data)).tau_win == 0.3


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d.pop("robots"), "robots"),
    (lambda d: d.update(robots=[]), "robots"),
    (lambda d: d["robots"][0].update(id="R 1"), "robots[0].id"),
    (lambda d: d["robots"][1].update(id="A"), "robots[1].id"),
    (lambda d: d["robots"][0].update(robot="robots/missing.yaml"), "robots[0].robot"),
    (lambda d: d["robots"][0].pop("start"), "robots[0].start"),
    (lambda d: d["robots"][1].update(start=[1.0]), "robots[1].start"),
    (lambda d: d["robots"][1].update(start=[1.0, "x"]), "robots[1].start"),
    (lambda d: d["robots"][1].update(colour="red"), "robots[1].colour"),
    (lambda d: d.update(gamma=0), "gamma"),
    (lambda d: d.update(gamma=1.5), "gamma"),
    (lambda d: d.update(tau_win=0.1), "tau_win"),
    (lambda d: d.update(phi_win=0.1), "phi_win"),
    (lambda d: d.update(targets_per_robot=2.5), "targets_per_robot"),
    (lambda d: d.update(targets_per_robot=0), "targets_per_robot"),
    (lambda d: d.update(distance={"d_margin": -1}), "distance.d_margin"),
    (lambda d: d.update(distance={"overrides": {"A-B": 0.2}}), "distance.overrides.A-B"),
    (lambda d: d.update(distance={"overrides": {"A-C": 0.5}}), "distance.overrides.A-C"),
    (lambda d: d.update(distance={"margin": 0.5}), "distance.margin"),
    (lambda d: d.update(tau=0.2), "tau"),
])
def test_config_errors_name_file_and_key(tmp_path, mutate, key):
    data = _base()
    mutate(data)
    path = _write_team(tmp_path, data)
    with pytest.raises(InputError) as err:
        load_team(path)
    assert err.value.path == str(path)
    assert err.value.key == key
    assert str(path) in str(err.value) and key in str(err.value)


def test_bad_robot_file_is_reported_with_its_own_path(tmp_path):
    path = _write_team(tmp_path, _base())
    (tmp_path / "robots" / "r2_omni.yaml").write_text("model: omni\nradius: -1\n")
    with pytest.raises(InputError, match="r2_omni.yaml.*radius"):
        load_team(path)


def test_team_from_dict_without_a_file():
    data = {"robots": [{"id": "R2", "robot": str(ROBOTS / "r2_omni.yaml"), "start": [0, 0]}]}
    team = team_from_dict(data)
    assert team.path is None and team.d == {}


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_load_poses(tmp_path, suffix):
    team = load_team(TEAMS / "paper3.yaml")
    poses = {"R1": [1.5, 1.2], "R2": [3.1, 1.1, 0.5], "R3": [3.0, 3.0, 7.0]}
    path = tmp_path / f"poses{suffix}"
    path.write_text(json.dumps(poses) if suffix == ".json" else yaml.safe_dump(poses))
    out = load_poses(path, team)
    np.testing.assert_allclose(out["R1"], [1.5, 1.2, team.entry("R1").start[2]])
    np.testing.assert_allclose(out["R2"], [3.1, 1.1, 0.5])
    assert out["R3"][2] == pytest.approx(7.0 - 2 * math.pi)


@pytest.mark.parametrize("poses, key, message", [
    ({"R1": [1, 1], "R2": [3, 1], "R3": [3, 3], "R9": [1, 1]}, "R9", "not in the team"),
    ({"R1": [1, 1], "R2": [3, 1]}, None, "no pose for robot"),
    ({"R1": [1], "R2": [3, 1], "R3": [3, 3]}, "R1", "expected"),
    ({"R1": [1, 1], "R2": "here", "R3": [3, 3]}, "R2", "expected"),
])
def test_poses_errors_name_file_and_id(tmp_path, poses, key, message):
    team = load_team(TEAMS / "paper3.yaml")
    path = tmp_path / "poses.yaml"
    path.write_text(yaml.safe_dump(poses))
    with pytest.raises(InputError, match=message) as err:
        load_poses(path, team)
    assert err.value.path == str(path) and err.value.key == key


def test_poses_file_must_exist(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_poses(tmp_path / "none.yaml", load_team(TEAMS / "duo.yaml"))


def test_check_separation_refuses_poses_closer_than_d_ij():
    from symexp_cli.robots.team import check_separation

    team = load_team(TEAMS / "duo.yaml")
    need = team.d_ij("R1", "R2")
    check_separation(team, {"R1": np.array([1.0, 1.0, 0.0]), "R2": np.array([1.0 + need, 1.0, 0.0])}, "p.yaml")
    with pytest.raises(InputError, match=r"p\.yaml: R1-R2: R1 and R2 are 0\.100 m apart"):
        check_separation(team, {"R1": np.array([1.0, 1.0, 0.0]), "R2": np.array([1.1, 1.05, 0.0])}, "p.yaml")


@pytest.mark.parametrize("value, words", [(True, "finite number"), (math.nan, "finite"), (math.inf, "finite"),
                                          ("0.5", "finite number"), (0, "> 0"), (1.5, "<= 1")])
def test_team_numbers_use_the_shared_rules(value, words):
    data = yaml.safe_load((TEAMS / "duo.yaml").read_text())
    for r in data["robots"]:
        r["robot"] = str((TEAMS / r["robot"]).resolve())
    data["gamma"] = value
    with pytest.raises(InputError, match=f"t.yaml: gamma: .*{words}"):
        team_from_dict(data, "t.yaml")


def test_config_number_rules_and_yaml_limits():
    from symexp_cli.config import check_bool, check_number, load_yaml_text, parse_numbers

    assert check_number(3, "k", integer=True) == 3 and isinstance(check_number(3, "k"), float)
    for bad in (math.nan, math.inf, -math.inf, True, None, "1", [1]):
        with pytest.raises(InputError, match="f.yaml: k: expected"):
            check_number(bad, "k", "f.yaml")
    with pytest.raises(InputError, match="k: expected true or false"):
        check_bool("no", "k")
    assert parse_numbers("0.1, 0.2", "--eta", 2, positive=True) == [0.1, 0.2]
    for text in ("0,0.1", "nan,1", "1,inf", "a,b", "1"):
        with pytest.raises(InputError, match="--eta"):
            parse_numbers(text, "--eta", 2, positive=True)
    assert load_yaml_text("a: &x [1, 2]\nb: *x\n") == {"a": [1, 2], "b": [1, 2]}  # aliases are fine
    bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 10)}]\n" for i in range(6))
    with pytest.raises(InputError, match="more than 200000 nodes"):
        load_yaml_text(bomb, "b.yaml")
