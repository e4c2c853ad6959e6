# Linear MPC on OSQP at 100 Hz with rotor-thrust and 15 deg tilt limits (soft).
name: crazyflie-mpc
# Ideal motors (crazyflie_rotorpy): the MPC's prediction model has no motor lag. On the measured
# `crazyflie` (72 ms) it is unstable (damping -0.050) and its x step diverges
# (quadctl report configs/crazyflie_mpc.yaml --set vehicle=crazyflie).
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 1]}
controller:
  type: mpc
  rate_hz: 100
  horizon: 20
  Q: [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
  R: [10, 1.0e+4, 1.0e+4, 1.0e+4]
  terminal: dare
  max_tilt_deg: 15
  soft: {weight: 1.0e+4}
simulation:
  duration: 5.0
  # `quadctl simulate` flies back from here: 0.5 m off and 20 deg rolled, against the 15 deg limit.
  initial_offset: {position: [0.5, 0.0, 0.0], attitude_deg: [20, 0, 0]}
steps:
  - {axis: x, size: 1.0}
  - {axis: z, size: 0.5}
requirements:
  min_damping: 0.5
  max_tilt_deg: 16
