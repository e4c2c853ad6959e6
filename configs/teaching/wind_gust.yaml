# Teaching case: a (1 - cos) wind gust of 50 mN (about a fifth of the Crazyflie's weight) across the hover:
# the LQR rides it out within its 25 deg tilt requirement.
name: teaching-wind-gust
vehicle: crazyflie_rotorpy   # ideal motors: one effect at a time (configs/README.md)
hover: {position: [0, 0, 1]}
controller:
  type: lqr
  rate_hz: 500
  bryson:
    max_state: {position: [0.2, 0.2, 0.2], attitude_deg: [15, 15, 15], velocity: [1.0, 1.0, 1.0], body_rates: [3.0, 3.0, 3.0]}
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]
simulation:
  duration: 5.0
  disturbances:
    - {kind: pulse, target: force, frame: world, vector: [0.05, 0.0, 0.0], start: 1.0, end: 2.0}
steps:
  - {axis: x, size: 0.3}
requirements:
  max_tilt_deg: 25
  max_steady_state_error: 0.01
