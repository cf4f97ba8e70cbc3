"""The paper's exploration loop in rounds, with the paper's distance-function composition (paper section III,
Problem 2.4): ``symexp simulate --planner symbolic --coordination paper``. The default planner
(``exploration.reservation_planner``) coordinates by reservations and has no round barrier.

Each round: merge the robots' maps (the simulator hands the merged map), find safe frontier targets
(``targets.sftd.detect_targets``, section III-A), synthesize one reach controller per robot for its best target
whose winning domain holds the robot (``symbolic.synthesis.synthesize``, III-B; lower ranks when it does not), compose
them with the corrected distance conditions into a joint controller (``composition.compose.compose``, III-C/D), and
execute it until every robot is in its goal set; then sense and repeat until no robot has a safe target it
can reach.

A robot without a safe frontier target in a round gets a *parking* target, the box ``pose +- tau_win``
around where it stands, so it keeps a controller (and its guarantees) while the others explore.

Beyond the paper: unknown cells that stay unknown after a robot stood in the target whose frontier window
held them (cells inside walls, grazing-angle corners no scan can reach) are *exhausted*. The round's map
marks them occupied, so they stop attracting targets and the loop terminates; marking unknown as occupied
only adds obstacles (both already are obstacles for ``Obs_i``), so every guarantee is kept.

Every round's artefacts are written under ``rounds/NNN/`` in the formats of the stand-alone commands
(``map.npz``, ``poses.json``, ``targets.json``, ``<id>.npz``, ``joint.npz``), so a round can be replayed with
``symexp targets``, ``symexp synth`` and ``symexp compose`` (tests do this).
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np

from ..composition.compose import compose
from ..composition.controlled_robot import RobotController
from ..errors import InputError, SymexpFailure
from ..fileio import write_json, write_npz
from ..formats.controller_file import value_at
from ..formats.joint_file import JointController
from ..maps.map_files import save_npz
from ..maps.occupancy import OccupancyMap
from ..symbolic.controller_files import controller_arrays
from ..symbolic.synthesis import synthesize
from ..targets.sftd import detect_targets
from ..targets.target_file import target_box


class RoundPlanner:
    """Symbolic-control exploration in rounds with the paper's composition (``--coordination paper``)."""

    name = "symbolic"

    def __init__(self, intersample: bool = True, max_combinations: int = 4):
        self.params = {"intersample": bool(intersample), "max_combinations": int(max_combinations)}
        self.team = None
        self.episode_dir = None
        self.round = 0
        self.joint = None
        self.round_targets = {}
        self.frontier_windows = []
        self.exhausted = None

    def reset(self, team, world, rng, episode_dir) -> None:
        inexact = [e.id for e in team.robots if e.robot.localization.any()]
        if inexact:
            raise InputError(f"the paper's composition (--coordination paper) assumes exact poses; robot(s) "
                             f"{inexact} have a localization error bound (use --coordination reservations)",
                             team.path, "localization")
        self.team = team
        self.episode_dir = Path(episode_dir)
        self.round = 0
        self.joint = None
        self.round_targets = {}
        self.frontier_windows = []
        self.exhausted = np.zeros(world.shape, dtype=bool)

    # ------------------------------------------------------------------------------------------------ act
    def act(self, step, merged_map, poses):
        ids = list(self.team.ids)
        states = {rid: np.asarray(p, dtype=float) for rid, p in zip(ids, poses)}
        info = {"round": self.round}
        if self.joint is None or all(self.joint.in_goal(self._model_states(states)).values()):
            t0 = time.perf_counter()
            done, round_info = self._new_round(merged_map, states)
            info = {"round": self.round, "planning_s": time.perf_counter() - t0, **round_info}
            if done:
                return [np.zeros(e.robot.model.m) for e in self.team.robots], True, info
        inputs = self.joint.inputs(self._model_states(states))
        out = []
        for entry in self.team.robots:
            u = inputs[entry.id]
            if u is None:
                raise SymexpFailure(f"robot {entry.id} left the joint controller's domain in round {self.round}: "
                                    "a guarantee was violated (please report this)")
            out.append(np.asarray(u, dtype=float))
        info["targets"] = self.round_targets
        return out, False, info

    def _model_states(self, states: dict) -> dict:
        return {e.id: states[e.id][: e.robot.model.n] for e in self.team.robots}

    # ------------------------------------------------------------------------------------------ a round
    def _new_round(self, merged_map, states: dict):
        """Targets, synthesis and composition for one round; returns (exploration complete?, info)."""

        merged_map = self._without_exhausted(merged_map)
        self.round += 1
        folder = self.episode_dir / "rounds" / f"{self.round:03d}"
        folder.mkdir(parents=True, exist_ok=True)
        save_npz(merged_map, folder / "map.npz")
        write_json(folder / "poses.json", {rid: [float(v) for v in s] for rid, s in states.items()})
        found = detect_targets(merged_map, self.team, states)
        document = found.to_json()
        write_json(folder / "targets.json", document)
        events = [{"type": "round", "round": self.round,
                   "targets": {rid: len(v) for rid, v in document["robots"].items()}}]
        if found.complete:
            events.append({"type": "exploration_complete", "round": self.round})
            return True, {"events": events, "synthesis_s": 0.0}

        t_synth = time.perf_counter()
        controllers, chosen = {}, {}
        for entry in self.team.robots:
            ctrl, rank = self._controller_for(entry, merged_map, states[entry.id], document, synthesize)
            if ctrl is None:
                raise SymexpFailure(f"round {self.round}: robot {entry.id} has neither a reachable frontier "
                                    "target nor room to park")
            if rank is None:
                events.append({"type": "parking", "robot": entry.id, "round": self.round})
            write_npz(folder / f"{entry.id}.npz", **controller_arrays(ctrl))
            controllers[entry.id] = RobotController.from_synthesis(ctrl, source=f"rounds/{self.round:03d}/{entry.id}.npz")
            chosen[entry.id] = {"rank": rank, "target": list(ctrl.target)}
            if rank is not None:
                self.frontier_windows.append(document["robots"][entry.id][rank - 1]["F"])
        if all(c["rank"] is None for c in chosen.values()):
            events.append({"type": "exploration_complete", "round": self.round,
                           "reason": "no robot can reach a safe frontier target"})
            return True, {"events": events, "synthesis_s": time.perf_counter() - t_synth}
        composition = self._compose(controllers, chosen, merged_map, states, document, events, synthesize)
        if composition is None:
            events.append({"type": "exploration_stopped", "round": self.round,
                           "reason": "no joint strategy, even with all but one robot parked"})
            return True, {"events": events, "synthesis_s": time.perf_counter() - t_synth,
                          "termination": "no_joint_strategy"}
        arrays = composition.to_arrays()
        write_npz(folder / "joint.npz", **arrays)

        self.joint = JointController(arrays)
        synthesis_s = time.perf_counter() - t_synth
        self.round_targets = {rid: list(map(float, c["target"])) for rid, c in chosen.items()}
        write_json(folder / "round.json", {"round": self.round, "chosen": chosen, "synthesis_s": synthesis_s,
                                           "composition": composition.stats})
        events.append({"type": "targets", "round": self.round, "chosen": chosen})
        return False, {"events": events, "synthesis_s": synthesis_s}

    def _compose(self, controllers, chosen, merged_map, states, document, events, synthesize):
        """Compose the round's controllers; if no joint strategy exists, park robots until one does.

        First the per-robot choices (best rank whose domain holds the robot), with compose falling back on
        lower-ranked combinations from targets.json; the round's controller files are rewritten to what
        compose used, so they replay through ``symexp compose`` without ``--targets``.

        Parking more robots removes moves from the joint game, never adds risk: a parked robot's controller
        is a reach controller to the box it already stands in. Robots are parked worst-ranked first.
        """



        poses = self._model_states(states)
        folder = self.episode_dir / "rounds" / f"{self.round:03d}"
        try:
            composition = compose(controllers, self.team, poses, occ_map=merged_map, targets=document,
                                  max_combinations=self.params["max_combinations"],
                                  intersample=self.params["intersample"])
        except SymexpFailure as failure:
            events.append({"type": "synthesis_failure", "round": self.round, "message": str(failure)[:500]})
        else:
            # compose may have fallen back on lower-ranked targets: the round's files are what it used
            for plan in composition.plans:
                target = [float(t) for t in plan.ctrl.target]
                if target != [float(t) for t in chosen[plan.id]["target"]]:
                    ctrl = synthesize(merged_map, self.team.entry(plan.id).robot, tuple(target),
                                      intersample=self.params["intersample"])
                    write_npz(folder / f"{plan.id}.npz", **controller_arrays(ctrl))
                    chosen[plan.id] = {"rank": composition.stats["ranks"].get(plan.id), "target": target}
            return composition
        movers = sorted((rid for rid, c in chosen.items() if c["rank"] is not None),
                        key=lambda rid: (-chosen[rid]["rank"], rid))
        parked = {}
        for count in range(1, len(movers)):
            for group in itertools.combinations(movers, count):
                trial = dict(controllers)
                for rid in group:
                    if rid not in parked:
                        ctrl = self._parking(self.team.entry(rid).robot, merged_map, states[rid], synthesize)
                        if ctrl is None:
                            break
                        parked[rid] = ctrl
                    trial[rid] = RobotController.from_synthesis(parked[rid], source=f"rounds/{self.round:03d}/{rid}.npz")
                else:
                    try:
                        composition = compose(trial, self.team, poses, occ_map=merged_map, targets=None,
                                              intersample=self.params["intersample"])
                    except SymexpFailure:
                        continue
                    for rid in group:
                        write_npz(folder / f"{rid}.npz", **controller_arrays(parked[rid]))
                        chosen[rid] = {"rank": None, "target": list(parked[rid].target)}
                        events.append({"type": "parking", "robot": rid, "round": self.round,
                                       "reason": "no joint strategy with its frontier target"})
                    return composition
        return None

    def _parking(self, robot, merged_map, state, synthesize):
        """A reach controller to the box ``state +- tau_win`` the robot stands in, or None."""
        w = self.team.tau_win
        box = (state[0] - w, state[0] + w, state[1] - w, state[1] + w)
        ctrl = synthesize(merged_map, robot, box, intersample=self.params["intersample"])
        return ctrl if value_at(ctrl.grid, ctrl.value, state) >= 0 else None

    def _without_exhausted(self, merged_map):
        """The merged map with the unknown cells of already visited frontier windows marked occupied."""

        occ = np.asarray(merged_map.occ)
        res, (ox, oy) = merged_map.resolution, merged_map.origin
        for (x0, y0), (x1, y1) in self.frontier_windows:
            c0, c1 = int(np.floor((x0 - ox) / res)), int(np.ceil((x1 - ox) / res))
            r0, r1 = int(np.floor((y0 - oy) / res)), int(np.ceil((y1 - oy) / res))
            window = occ[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] == -1
            self.exhausted[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] |= window
        self.frontier_windows = []
        if not self.exhausted.any():
            return merged_map
        marked = occ.copy()
        marked[self.exhausted & (occ == -1)] = 1
        return OccupancyMap(occ=marked, resolution=res, origin=(ox, oy))

    def _controller_for(self, entry, merged_map, state, document, synthesize):
        """The best-ranked target whose winning domain holds the robot; else a parking target."""
        robot = entry.robot
        for target in document["robots"].get(entry.id, []):
            ctrl = synthesize(merged_map, robot, target_box(target), intersample=self.params["intersample"])
            if value_at(ctrl.grid, ctrl.value, state) >= 0:
                return ctrl, int(target["rank"])
        return self._parking(robot, merged_map, state, synthesize), None
