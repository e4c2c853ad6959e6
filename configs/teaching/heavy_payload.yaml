# Teaching case: the default lag-aware LQR (no integral action) on the measured Crazyflie, flown 30 %
# heavier. Stable with the reviewer's margins (PM 54.5 deg), but the altitude sags 11 cm against the 2 cm
# requirement: compare configs/crazyflie_lqi.yaml, whose integrators remove the offset.
name: teaching-heavy-payload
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
  duration: 4.0
  mismatch: {mass_scale: 1.3}
steps:
  - {axis: z, size: 0.5}
requirements:
  # A reviewer's margins.
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  min_damping: 0.5
  max_steady_state_error: 0.02
