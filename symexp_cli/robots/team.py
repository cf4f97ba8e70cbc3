"""Teams of robots and their poses (paper sections II-C, III-A, III-C; README, File formats, "Team").

A team file (``configs/teams/*.yaml``) lists the robots of the multi-robot system with their models and start
poses, and the parameters the multi-robot stages share:

.. code-block:: yaml

    robots:
      - {id: R1, robot: ../robots/r1_unicycle.yaml, start: [1.0, 1.0, 0.0]}   # path relative to this file
      - {id: R2, robot: ../robots/r2_omni.yaml, start: [2.0, 1.0]}             # theta defaults to 0
    distance:
      d_margin: 0.1            # m; d_ij = r_i + r_j + d_margin for every pair not listed below
      overrides: {R1-R2: 0.5}  # m; explicit d_ij (must be >= r_i + r_j, so separation means no contact)
    gamma: 0.5                 # in (0, 1], section III-C
    tau_win: 0.15              # m, half-side of the target window T (paper eq. 4); >= every robot radius
    phi_win: 0.3               # m, frontier window margin (paper eq. 3); > every robot radius
    targets_per_robot: 5       # at most this many ranked targets per robot (SFTD)
    first_step_speed: 0.04     # m/s: speed bound of a plan's first step from a target window; S is computed
                               # for these inputs only, so targets fit narrow places (null: no bound)
    min_frontier_m: 0.5        # m: the stopping rule (maps.completion): frontier clusters shorter than this,
    min_gain_m2: 0.1           # m^2: or from which a scan could reveal no more than this, are done (0, 0: strict)
    people: {max_speed: 1.0, radius: 0.25, assume: seen}   # the symbolic planner's assumption about people

``people`` (issue 24; optional): the symbolic planner's assumption about the people in the building, that no
person walks faster than ``max_speed`` (m/s) or is wider than a disc of ``radius`` (m, default 0.25);
``assume``: ``seen`` (guard against the people the team has detected, default) or ``unobserved`` (also against
a person in any free cell no robot observes now); ``plan_steps`` (default 3): how many steps of a new plan
must keep clear of the people's tubes (``exploration.people_guard``). Without the block the planner ignores
people.

Defaults: ``d_margin`` 0.1 m, ``gamma`` 0.5, ``tau_win`` ``max(0.15, largest radius)`` (the paper requires
``tau_win >= r_i``; 0.15 m makes ``T`` 0.3 m wide, which holds at least two whole 0.1 m synthesis cells per
axis wherever it lies), ``phi_win`` 0.3 m (a frontier must lie within ``phi_win`` of ``T u S``; it has to
exceed the radius because the cells within the radius of ``T u S`` must be free), ``targets_per_robot`` 5,
``min_frontier_m`` 0.5 m (explore_lite's ``min_frontier_size``) and ``min_gain_m2`` 0.1 m^2: the stopping rule
every planner shares (``maps.completion``).

Ids are letters, digits and underscores (they name files such as ``ctrl/R1.npz`` and the ``R1-R2`` keys).
Poses are ``(x, y, theta)`` arrays in world metres and radians, ``theta`` wrapped to ``[-pi, pi)``.
Every configuration error is an ``InputError`` naming the file and the key.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import check_keys, check_mapping, check_number, check_pose, number_at
from ..errors import InputError
from ..fileio import read_json, read_yaml
from ..maps.completion import DEFAULT_MIN_FRONTIER_M, DEFAULT_MIN_GAIN_M2, StoppingRule
from .robot import RobotConfig, load_robot

DEFAULT_D_MARGIN = 0.1
DEFAULT_GAMMA = 0.5
DEFAULT_TAU_WIN = 0.15
DEFAULT_PHI_WIN = 0.3
DEFAULT_TARGETS_PER_ROBOT = 5
DEFAULT_FIRST_STEP_SPEED = 0.04
PEOPLE_ASSUMPTIONS = ("seen", "unobserved")
DEFAULT_PERSON_RADIUS = 0.25
DEFAULT_PLAN_STEPS = 3
_ID = re.compile(r"^[A-Za-z0-9_]+$")


@dataclass(frozen=True)
class RobotEntry:
    """One robot of a team: its ``id``, validated model ``robot``, ``start`` pose ``(3,)`` and model file."""

    id: str
    robot: RobotConfig
    start: np.ndarray
    path: str

    @property
    def radius(self) -> float:
        return float(self.robot.radius)


@dataclass(frozen=True)
class PeopleAssumption:
    """The team file's ``people`` block: no person is faster than ``max_speed`` (m/s) or wider than a disc of
    ``radius`` (m); ``assume`` ``seen`` or ``unobserved``; ``plan_steps`` the steps of a new plan that keep
    clear of the people's tubes (module docstring)."""

    max_speed: float
    radius: float = DEFAULT_PERSON_RADIUS
    assume: str = "seen"
    plan_steps: int = DEFAULT_PLAN_STEPS

    def to_json(self) -> dict:
        return {"max_speed": self.max_speed, "radius": self.radius, "assume": self.assume,
                "plan_steps": self.plan_steps}


