# The Crazyflie firmware's stock PID tune (bitcraze/crazyflie-firmware 2a18fc29) on the measured Crazyflie
# (72 ms motor lag), as the firmware runs it: stable, but every cascade loop misses the workbench's margins
# (its rate loop has PM 29.3 deg, its velocity loops 26.3 deg), so this study exits 1 by design.
# `quadctl tune configs/crazyflie/crazyflie_tune.yaml` finds parameters that meet them.
name: crazyflie-stock-pid
description: >
  The Crazyflie's own PID cascade with every parameter at its stock value, on the Crazyflie measured
  on real flights: the firmware's 1 kHz / 500 Hz / 100 Hz loops, its gyro filter, mixer and command
  model, with each loop's margins.
vehicle: crazyflie
controller:
  type: crazyflie            # no params: every one stock; motor_command: thrust_fraction (current firmware)
simulation:
  duration: 6.0
steps:
  - {axis: x, size: 0.5}
  - {axis: z, size: 0.3}
  - {axis: yaw, size_deg: 30}
requirements:
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  cascade:
    rate: {min_phase_margin_deg: 45, min_gain_margin_db: 6, min_delay_margin_s: 0.01}
    attitude: {min_phase_margin_deg: 45, min_gain_margin_db: 6, min_delay_margin_s: 0.01}
    velocity: {min_phase_margin_deg: 45, min_gain_margin_db: 6, min_delay_margin_s: 0.01}
