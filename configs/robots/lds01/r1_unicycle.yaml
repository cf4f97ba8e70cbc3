# Demo copy of ../r1_unicycle.yaml with the TurtleBot3's own LDS-01 lidar (3.5 m) instead of the 8 m lidar.
# The paper's R1: a TurtleBot3-size differential-drive robot (section IV-A).
# x+ = x + tau v cos(theta), y+ = y + tau v sin(theta), theta+ = theta + tau omega, plus a bounded disturbance.
model: unicycle
radius: 0.113            # circumscribed radius of the footprint, m (TurtleBot3 Burger: 105 mm x 89 mm half-extents)
# State quantization: x, y in m; theta = 2*pi/63 rad. 0.05 m rather than 0.1 m because a cell only makes
# progress under a move longer than a cell plus the disturbance: at 0.1 m that needs v >= 0.11 m/s, a
# turning radius (v / omega_max) of 1 m, too wide to turn in a 2 m room; at 0.05 m it is about 0.55 m.
eta: [0.05, 0.05, 0.09973310011396169]
states:
  theta: {min: -3.141592653589793, max: 3.141592653589793, periodic: true}
inputs:
  v:     {min: -0.22, max: 0.22, step: 0.02}   # m/s, TurtleBot3 limit
  omega: {min: -0.11, max: 0.11, step: 0.01}   # rad/s
disturbance: [0.005, 0.005, 0.002]   # bound on the additive model error per step (m, m, rad)
sampling_time: 1.0       # s; the paper's step model is the tau = 1 discretization
reach: interval          # interval | growth_bound
sensor: {range: 3.5, beams: 360, noise: 0.0}   # TurtleBot3 LDS-01 lidar: 3.5 m range, 1 degree steps
