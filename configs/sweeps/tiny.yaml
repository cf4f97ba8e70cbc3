# A tiny sweep for tests and a first try: one small arena, two start sets (one explicit, one random),
# the two baselines, one seed, 40 simulated seconds per episode: 4 episodes of about a second each.
#   $ symexp sweep configs/sweeps/tiny.yaml -o out/tiny && symexp report out/tiny -o out/tiny/report
# Paths are relative to this file. Format: symexp_cli/sweep_spec.py (module docstring).
description: tiny sweep (tests)
team: ../teams/duo.yaml        # R1 differential drive, R2 omnidirectional
max_time: 40                   # simulated seconds per episode
stall_limit: 30                # end as 'stalled' after 30 s without motion or map growth
min_frontier_m: 0.3            # the stopping rule: frontier clusters shorter than this are done (team: 0.5)
planners: [frontier, rrt]
seeds: [0]
maps:
  - path: ../../maps/arena_rooms/arena_rooms.yaml
    name: rooms
    starts:
      - {name: west, poses: {R1: [0.5, 0.5, 1.5708], R2: [1.0, 0.5]}}   # [x, y(, theta)] m, m, rad
      - {name: r, random: 1, seed: 7}                                  # one random start set: r1
