# Continuous-time LQR on the 0.5 kg Hummingbird (5 ms motor lag in the analysis and the simulation).
# Motor lag flown: 5 ms (hummingbird), in the analysis and the simulation; the rigid-body LQR does not model it
# (worst input phase margin 59.5 deg with it).
name: hummingbird-lqr
vehicle: hummingbird
hover: {position: [0, 0, 2], yaw_deg: 30}
controller:
  type: lqr
  bryson:
    max_state: {position: [0.3, 0.3, 0.3], attitude_deg: [20, 20, 30], velocity: [1, 1, 1], body_rates: [3, 3, 3]}
    max_input: [2.5, 0.05, 0.05, 0.01]
simulation:
  duration: 5.0
  initial_offset: {position: [0.5, 0.0, 0.0], attitude_deg: [0, 15, 0]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 1.0}
  - {axis: yaw, size: 0.5}
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 45
