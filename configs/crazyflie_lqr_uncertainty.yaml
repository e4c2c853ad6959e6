# The bundled default design (discrete lag-augmented LQR at 500 Hz) judged over what identification did
# not pin down: the crazyflie preset carries the 95 % intervals of its motor lag, inertias and yaw moment
# per thrust (quadctl identify -o writes them), and `uncertainty: {from: identification}` adds the worst
# case of every margin and of the damping over that box (corners, centre, compass search), judged by the
# requirements below, and the pass fraction of 59 uniform draws with its scenario bound.
name: crazyflie-lqr-over-identified-uncertainty
description: The default lag-aware LQR judged over the Crazyflie's identified uncertainty (worst case over the 95 % box).
vehicle: crazyflie
hover:
  position: [0.0, 0.0, 1.0]   # m
  yaw: 0.0                    # rad
controller:
  type: lqr
  rate_hz: 500
  input: wrench
  # The rigid-body design (design_model: rigid_body) has PM 0.4 deg on this vehicle: the motor lag
  # has to be in the design. The observer estimates the motor state from the gyro (50 Hz default).
  design_model: lag_augmented
  bryson:
    max_state:
      position: [0.2, 0.2, 0.2]        # m
      attitude_deg: [15, 15, 15]       # deg
      velocity: [1.0, 1.0, 1.0]        # m/s
      body_rates: [3.0, 3.0, 3.0]      # rad/s
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]   # u1 [N], Mx, My, Mz [N m]
simulation:
  duration: 4.0               # s per step
  physics_rate_hz: 1000
  delay_steps: 1              # controller samples
steps:
  - {axis: x, size: 0.5}      # m
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  max_settling_time_s: 2.0
  max_overshoot: 10           # percent
  max_tilt_deg: 25
  max_rotor_saturation: 0.05
uncertainty:
  from: identification
  samples: 59    # all passing: at least 95 % of the box passes, with 95 % confidence
