"""Tests of `symexp sweep` and ``experiments.sweep``: spec validation, the local spawn pool, a real Dask cluster
(a scheduler and two workers started here as separate processes on 127.0.0.1), resumability and failures.

Every sweep here is configs/sweeps/tiny.yaml or a variant of it: one small arena, the two baselines, 40
simulated seconds per episode (about a second of wall time each).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from symexp_cli.cli import main
from symexp_cli.experiments.results import WALL_TIME_COLUMNS, episode_name
from symexp_cli.experiments.sweep import run_sweep
from symexp_cli.experiments.sweep_spec import load_sweep_spec
from symexp_cli.maps.occupancy import OccupancyMap
from symexp_cli.maps.ros_yaml import save_ros_map

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "sweeps" / "tiny.yaml"
PAPER = REPO / "configs" / "sweeps" / "paper.yaml"
ROOMS = REPO / "maps" / "arena_rooms" / "arena_rooms.yaml"
DUO = REPO / "configs" / "teams" / "duo.yaml"
WAIT_S = 60.0


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def tiny_spec(tmp_path: Path, name: str = "spec.yaml", **changes) -> Path:
    """A copy of tiny.yaml with absolute paths, written into tmp_path, with top-level keys changed."""
    data = yaml.safe_load(TINY.read_text())
    data["team"] = str(DUO)
    data["maps"][0]["path"] = str(ROOMS)
    data.update(changes)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def read_summary(path: Path, drop_wall: bool = True) -> list[dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if drop_wall:
        rows = [{k: v for k, v in r.items() if k not in WALL_TIME_COLUMNS} for r in rows]
    return rows


def episode_dirs(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "episodes").iterdir())


# ------------------------------------------------------------------------------------------- the specs
def test_bundled_specs_parse():
    tiny = load_sweep_spec(TINY)
    names = [e.name for e in tiny.episodes()]
    assert names == ["rooms__west__frontier__seed0", "rooms__west__rrt__seed0",
                     "rooms__r1__frontier__seed0", "rooms__r1__rrt__seed0"]
    again = load_sweep_spec(TINY)  # the random start set is drawn from its seed: the same every time
    assert again.maps[0].start_sets[1].poses == tiny.maps[0].start_sets[1].poses
    # the stopping rule: the spec's min_frontier_m over the team's, the team's min_gain_m2
    assert tiny.episodes()[0].task()["stopping_rule"] == {"min_frontier_m": 0.3, "min_gain_m2": 0.1}

    paper = load_sweep_spec(PAPER)
    assert [m.name for m in paper.maps] == ["arena_rooms", "arena_corridor", "arena_blocks"]
    assert [len(m.start_sets) for m in paper.maps] == [5, 5, 5]
    assert paper.planners == ("symbolic", "frontier", "rrt")
    assert paper.team.ids == ["R1", "R2", "R3"]
    assert len(paper.episodes()) == 45
    assert paper.episodes()[0].name == episode_name("arena_rooms", "spread", "symbolic", 0)


def _unreachable_map(tmp_path: Path) -> Path:
    """Two rooms separated by a full wall."""
    occ = np.zeros((40, 80), dtype=np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = 1
    occ[:, 39:41] = 1
    save_ros_map(OccupancyMap(occ, 0.05, (0.0, 0.0)), tmp_path / "split.yaml")
    return tmp_path / "split.yaml"


@pytest.mark.parametrize("case, key, words", [
    ("in_wall", "maps[0].starts[0].poses.R1", "inside an obstacle"),
    ("too_close", "maps[0].starts[0].poses.R1-R2", "closer than d_ij"),
    ("unreachable", "maps[0].starts[0].poses.R1", "not mutually reachable"),
    ("missing_robot", "maps[0].starts[0].poses", "no pose for robot"),
    ("unknown_robot", "maps[0].starts[0].poses.R9", "not in the team"),
    ("unknown_key", "planner", "unknown key"),
    ("no_max_time", "max_time", "missing key"),
    ("bad_seeds", "seeds[0]", "whole number"),
    ("bad_planner", "planners[1]", "expected a name"),
    ("random_without_seed", "maps[0].starts[1].seed", "missing key"),
    ("duplicate_start_sets", "maps[0].starts[1]", "used twice"),
    ("missing_map", "maps[0].path", "not found"),
    ("bad_rule", "min_gain_m2", ">= 0"),
])
def test_spec_validation_errors_name_file_and_key(tmp_path, case, key, words):
    data = yaml.safe_load(TINY.read_text())
    data["team"] = str(DUO)
    m = data["maps"][0]
    m["path"] = str(ROOMS)
    west = m["starts"][0]
    if case == "in_wall":
        west["poses"]["R1"] = [0.05, 0.5]
    elif case == "too_close":
        west["poses"]["R2"] = [0.7, 0.5]
    elif case == "unreachable":
        m["path"] = str(_unreachable_map(tmp_path))
        m["starts"] = [{"name": "split", "poses": {"R1": [0.5, 1.0], "R2": [3.5, 1.0]}}]
    elif case == "missing_robot":
        del west["poses"]["R2"]
    elif case == "unknown_robot":
        west["poses"]["R9"] = [1.5, 1.5]
    elif case == "unknown_key":
        data["planner"] = "frontier"
    elif case == "no_max_time":
        del data["max_time"]
    elif case == "bad_seeds":
        data["seeds"] = [-1]
    elif case == "bad_planner":
        data["planners"] = ["frontier", "my__planner"]
    elif case == "random_without_seed":
        del m["starts"][1]["seed"]
    elif case == "duplicate_start_sets":
        m["starts"][1] = dict(west)
    elif case == "missing_map":
        m["path"] = str(tmp_path / "nowhere.yaml")
    elif case == "bad_rule":
        data["min_gain_m2"] = -1
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump(data, sort_keys=False))
    result = run("sweep", spec, "-o", tmp_path / "out")
    assert result.exit_code == 2, result.output
    message = result.stderr.strip()
    assert message.count("\n") == 0
    assert f"{spec}: {key}:" in message and words in message, message
    assert not (tmp_path / "out").exists()


def test_workers_and_scheduler_exclude_each_other(tmp_path):
    result = run("sweep", TINY, "-o", tmp_path / "out", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1")
    assert result.exit_code == 2 and "--workers" in result.stderr


# ------------------------------------------------------------------------------------- a Dask cluster
def _wait_for(predicate, what: str, procs, timeout: float = WAIT_S):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        dead = [p for p in procs if p.poll() is not None]
        if dead:
            raise RuntimeError(f"a Dask process exited (rc {dead[0].returncode}) while waiting for {what}")
        time.sleep(0.2)
    raise TimeoutError(f"no {what} after {timeout} s")


def _stop(procs: list[subprocess.Popen], grace_s: float = 10.0) -> None:
    """Stop Dask processes started in order scheduler, workers: each worker while its scheduler still answers
    (stopped together, a loaded machine can leave both waiting on each other), then the scheduler; SIGKILL
    whatever has not exited ``grace_s`` after its SIGTERM."""
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
        try:
            p.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=grace_s)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A Dask scheduler and two single-threaded workers, separate processes on 127.0.0.1; stopped by pid."""
    pytest.importorskip("distributed")
    from distributed import Client

    folder = tmp_path_factory.mktemp("dask")
    scheduler_file = folder / "scheduler.json"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    procs: list[subprocess.Popen] = []
    logs = []

    def start(args, name):
        log = open(folder / f"{name}.log", "wb")
        logs.append(log)
        procs.append(subprocess.Popen([sys.executable, "-m", *args], cwd=folder, env=env, stdout=log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True))

    try:
        start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--scheduler-file", str(scheduler_file)], "scheduler")
        _wait_for(lambda: scheduler_file.is_file() and scheduler_file.stat().st_size > 0, "scheduler file", procs)
        address = json.loads(scheduler_file.read_text())["address"]
        for k in range(2):
            start(["distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                   "--nworkers", "1", "--no-nanny", "--no-dashboard", "--death-timeout", "60",
                   "--local-directory", str(folder / f"worker{k}")], f"worker{k}")
        with Client(address, timeout="30s", set_as_default=False) as client:
            client.wait_for_workers(2, timeout=WAIT_S)
        yield address, {p.pid for p in procs[1:]}
    finally:
        _stop(procs)
        for log in logs:
            log.close()


