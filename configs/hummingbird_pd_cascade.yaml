# The near-hover PD cascade on the Hummingbird, sampled at 500 Hz.
# Motor lag flown: 5 ms (hummingbird), in the analysis and the simulation; the PD cascade is placed on the rigid body
# (worst input phase margin 59.8 deg with it).
name: hummingbird-pd-cascade
vehicle: hummingbird
hover: {position: [0, 0, 2]}
controller:
  type: pd_cascade
  rate_hz: 500
  position: {wn: [1.5, 1.5, 2.5], zeta: [1.0, 1.0, 1.0]}
  attitude: {wn: [15, 15, 6], zeta: [0.8, 0.8, 0.8]}
simulation:
  duration: 6.0
  initial_offset: {position: [0.5, -0.5, 0.0], attitude_deg: [0, 0, 20]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 1.0}
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 30
