# The synthesis benchmark's reference problem (issue "fast, sound reach controllers"): the paper's R1 with all
# 529 inputs, radius 0.11 m, eta (0.1, 0.1, 2*pi/63), no disturbance (as in the reference C++ toolbox run).
model: unicycle
radius: 0.11
eta: [0.1, 0.1, 0.09973310011396169]
states:
  theta: {min: -3.141592653589793, max: 3.141592653589793, periodic: true}
inputs:
  v:     {min: -0.22, max: 0.22, step: 0.02}
  omega: {min: -0.11, max: 0.11, step: 0.01}
disturbance: [0.0, 0.0, 0.0]
sampling_time: 1.0
reach: interval
