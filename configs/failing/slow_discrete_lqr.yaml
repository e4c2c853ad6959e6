# Expected to FAIL (exit 1), on ideal motors (crazyflie_rotorpy, the sampling alone): aggressive LQR
# weights sampled at 25 Hz with a one-sample computation delay the design does not know about.
name: lqr-too-slow
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 2]}
controller:
  type: lqr
  rate_hz: 25
  Q: [100, 100, 100, 10, 10, 10, 10, 10, 10, 1, 1, 1]
  R: [1, 100, 100, 100]
simulation: {duration: 3.0, delay_steps: 1, initial_offset: {position: [0.2, 0.0, 0.0]}, bounds: {position: 3.0, velocity: 10.0, rate: 60.0}}
steps:
  - {axis: x, size: 0.2}
