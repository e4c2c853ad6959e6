# Teaching case: the default LQR (no integral action) flown 30 % heavier. Stable, but the altitude sags
# below the 2 cm requirement: compare configs/crazyflie_lqi.yaml, whose integrators remove the offset.
name: teaching-heavy-payload
vehicle: crazyflie_rotorpy   # ideal motors: one effect at a time (configs/README.md)
hover: {position: [0, 0, 1]}
controller:
  type: lqr
  rate_hz: 500
  bryson:
    max_state: {position: [0.2, 0.2, 0.2], attitude_deg: [15, 15, 15], velocity: [1.0, 1.0, 1.0], body_rates: [3.0, 3.0, 3.0]}
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]
simulation:
  duration: 4.0
  mismatch: {mass_scale: 1.3}
steps:
  - {axis: z, size: 0.5}
requirements:
  max_steady_state_error: 0.02
