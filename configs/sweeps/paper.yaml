# The paper's comparison (section IV-B, Fig. 2): three approaches on three arenas, five starting
# configurations each, the paper's three-robot team.
#   $ symexp sweep configs/sweeps/paper.yaml -o out/paper && symexp report out/paper -o out/paper/report
# 3 arenas x 5 start sets x 3 planners x 1 seed = 45 episodes. (The paper reports "75 sets of exploration
# runs on three maps with five starting points", which does not factor into 3 x 5 x 3; add seeds for
# repeated runs from the same starts, e.g. seeds: 2.)
# Paths are relative to this file. Format: symexp_cli/sweep_spec.py (module docstring). Poses [x, y, theta]
# (m, m, rad; R2 and R3 are omnidirectional, their heading means nothing); every start set is checked
# against its map before anything runs (footprints free, d_ij = 0.326 m apart in the infinity norm,
# mutually reachable).
description: paper section IV-B, Fig. 2
team: ../teams/paper3.yaml     # R1 differential drive, R2 and R3 omnidirectional (TurtleBot3 size)
max_time: 1800                 # simulated seconds per episode
stall_limit: 300
planners: [symbolic, frontier, rrt]
seeds: [0]
maps:
  # 5 m x 4 m: west room, south-east and north-east rooms, 0.8 m doorways, two boxes.
  - path: ../../maps/arena_rooms/arena_rooms.yaml
    starts:
      - {name: spread, poses: {R1: [1.0, 1.0, 0.0], R2: [3.0, 1.0], R3: [3.0, 3.0]}}        # one per room
      - {name: west, poses: {R1: [0.5, 0.5, 0.0], R2: [1.0, 0.5], R3: [1.5, 0.5]}}
      - {name: southeast, poses: {R1: [2.5, 0.5, 1.5708], R2: [3.0, 0.5], R3: [2.5, 1.2]}}
      - {name: northeast, poses: {R1: [4.5, 3.5, 3.1416], R2: [4.0, 3.5], R3: [4.5, 3.0]}}
      - {name: northwest, poses: {R1: [0.4, 3.6, -1.5708], R2: [1.5, 3.5], R3: [1.5, 2.0]}}
  # 6 m x 4 m: east-west corridor, three bays to the south, a pillar hall to the north.
  - path: ../../maps/arena_corridor/arena_corridor.yaml
    starts:
      - {name: corridor_west, poses: {R1: [0.5, 2.0, 0.0], R2: [1.0, 2.0], R3: [1.5, 2.0]}}
      - {name: corridor_east, poses: {R1: [5.5, 2.0, 3.1416], R2: [5.0, 2.0], R3: [4.5, 2.0]}}
      - {name: bays, poses: {R1: [1.0, 0.7, 1.5708], R2: [3.0, 0.7], R3: [5.0, 0.7]}}
      - {name: hall, poses: {R1: [2.0, 3.3, 0.0], R2: [4.0, 3.3], R3: [2.0, 2.9]}}
      - {name: mixed, poses: {R1: [3.0, 2.0, 1.5708], R2: [3.0, 0.6], R3: [4.0, 3.6]}}
  # 6 m x 6 m: two long blocks (the synthesis benchmark's arena).
  - path: ../../maps/arena_blocks/arena_blocks.yaml
    starts:
      - {name: southwest, poses: {R1: [0.5, 0.5, 1.5708], R2: [1.0, 0.5], R3: [0.5, 1.0]}}
      - {name: northeast, poses: {R1: [5.5, 5.5, -1.5708], R2: [5.0, 5.5], R3: [5.5, 5.0]}}
      - {name: middle, poses: {R1: [2.75, 1.0, 1.5708], R2: [2.75, 2.5], R3: [2.75, 4.0]}}
      - {name: northwest, poses: {R1: [0.5, 5.5, 0.0], R2: [1.0, 5.5], R3: [1.5, 5.5]}}
      - {name: spread, poses: {R1: [5.5, 0.5, 3.1416], R2: [4.75, 1.0], R3: [3.0, 5.5]}}
