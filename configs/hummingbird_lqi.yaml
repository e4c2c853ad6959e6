# LQI on the Hummingbird at 200 Hz, flown 15 % heavier: the integrators hold altitude.
# Motor lag flown: 5 ms (hummingbird), in the analysis and the simulation; the rigid-body LQI does not model it
# (worst input phase margin 56.6 deg with it).
name: hummingbird-lqi
vehicle: hummingbird
hover: {position: [0, 0, 2]}
controller:
  type: lqi
  rate_hz: 200
  bryson:
    max_state: {position: [0.3, 0.3, 0.3], attitude_deg: [20, 20, 30], velocity: [1, 1, 1], body_rates: [3, 3, 3]}
    max_input: [2.5, 0.05, 0.05, 0.01]
    max_integral: [0.5, 0.5, 0.2, 1.0]
simulation:
  duration: 8.0
  mismatch: {mass_scale: 1.15}
  initial_offset: {position: [0.0, 0.0, -0.3]}  # what `quadctl simulate` recovers from
steps:
  - {axis: z, size: 0.5}
requirements:
  min_damping: 0.4
  max_steady_state_error: 0.01
