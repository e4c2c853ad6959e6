# LQI on the measured Crazyflie (72 ms motor lag): integral action removes the droop of a 20 % heavier payload.
name: crazyflie-lqi-payload
# The integrators are designed with the motor lag and the one-sample computation delay in the model
# (design_model: lag_augmented) and fly with the same motor-state observer as the default LQR. The
# rigid-body LQI (design_model: rigid_body) is unstable on this vehicle: quadctl report
# configs/crazyflie_lqi.yaml --set controller.design_model=rigid_body.
vehicle: crazyflie
hover: {position: [0, 0, 1]}
controller:
  type: lqi
  rate_hz: 500
  input: wrench
  design_model: lag_augmented
  bryson:
    max_state:
      position: [0.2, 0.2, 0.2]        # m
      attitude_deg: [15, 15, 15]       # deg
      velocity: [1.0, 1.0, 1.0]        # m/s
      body_rates: [3.0, 3.0, 3.0]      # rad/s
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]   # u1 [N], Mx, My, Mz [N m]
    max_integral: [0.2, 0.2, 0.1, 1.0]          # x, y, z [m s], yaw [rad s]
simulation:
  duration: 8.0
  delay_steps: 1
  mismatch: {mass_scale: 1.2}
  initial_offset: {position: [0.0, 0.0, -0.3]}  # `quadctl simulate`: the integrator climbs back
steps:
  - {axis: z, size: 0.3}
  - {axis: x, size: 0.3}
requirements:
  # A reviewer's margins, on the flown (20 % heavier) vehicle.
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  min_damping: 0.5
  # What the integrators reach with these margins (measured: z 1.8 s / 19 %, x 4.0 s / 34 %, tilt 15 deg):
  # the x integral winds up during the step, the price of removing the payload's droop. No LQI in the family
  # swept by notebook 02 settles the x step within 2 s with these margins; the fastest overshoots past 40 %.
  max_settling_time_s: 4.5
  max_overshoot: 40
  max_tilt_deg: 25
  max_steady_state_error: 0.01