def test_local_pool_and_dask_cluster_give_identical_summaries(tmp_path, dask_cluster):
    address, worker_pids = dask_cluster
    local, dask = tmp_path / "local", tmp_path / "dask"
    r1 = run("sweep", TINY, "-o", local, "--workers", "2", "--json")
    assert r1.exit_code == 0, r1.output
    r2 = run("sweep", TINY, "-o", dask, "--scheduler", address, "--json")
    assert r2.exit_code == 0, r2.output
    for out, result in ((local, r1), (dask, r2)):
        assert json.loads(result.stdout) == {"out": str(out), "episodes": 4, "ran": 4, "skipped": 0,
                                             "failed": 0, "pending": 0}
        names = [e.name for e in load_sweep_spec(TINY).episodes()]
        assert episode_dirs(out) == sorted(names)  # no temporary folders, no error files
        assert all((out / "episodes" / n / "episode.json").is_file() for n in names)
        sweep = json.loads((out / "sweep.json").read_text())
        assert [e["name"] for e in sweep["episodes"]] == names
        assert {e["status"] for e in sweep["episodes"]} == {"done"}
        assert sweep["spec_text"] == TINY.read_text()
    # where they ran: spawned local workers with one numba thread each; the cluster's two workers
    ran_local = [e["worker"] for e in json.loads((local / "sweep.json").read_text())["episodes"]]
    ran_dask = json.loads((dask / "sweep.json").read_text())
    assert "Dask scheduler" in ran_dask["executor"]
    assert {w["pid"] for w in ran_local}.isdisjoint({os.getpid()} | worker_pids)
    assert {w["numba_threads"] for w in ran_local} == {1}
    assert {e["worker"]["pid"] for e in ran_dask["episodes"]} <= worker_pids
    rows_local, rows_dask = read_summary(local / "summary.csv"), read_summary(dask / "summary.csv")
    assert len(rows_local) == 4
    assert rows_local == rows_dask
    # and the episodes themselves: the same trajectories
    for n in names:
        assert (local / "episodes" / n / "trajectory.csv").read_bytes() == \
            (dask / "episodes" / n / "trajectory.csv").read_bytes()


