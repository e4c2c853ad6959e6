# Ideal motors: the design quadctl shipped as its default before the measured Crazyflie, a rigid-body
# discrete LQR at 500 Hz on the ideal-motor crazyflie_rotorpy preset. It passes every requirement there; on
# the measured vehicle (`--set vehicle=crazyflie`, 72 ms motor lag) it has PM 1.0 deg and fails six.
# The bundled default study (quadctl/studies/default.yaml) is this design with the lag in it.
name: crazyflie-lqr-ideal-motors
description: Rigid-body discrete LQR on the ideal-motor crazyflie_rotorpy preset (the old default).
vehicle: crazyflie_rotorpy
hover:
  position: [0.0, 0.0, 1.0]   # m
  yaw: 0.0                    # rad
controller:
  type: lqr
  rate_hz: 500
  input: wrench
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