def people_assumption(data, path=None) -> PeopleAssumption | None:
    """The validated ``people`` block (None when absent); errors name the file and the key."""
    if data is None:
        return None
    check_mapping(data, "people", path, "a mapping {max_speed, radius, assume, plan_steps}")
    check_keys(data, ("max_speed", "radius", "assume", "plan_steps"), path, "people")
    assume = data.get("assume", "seen")
    if assume not in PEOPLE_ASSUMPTIONS:
        raise InputError(f"expected one of {', '.join(PEOPLE_ASSUMPTIONS)}, got {assume!r}", path, "people.assume")
    return PeopleAssumption(
        max_speed=number_at(data, "max_speed", path, prefix="people.", nonnegative=True, maximum=10.0),
        radius=number_at(data, "radius", path, default=DEFAULT_PERSON_RADIUS, prefix="people.", positive=True,
                         maximum=5.0),
        assume=assume,
        plan_steps=number_at(data, "plan_steps", path, default=DEFAULT_PLAN_STEPS, prefix="people.",
                             nonnegative=True, integer=True, maximum=1000))


@dataclass(frozen=True)
class Team:
    """A validated team (README, File formats).

    ``d`` maps both orders ``(id_i, id_j)`` of every pair of distinct ids to the prescribed distance ``d_ij``
    in metres (section III-C); ``tau_win``, ``phi_win`` in metres; ``source`` is the parsed YAML, so outputs
    can record what made them.
    """

    robots: list[RobotEntry]
    d: dict
    gamma: float
    tau_win: float
    phi_win: float
    targets_per_robot: int
    first_step_speed: float | None = DEFAULT_FIRST_STEP_SPEED
    min_frontier_m: float = DEFAULT_MIN_FRONTIER_M
    min_gain_m2: float = DEFAULT_MIN_GAIN_M2
    people: PeopleAssumption | None = None
    path: str | None = None
    source: dict = field(default_factory=dict, compare=False)

    @property
    def stopping_rule(self) -> StoppingRule:
        """When this team's exploration is done (``maps.completion``)."""
        return StoppingRule(min_frontier_m=self.min_frontier_m, min_gain_m2=self.min_gain_m2)

    @property
    def ids(self) -> list[str]:
        return [entry.id for entry in self.robots]

    def entry(self, robot_id: str) -> RobotEntry:
        for entry in self.robots:
            if entry.id == robot_id:
                return entry
        raise KeyError(robot_id)

    def d_ij(self, i: str, j: str) -> float:
        """Prescribed distance between robots ``i`` and ``j`` (ids, ``i != j``), metres."""
        if i == j:
            raise ValueError("d_ij is defined for two different robots")
        return self.d[(i, j)]

    def start_poses(self) -> dict[str, np.ndarray]:
        """The start pose ``(3,)`` of every robot, by id."""
        return {entry.id: entry.start.copy() for entry in self.robots}


