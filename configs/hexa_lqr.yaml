# A vehicle from a file (path relative to this study) with six rotors, LQR on the rotor thrusts directly.
name: hexa-lqr-thrusts
vehicle: vehicles/hexa.yaml
hover: {position: [0, 0, 1]}
controller:
  type: lqr
  rate_hz: 200
  input: thrusts
  Q: {position: [5, 5, 5], attitude: [2, 2, 2], velocity: [1, 1, 1], body_rates: [0.2, 0.2, 0.2]}
  R: [2, 2, 2, 2, 2, 2]
simulation:
  duration: 5.0
  initial_offset: {position: [0.3, -0.2, 0.1], attitude_deg: [10, 5, 0]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 0.5}
requirements:
  min_damping: 0.4