# ------------------------------------------------------------------------------- resume and failures
def test_resume_runs_only_what_is_missing_and_cleans_temporary_folders(tmp_path):
    spec_path = tiny_spec(tmp_path)
    out = tmp_path / "out"
    spec = load_sweep_spec(spec_path)
    first = run_sweep(spec, out, workers=2)
    assert first.ok and len(first.ran) == 4
    names = [e.name for e in spec.episodes()]
    stamps = {n: (out / "episodes" / n / "episode.json").stat().st_mtime_ns for n in names}

    gone = names[2]
    shutil.rmtree(out / "episodes" / gone)
    stale = out / "episodes" / f".tmp-{names[0]}-999999"  # what a killed worker leaves behind
    (stale / "rounds").mkdir(parents=True)
    (stale / "trajectory.csv").write_text("t,robot\n")

    result = run("sweep", spec_path, "-o", out, "--workers", "2", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["ran"] == 1 and json.loads(result.stdout)["skipped"] == 3
    assert not stale.exists()
    assert episode_dirs(out) == sorted(names)
    for n in names:
        if n != gone:
            assert (out / "episodes" / n / "episode.json").stat().st_mtime_ns == stamps[n]
    assert len(read_summary(out / "summary.csv")) == 4

    # A complete episode that the spec would now make differently is refused, not silently kept.
    changed = tiny_spec(tmp_path, "changed.yaml", max_time=30)
    result = run("sweep", changed, "-o", out)
    assert result.exit_code == 2
    assert "episode.json: max_time_s:" in result.stderr and "new output folder" in result.stderr


def test_a_failing_episode_is_recorded_and_the_others_finish(tmp_path):
    spec_path = tiny_spec(tmp_path, planners=["frontier", "no_such_planner"])
    out = tmp_path / "out"
    result = run("sweep", spec_path, "-o", out, "--workers", "2", "--json")
    assert result.exit_code == 1, result.output
    assert json.loads(result.stdout) == {"out": str(out), "episodes": 4, "ran": 2, "skipped": 0, "failed": 2,
                                         "pending": 0}
    assert "2 episode(s) failed" in result.stderr
    for start in ("west", "r1"):
        assert (out / "episodes" / f"rooms__{start}__frontier__seed0" / "episode.json").is_file()
        bad = f"rooms__{start}__no_such_planner__seed0"
        assert not (out / "episodes" / bad).exists()
        error = json.loads((out / "episodes" / f"{bad}.error.json").read_text())
        assert error["error"]["type"] == "InputError" and "'no_such_planner' is not available" in \
            error["error"]["message"]
        assert error["task"]["planner"] == "no_such_planner"
    sweep = json.loads((out / "sweep.json").read_text())
    assert sweep["counts"] == {"done": 2, "failed": 2, "pending": 0}
    assert [e["status"] for e in sweep["episodes"]] == ["done", "failed", "done", "failed"]
    assert len(read_summary(out / "summary.csv")) == 2

    # Rerunning retries only the failed ones (and they fail again).
    again = run("sweep", spec_path, "-o", out, "--workers", "2", "--json")
    assert again.exit_code == 1
    assert json.loads(again.stdout)["skipped"] == 2 and json.loads(again.stdout)["failed"] == 2


def test_a_killed_worker_costs_only_its_own_episode(tmp_path):
    """SIGKILL the worker running one episode, twice: the pool restarts, the episodes of the workers it took
    down are retried and finish, the killed episode is recorded as failed after its second death."""
    import multiprocessing
    import signal
    import threading

    data = yaml.safe_load(TINY.read_text())
    data["team"], data["maps"][0]["path"] = str(DUO), str(ROOMS)
    data["maps"][0]["starts"] = data["maps"][0]["starts"][:1]
    data.update(max_time=300, stall_limit=300)  # rrt explores for about a second of wall time
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / "out"
    target = "rooms__west__rrt__seed0"
    killed: list[int] = []
    stop = threading.Event()

    def killer():
        deadline = time.monotonic() + WAIT_S
        while len(killed) < 2 and not stop.is_set() and time.monotonic() < deadline:
            for p in (out / "episodes").glob(f".tmp-{target}-*"):
                pid = int(p.name.rpartition("-")[2])
                ours = {c.pid for c in multiprocessing.active_children()}  # only a pool worker of this test
                if pid not in killed and pid in ours:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
            time.sleep(0.005)

    messages = []
    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        result = run_sweep(load_sweep_spec(spec_path), out, workers=2, log=messages.append)
    finally:
        stop.set()
        thread.join(timeout=10)
    assert len(killed) == 2, messages
    assert result.failed == [target] and result.ran == ["rooms__west__frontier__seed0"]
    assert sum("worker process died while running " + target in m for m in messages) == 2
    error = json.loads((out / "episodes" / f"{target}.error.json").read_text())
    assert error["error"]["type"] == "WorkerDied"
    assert episode_dirs(out) == ["rooms__west__frontier__seed0", f"{target}.error.json"]


def test_sigterm_stops_a_sweep_like_ctrl_c_and_leaves_sweep_json_consistent(tmp_path):
    import signal

    spec = tiny_spec(tmp_path, planners=["symbolic"], max_time=20)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "symexp_cli", "-q", "sweep", str(spec), "-o", str(out),
                             "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + WAIT_S
    pids = set()
    while not pids:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        if (out / "episodes").is_dir():
            pids = {int(p.name.rsplit("-", 1)[1]) for p in (out / "episodes").glob(".tmp-*")}
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, stderr
    assert b"Traceback" not in stderr
    data = json.loads((out / "sweep.json").read_text())
    assert data["finished"] is not None
    assert data["counts"]["done"] + data["counts"]["pending"] + data["counts"]["failed"] == 2
    assert not list((out / "episodes").glob(".tmp-*"))
    for pid in pids:  # the pool's workers were stopped, not orphaned
        assert not Path(f"/proc/{pid}").exists() or Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"


@pytest.mark.parametrize("address", ["tcp://", "localhost:8786", "tcp://host:0", "http://h:1"])
def test_a_malformed_scheduler_fails_at_once(tmp_path, address):
    t0 = time.monotonic()
    result = run("sweep", tiny_spec(tmp_path), "-o", tmp_path / "out", "--scheduler", address)
    assert result.exit_code == 2 and "--scheduler" in result.stderr
    assert time.monotonic() - t0 < 5
    assert not (tmp_path / "out").exists()


def test_local_workers_share_the_memory_budget(monkeypatch):
    from symexp_cli import budget
    from symexp_cli.experiments.executors import _worker_environment

    monkeypatch.delenv("SYMEXP_MAX_MEMORY", raising=False)
    monkeypatch.setattr(budget, "_LIMIT", 8 * 1024 ** 3)
    with _worker_environment(4):
        assert os.environ["SYMEXP_MAX_MEMORY"] == str(2 * 1024 ** 3)
        assert budget.parse_size(os.environ["SYMEXP_MAX_MEMORY"]) == 2 * 1024 ** 3
    assert "SYMEXP_MAX_MEMORY" not in os.environ


# --------------------------------------------------------------------------- a Dask cluster over TLS
def _make_certificates(folder: Path) -> dict:
    """A CA and one certificate for 127.0.0.1 signed by it (openssl), shared by scheduler, worker and client."""
    def ssl(*args):
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=symexp-test-ca",
        "-keyout", "ca-key.pem", "-out", "ca.pem")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1", "-keyout", "key.pem", "-out", "req.pem")
    (folder / "ext.cnf").write_text("subjectAltName = IP:127.0.0.1\n"
                                    "extendedKeyUsage = serverAuth, clientAuth\n")
    ssl("x509", "-req", "-in", "req.pem", "-CA", "ca.pem", "-CAkey", "ca-key.pem", "-CAcreateserial", "-days", "1",
        "-extfile", "ext.cnf", "-out", "cert.pem")
    return {"ca_file": "ca.pem", "cert": "cert.pem", "key": "key.pem"}


