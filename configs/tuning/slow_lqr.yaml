# A teaching case for `quadctl tune`: the measured Crazyflie's lag-aware LQR with position weights too
# cautious, so its steps settle in 4.3 s against a 1.5 s requirement (the report fails
# max_settling_time_s), with the reviewer's margins met.
#   quadctl tune configs/tuning/slow_lqr.yaml --tune controller.bryson.max_state.position[0] \
#       --tune controller.bryson.max_state.position[2] --out tuned.yaml
name: crazyflie-lqr-slow
vehicle: crazyflie
hover: {position: [0, 0, 1]}
controller:
  type: lqr
  rate_hz: 500
  input: wrench
  design_model: lag_augmented
  bryson:
    max_state:
      position: [1.0, 1.0, 1.0]        # m: lenient, hence slow
      attitude_deg: [15, 15, 15]
      velocity: [1.0, 1.0, 1.0]
      body_rates: [3.0, 3.0, 3.0]
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]
simulation: {duration: 5.0, delay_steps: 1, initial_offset: {position: [0.5, 0.0, 0.0]}}
steps:
  - {axis: x, size: 0.5}
  - {axis: z, size: 0.5}
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  max_settling_time_s: 1.5
  max_tilt_deg: 25
  max_rotor_saturation: 0.05
