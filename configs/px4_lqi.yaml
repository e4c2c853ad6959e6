# LQI on the PX4 SIH quad at 250 Hz, flown with a 0.3 N downward payload force from t = 2 s.
# Motor lag flown: 50 ms (px4-quadx), in the analysis and the simulation; the rigid-body LQI does not model it,
# and it leaves a worst input phase margin of 28.8 deg (below a reviewer's 45: design_model:
# lag_augmented is the design that models the lag).
name: px4-lqi
vehicle: px4-quadx
hover: {position: [0, 0, 5]}
controller:
  type: lqi
  rate_hz: 250
  bryson:
    max_state: {position: [0.5, 0.5, 0.5], attitude_deg: [20, 20, 30], velocity: [1.5, 1.5, 1.5], body_rates: [2, 2, 2]}
    max_input: [5.0, 0.3, 0.3, 0.1]
    max_integral: [1.0, 1.0, 0.5, 2.0]
simulation:
  duration: 10.0
  disturbances:
    - {kind: constant, target: force, frame: world, vector: [0, 0, -0.3], start: 2.0}
  initial_offset: {position: [0.0, 0.0, -0.5]}  # what `quadctl simulate` recovers from
steps:
  - {axis: z, size: 1.0}
requirements:
  min_damping: 0.3
  max_steady_state_error: 0.02
