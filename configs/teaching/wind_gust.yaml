# Teaching case: a 50 mN wind gust (about a fifth of the Crazyflie's weight) across the hover of the
# measured Crazyflie: the default lag-aware LQR rides it out within its 25 deg tilt requirement (13 deg),
# with the reviewer's margins.
name: teaching-wind-gust
vehicle: crazyflie
hover: {position: [0, 0, 1]}
controller:
  type: lqr
  rate_hz: 500
  input: wrench
  design_model: lag_augmented
  bryson:
    max_state: {position: [0.2, 0.2, 0.2], attitude_deg: [15, 15, 15], velocity: [1.0, 1.0, 1.0], body_rates: [3.0, 3.0, 3.0]}
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]
simulation:
  delay_steps: 1
  duration: 5.0
  disturbances:
    - {kind: pulse, target: force, frame: world, vector: [0.05, 0.0, 0.0], start: 1.0, end: 2.0}
steps:
  - {axis: x, size: 0.3}
requirements:
  # A reviewer's margins.
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  min_damping: 0.5
  max_tilt_deg: 25
  max_steady_state_error: 0.01