def test_a_sweep_runs_on_a_tls_cluster_with_a_security_file(tmp_path):
    pytest.importorskip("distributed")
    if shutil.which("openssl") is None:
        pytest.skip("openssl not found")
    files = _make_certificates(tmp_path)
    (tmp_path / "security.yaml").write_text(yaml.safe_dump(files))
    tls = ["--tls-ca-file", str(tmp_path / "ca.pem"), "--tls-cert", str(tmp_path / "cert.pem"),
           "--tls-key", str(tmp_path / "key.pem")]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    scheduler_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                       "--port", "0", "--protocol", "tls", "--no-dashboard", "--scheduler-file",
                                       str(scheduler_file), *tls], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, start_new_session=True))
        _wait_for(lambda: scheduler_file.is_file() and scheduler_file.stat().st_size > 0, "scheduler file", procs)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tls://")
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--host",
                                       "127.0.0.1", "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                       "--death-timeout", "60", "--local-directory", str(tmp_path / "w"), *tls],
                                      cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))
        spec = tiny_spec(tmp_path, planners=["frontier"])
        result = run("sweep", spec, "-o", tmp_path / "out", "--scheduler", address, "--security",
                     tmp_path / "security.yaml", "--json")
        assert result.exit_code == 0, result.output
        assert json.loads(result.stdout)["ran"] == 2
        refused = run("sweep", spec, "-o", tmp_path / "out2", "--scheduler", address.replace("tls://", "tcp://"))
        assert refused.exit_code == 2 and "cannot connect" in refused.stderr  # plain tcp:// is not let in
    finally:
        _stop(procs)
