# quadctl default study: the Crazyflie 2.1 measured on real flights (72 ms motor lag) hovering at
# 1 m under a discrete LQR at 500 Hz designed with its motor lag and one-sample computation delay
# in the model, three set-point steps and CI-style requirements.
# `quadctl report` runs this when no study is given.
name: crazyflie-lqr-500hz
description: Discrete lag-augmented LQR (Bryson weights, motor-state observer) on the measured Crazyflie, one-sample computation delay.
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
  - {axis: z, size: 0.5}      # m
  - {axis: yaw, size_deg: 30}
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  max_settling_time_s: 2.0
  max_overshoot: 10           # percent
  max_tilt_deg: 25
  max_rotor_saturation: 0.05
