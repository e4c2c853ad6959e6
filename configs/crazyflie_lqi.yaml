# LQI on the Crazyflie: integral action removes the droop of a 20 % heavier payload.
name: crazyflie-lqi-payload
# Ideal motors (crazyflie_rotorpy) so the lesson is integral action alone. On the measured
# `crazyflie` (72 ms motor lag) this rigid-body LQI is unstable (min damping -0.008, quadctl
# report configs/crazyflie_lqi.yaml --set vehicle=crazyflie): lqi has no lag-augmented design yet.
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 1]}
controller:
  type: lqi
  rate_hz: 500
  Q: {position: [10, 10, 10], attitude: [1, 1, 1], velocity: [1, 1, 1], body_rates: [0.1, 0.1, 0.1]}
  R: [10, 1.0e+4, 1.0e+4, 1.0e+4]
  Qi: [5, 5, 20, 1]
simulation:
  duration: 8.0
  mismatch: {mass_scale: 1.2}
  initial_offset: {position: [0.0, 0.0, -0.3]}  # `quadctl simulate`: the integrator climbs back
steps:
  - {axis: z, size: 0.3}
  - {axis: x, size: 0.3}
requirements:
  min_damping: 0.3
  max_steady_state_error: 0.01
