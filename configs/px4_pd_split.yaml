# PX4-style cascade on the 1 kg SIH quad: attitude P -> body-rate PI at 250 Hz, 50 ms motor lag.
# Motor lag flown: 50 ms (px4-quadx), in the analysis and the simulation; the split PD cascade is placed on the rigid body,
# and it leaves a worst input phase margin of 37.7 deg (below a reviewer's 45: design_model:
# lag_augmented is the design that models the lag).
name: px4-cascade-split
vehicle: px4-quadx
hover: {position: [0, 0, 5]}
controller:
  type: pd_cascade
  rate_hz: 250
  position: {wn: [1.2, 1.2, 2.0], zeta: [0.9, 0.9, 0.9], ki: [0.0, 0.0, 0.3]}
  attitude: {mode: split, kp: [4.0, 4.0, 2.0], rate_p: [14.0, 14.0, 8.0], rate_i: [2.0, 2.0, 0.5]}
  max_tilt_deg: 35
simulation:
  duration: 10.0
  initial_offset: {position: [1.0, 0.0, 0.0], rates: [1.0, 0.0, 0.0]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 2.0}
  - {axis: z, size: 1.0}
requirements:
  min_damping: 0.3
