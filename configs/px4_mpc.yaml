# Linear MPC on the PX4 SIH quad at 50 Hz with a soft 25 deg tilt limit. Its prediction model has no
# motor lag (50 ms on this vehicle), so the flown tilt overshoots the limit: the report shows about 30 deg.
# Motor lag flown: 50 ms (px4-quadx), in the analysis and the simulation; the rigid-body MPC does not model it,
# and it leaves a worst input phase margin of 22.5 deg (below a reviewer's 45: design_model:
# lag_augmented is the design that models the lag).
name: px4-mpc
vehicle: px4-quadx
hover: {position: [0, 0, 5]}
controller:
  type: mpc
  rate_hz: 50
  horizon: 15
  Q: [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
  R: [0.1, 10, 10, 10]
  max_tilt_deg: 25
  soft: {weight: 1.0e+4}
simulation:
  duration: 8.0
  initial_offset: {position: [2.0, 0.0, 0.0]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 2.0}
requirements:
  max_tilt_deg: 32   # the 25 deg MPC limit plus what the unmodelled motor lag adds
