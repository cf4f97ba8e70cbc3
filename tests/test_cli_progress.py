"""-q/-v before and after the subcommand (the verbosity lives in the click context), the planner's status
line and its no_plan events in `simulate`, and compose's progress lines."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.cli.common import verbosity
from symexp_cli.experiments import planners

REPO = Path(__file__).resolve().parents[1]
PARTIAL = REPO / "maps/arena_rooms/partial.yaml"
ROOMS = REPO / "maps/arena_rooms/arena_rooms.yaml"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_quiet_and_verbose_work_before_and_after_the_subcommand(tmp_path):
    out = tmp_path / "m.npz"
    normal = run("ingest", PARTIAL, "-o", out)
    assert normal.exit_code == 0 and "free 64.6 %" in normal.stderr and f"wrote {out}" in normal.stderr
    assert "digest" not in normal.stderr
    for args in (("-q", "ingest", PARTIAL, "-o", out), ("ingest", PARTIAL, "-o", out, "-q"),
                 ("ingest", "-q", PARTIAL, "-o", out)):
        res = run(*args, "--overwrite")
        assert res.exit_code == 0 and res.stderr == "", args
    for args in (("-v", "targets", PARTIAL), ("targets", PARTIAL, "-v"), ("targets", PARTIAL, "--verbose")):
        res = run(*args, "--team", REPO / "configs/teams/paper3.yaml", "-o", tmp_path / "t.json", "--overwrite")
        assert res.exit_code == 0 and "symexp targets: R1: " in res.stderr, args
    assert verbosity() == 0  # nothing leaks out of a command: no global state
    assert run("ingest", PARTIAL, "-o", out, "--overwrite").stderr == normal.stderr


class _Narrating:
    """The frontier planner, saying what ``say(step)`` returns through its info dict (``status``, ``events``)."""

    def __init__(self, factory, say):
        self.inner, self.say = factory("frontier"), say
        self.name = "frontier"

    def reset(self, *args):
        return self.inner.reset(*args)

    def act(self, step, merged, poses):
        inputs, done, info = self.inner.act(step, merged, poses)
        return inputs, done, {**(info or {}), **self.say(step)}


def _narrating(monkeypatch, say):
    real = planners.get_planner
    monkeypatch.setattr(planners, "get_planner", lambda name, **kw: _Narrating(real, say) if name == "frontier"
                        else real(name, **kw))


def test_simulate_prints_the_planners_status_when_it_changes(tmp_path, monkeypatch):
    _narrating(monkeypatch, lambda step: {"status": "R1: synthesizing target 1/5" if step < 3
                                          else "R2: synthesizing target 2/5"})
    res = run("simulate", ROOMS, "--team", REPO / "configs/teams/duo.yaml", "--planner", "frontier",
              "--max-time", "6", "-o", tmp_path / "ep")
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stderr.splitlines() if "synthesizing" in ln]
    assert lines == ["frontier: t = 1 s: R1: synthesizing target 1/5", "frontier: t = 4 s: R2: synthesizing target 2/5"]
    quiet = run("simulate", ROOMS, "--team", REPO / "configs/teams/duo.yaml", "--planner", "frontier",
                "--max-time", "6", "-o", tmp_path / "ep2", "-q")
    assert quiet.exit_code == 0 and quiet.stderr == ""


def test_simulate_says_when_a_robot_has_no_plan_and_why(tmp_path, monkeypatch):
    """R2 reports no plan at steps 2, 3 and 5, as the symbolic planner does, and gets a plan at step 4: a
    reason is said once until the robot gets a plan."""
    no_plan = [{"type": "no_plan", "robot": "R2", "reason": "no_winning_controller",
                "attempts": [{"target": "rank 7"}, {"target": "rank 8"}]}]
    decision = [{"type": "decision", "robot": "R2", "target": "rank 9"}]
    _narrating(monkeypatch, lambda step: {"status": "R2: synthesizing target rank 7",
                                          "events": no_plan if step in (2, 3, 5) else decision if step == 4 else []})
    res = run("simulate", ROOMS, "--team", REPO / "configs/teams/duo.yaml", "--planner", "frontier",
              "--max-time", "6", "-o", tmp_path / "ep")
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stderr.splitlines() if "R2" in ln]
    why = "R2: no plan, no target has a controller that reaches it from here (tried rank 7, rank 8)"
    assert lines == ["frontier: t = 1 s: R2: synthesizing target rank 7",
                     f"frontier: t = 3 s: {why}; it stays parked and tries again later",
                     "frontier: t = 3 s: R2: synthesizing target rank 7",  # its next attempt is news again
                     f"frontier: t = 6 s: {why}; it stays parked and tries again later",
                     "frontier: t = 6 s: R2: synthesizing target rank 7"], res.stderr


def test_compose_says_when_its_search_starts(tmp_path):
    m, targets = tmp_path / "map.npz", tmp_path / "targets.json"
    team = REPO / "configs/teams/paper3.yaml"
    assert run("ingest", PARTIAL, "-o", m).exit_code == 0
    assert run("targets", m, "--team", team, "-o", targets).exit_code == 0
    ctrls = []
    for rid, robot in (("R1", "r1_unicycle"), ("R2", "r2_omni"), ("R3", "r3_omni")):
        ctrls.append(f"{rid}={tmp_path / (rid + '.npz')}")
        res = run("synth", m, "--robot", REPO / f"configs/robots/{robot}.yaml", "--targets", targets, "--id", rid,
                  "-o", tmp_path / f"{rid}.npz")
        assert res.exit_code == 0, res.output
    poses = tmp_path / "poses.json"
    poses.write_text('{"R1": [1.0, 1.0, 0.0], "R2": [3.0, 1.0], "R3": [3.0, 3.0]}')
    res = run("compose", *ctrls, "--team", team, "--poses", poses, "--map", m, "-o", tmp_path / "joint.npz")
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines()[0] == "compose: planning R1, R2, R3 against 0 reserved plan(s)"
    res = run("compose", *ctrls, "--team", team, "--poses", poses, "--map", m, "-o", tmp_path / "paper.npz",
              "--coordination", "paper")
    assert res.exit_code == 0, res.output
    first = res.stderr.splitlines()[0]
    assert first.startswith("symexp compose: searching a joint strategy for R1, R2, R3 (strategy auto")
    assert run("compose", *ctrls, "--team", team, "--poses", poses, "--map", m, "-o", tmp_path / "j.npz",
               "-q").stderr == ""
