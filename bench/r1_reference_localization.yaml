# The synthesis benchmark's reference problem (bench/r1_reference.yaml) for a robot that localizes with error
# (issue 22): the bound of the issue, [0.05 m, 0.05 m, 0.05 rad], and the smooth localizer's rate bound of
# configs/teams (0.01 m/s, 0.01 m/s, 0.005 rad/s). bench_synth.py also runs it with a 0.02 rad heading bound.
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
localization: [0.05, 0.05, 0.05]
localization_rate: [0.01, 0.01, 0.005]
