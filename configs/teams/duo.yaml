# Two robots: the paper's R1 (differential drive) and R2 (omnidirectional).
# Start poses [x, y, theta] (m, m, rad) in the west and south-east rooms of maps/arena_rooms/arena_rooms.yaml.
robots:
  - {id: R1, robot: ../robots/r1_unicycle.yaml, start: [1.0, 1.0, 0.0]}
  - {id: R2, robot: ../robots/r2_omni.yaml, start: [3.0, 1.0, 0.0]}
distance:
  d_margin: 0.1            # m: d_ij = r_i + r_j + d_margin
gamma: 0.5
tau_win: 0.15              # m
phi_win: 0.3               # m
targets_per_robot: 5
