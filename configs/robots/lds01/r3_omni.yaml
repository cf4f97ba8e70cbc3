# Demo copy of ../r3_omni.yaml with the TurtleBot3's own LDS-01 lidar (3.5 m) instead of the 8 m lidar.
# The paper's R3: an omnidirectional robot built on TurtleBot3 hardware (section IV-A).
# x+ = x + tau vx, y+ = y + tau vy, plus a bounded disturbance.
model: omni
radius: 0.113            # circumscribed radius of the footprint, m
eta: [0.1, 0.1]          # state quantization, m
inputs:
  vx: {min: -0.22, max: 0.22, step: 0.02}   # m/s
  vy: {min: -0.22, max: 0.22, step: 0.02}   # m/s
disturbance: [0.005, 0.005]   # bound on the additive model error per step, m
sampling_time: 1.0       # s
reach: interval
sensor: {range: 3.5, beams: 360, noise: 0.0}   # TurtleBot3 LDS-01 lidar: 3.5 m range, 1 degree steps
