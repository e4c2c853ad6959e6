# Linear MPC on the Hummingbird at 50 Hz with a soft 20 deg tilt limit.
# Motor lag flown: 5 ms (hummingbird), in the analysis and the simulation; the rigid-body MPC does not model it
# (worst input phase margin 50.5 deg with it).
name: hummingbird-mpc
vehicle: hummingbird
hover: {position: [0, 0, 2]}
controller:
  type: mpc
  rate_hz: 50
  horizon: 15
  Q: [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
  R: [0.1, 100, 100, 100]
  max_tilt_deg: 20
  soft: {weight: 1.0e+4}
simulation:
  duration: 6.0
  initial_offset: {position: [1.0, 0.0, 0.0]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 1.5}
requirements:
  max_tilt_deg: 21
