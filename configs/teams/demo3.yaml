# make demo: configs/teams/paper3.yaml with the TurtleBot3 LDS-01 lidar (3.5 m range, configs/robots/lds01/).
# The paper's team (section IV-A): R1 differential drive, R2 and R3 omnidirectional, TurtleBot3-size.
# All three start in the west room of maps/arena_rooms/arena_rooms.yaml (poses [x, y, theta] in m, m, rad),
# so the team must drive through the doorways to see the two east rooms.
robots:
  - {id: R1, robot: ../robots/lds01/r1_unicycle.yaml, start: [0.5, 1.0, 0.0]}
  - {id: R2, robot: ../robots/lds01/r2_omni.yaml, start: [1.5, 0.5]}
  - {id: R3, robot: ../robots/lds01/r3_omni.yaml, start: [1.5, 3.5]}
distance:
  d_margin: 0.1            # m: d_ij = r_i + r_j + d_margin (0.326 m for two TurtleBot3-size robots)
  overrides: {}            # explicit d_ij per pair, e.g. {R1-R2: 0.5}; each must be >= r_i + r_j
gamma: 0.5                 # composition parameter in (0, 1] (section III-C)
tau_win: 0.15              # m: T = p + [-tau_win, tau_win]^2, paper eq. (4); must be >= every radius
phi_win: 0.3               # m: F = (T u S) + [-phi_win, phi_win]^2, paper eq. (3); must exceed every radius
targets_per_robot: 5       # ranked targets kept per robot by the SFTD
