# Discrete LQR on the 1 kg PX4 SIH quad at 250 Hz with its 50 ms motor lag in the sampled loop.
# Motor lag flown: 50 ms (px4-quadx), in the analysis and the simulation; the rigid-body LQR does not model it,
# and it leaves a worst input phase margin of 34.9 deg (below a reviewer's 45: design_model:
# lag_augmented is the design that models the lag).
name: px4-lqr
vehicle: px4-quadx
hover: {position: [0, 0, 5]}
controller:
  type: lqr
  rate_hz: 250
  bryson:
    max_state: {position: [0.5, 0.5, 0.5], attitude_deg: [20, 20, 30], velocity: [1.5, 1.5, 1.5], body_rates: [2, 2, 2]}
    max_input: [5.0, 0.1, 0.1, 0.1]   # gentler moments: the 50 ms motor lag costs phase
simulation:
  duration: 8.0
  delay_steps: 1
  initial_offset: {position: [1.0, 0.0, 0.0], attitude_deg: [10, 0, 0]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 1.0}
requirements:
  min_damping: 0.4
  min_phase_margin_deg: 30