# --------------------------------------------------------------------------------------------------- parsing
def team_from_dict(data: dict, path=None) -> Team:
    """Validate a team mapping (the contents of a ``configs/teams/*.yaml``); robot paths are relative to
    ``path``'s folder (or the working directory when ``path`` is None)."""
    base = Path(path).parent if path is not None else Path(".")
    check_mapping(data, None, path, "a team mapping {robots, distance, ...}")
    robots_spec = data.get("robots")
    if not isinstance(robots_spec, list) or not robots_spec:
        raise InputError("expected a non-empty list of {id, robot, start}", path, "robots")
    check_keys(data, ("robots", "distance", "gamma", "tau_win", "phi_win", "targets_per_robot", "first_step_speed",
                      "min_frontier_m", "min_gain_m2", "people"), path)
    entries: list[RobotEntry] = []
    for q, spec in enumerate(robots_spec):
        key = f"robots[{q}]"
        if not isinstance(spec, dict):
            raise InputError("expected a mapping {id, robot, start}", path, key)
        rid = spec.get("id")
        if not isinstance(rid, str) or not _ID.match(rid):
            raise InputError(f"id must be letters, digits or underscores, got {rid!r}", path, f"{key}.id")
        if rid in {e.id for e in entries}:
            raise InputError(f"duplicate robot id {rid!r}", path, f"{key}.id")
        robot_ref = spec.get("robot")
        if not isinstance(robot_ref, str) or not robot_ref:
            raise InputError("expected the path of a robot model YAML", path, f"{key}.robot")
        robot_path = Path(robot_ref)
        if not robot_path.is_absolute():
            robot_path = base / robot_path
        if not robot_path.exists():
            raise InputError(f"robot file {robot_ref!r} not found (looked for {robot_path})", path,
                             f"{key}.robot")
        robot = load_robot(robot_path)
        if "start" not in spec:
            raise InputError("missing key", path, f"{key}.start")
        start = check_pose(spec["start"], f"{key}.start", path)
        check_keys(spec, ("id", "robot", "start"), path, key)
        entries.append(RobotEntry(id=rid, robot=robot, start=start, path=str(robot_path)))

    radius = {e.id: e.radius for e in entries}
    distance = data.get("distance")
    distance = {} if distance is None else distance
    check_mapping(distance, "distance", path, "a mapping {d_margin, overrides}")
    check_keys(distance, ("d_margin", "overrides"), path, "distance")
    margin = number_at(distance, "d_margin", path, default=DEFAULT_D_MARGIN, prefix="distance.", nonnegative=True)
    d = {}
    for a in entries:
        for b in entries:
            if a.id != b.id:
                d[(a.id, b.id)] = a.radius + b.radius + float(margin)
    overrides = distance.get("overrides")
    overrides = {} if overrides is None else overrides
    check_mapping(overrides, "distance.overrides", path, "a mapping {Ri-Rj: d_ij}")
    for pair, value in overrides.items():
        key = f"distance.overrides.{pair}"
        ids = str(pair).split("-")
        if len(ids) != 2 or ids[0] == ids[1] or not all(i in radius for i in ids):
            raise InputError(f"expected a pair of two different team ids like R1-R2, got {pair!r}", path, key)
        value = check_number(value, key, path)
        contact = radius[ids[0]] + radius[ids[1]]
        if value < contact:
            raise InputError(f"d_ij = {value} is below r_i + r_j = {contact:g}: separated robots could touch",
                             path, key)
        d[(ids[0], ids[1])] = d[(ids[1], ids[0])] = float(value)

    gamma = number_at(data, "gamma", path, default=DEFAULT_GAMMA, positive=True, maximum=1.0)
    largest = max(radius.values())
    tau_win = number_at(data, "tau_win", path, default=max(DEFAULT_TAU_WIN, largest), positive=True)
    if tau_win < largest:
        raise InputError(f"must be >= every robot radius (largest {largest:g}), got {tau_win}", path, "tau_win")
    phi_win = number_at(data, "phi_win", path, default=DEFAULT_PHI_WIN, positive=True)
    if phi_win <= largest:
        raise InputError(f"must exceed every robot radius (largest {largest:g}), else no frontier can lie in F; "
                         f"got {phi_win}", path, "phi_win")
    targets_per_robot = number_at(data, "targets_per_robot", path, default=DEFAULT_TARGETS_PER_ROBOT, positive=True,
                                  integer=True)
    first_step_speed = data.get("first_step_speed", DEFAULT_FIRST_STEP_SPEED)
    if first_step_speed is not None:
        first_step_speed = number_at(data, "first_step_speed", path, default=DEFAULT_FIRST_STEP_SPEED, positive=True)
    min_frontier_m = number_at(data, "min_frontier_m", path, default=DEFAULT_MIN_FRONTIER_M, nonnegative=True)
    min_gain_m2 = number_at(data, "min_gain_m2", path, default=DEFAULT_MIN_GAIN_M2, nonnegative=True)
    return Team(robots=entries, d=d, gamma=gamma, tau_win=tau_win, phi_win=phi_win,
                targets_per_robot=targets_per_robot, first_step_speed=first_step_speed,
                min_frontier_m=min_frontier_m, min_gain_m2=min_gain_m2,
                people=people_assumption(data.get("people"), path), path=None if path is None else str(path), source=data)


def check_separation(team: Team, poses: dict, source=None) -> None:
    """``InputError`` (naming ``source`` and the pair) when two robots' poses are closer than d_ij in the
    infinity norm: the distance guarantees of section III-C only hold for runs that start separated."""
    ids = team.ids
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            pa, pb = poses[ids[a]], poses[ids[b]]
            dist = float(np.max(np.abs(np.asarray(pa[:2], dtype=float) - np.asarray(pb[:2], dtype=float))))
            need = team.d_ij(ids[a], ids[b])
            if dist < need:
                raise InputError(f"{ids[a]} and {ids[b]} are {dist:.3f} m apart (infinity norm), closer than "
                                 f"d_ij = {need:g} m", source, f"{ids[a]}-{ids[b]}")


def load_team(path) -> Team:
    """Read and validate a team YAML; errors name the file and the key."""

    return team_from_dict(read_yaml(path), Path(path))


def load_poses(path, team: Team) -> dict[str, np.ndarray]:
    """Read a poses file (JSON if it ends in ``.json``, else YAML): ``{id: [x, y] | [x, y, theta]}``.

    Returns a ``(3,)`` pose for every robot of ``team``; a missing theta is the team start's theta. An id
    that is not in the team, a robot without a pose, or a malformed pose is an ``InputError`` naming the file.
    """

    path = Path(path)
    data = read_json(path) if path.suffix.lower() == ".json" else read_yaml(path)
    poses = {}
    for rid, value in data.items():
        if rid not in team.ids:
            raise InputError(f"robot id {rid!r} is not in the team {team.ids}", path, str(rid))
        poses[rid] = check_pose(value, str(rid), path, default_theta=float(team.entry(rid).start[2]))
    missing = [rid for rid in team.ids if rid not in poses]
    if missing:
        raise InputError(f"no pose for robot(s) {missing}", path)
    return poses
