# Motor lag flown: 50 ms (px4-quadx), in the analysis and the simulation; PX4's default tune is a hand tune, not a model of it.
# Broken one rotor at a time its worst phase margin is 56.7 deg; broken at the axis channels (the mixer's input) the yaw axis
# has 18.0 deg (Mx/My 32.9), so the study's 30 deg requirement fails on yaw: the stock tune's yaw loop, not a rotor, binds.
name: px4-default-tune
description: >
  PX4's default multicopter tune (rate, attitude, velocity and position loops at PX4's own rates)
  on the px4-quadx preset (PX4's SIH vehicle): is the stock tune stable, and with what margins?
vehicle: px4-quadx
controller:
  type: px4
  params: px4_default.params
simulation:
  physics_rate_hz: 2000      # the rate loop runs at 400 Hz (IMU_GYRO_RATEMAX): the physics rate must be a multiple
  duration: 8.0
steps:
  - {axis: x, size: 1.0}
  - {axis: z, size: 1.0}
  - {axis: yaw, size_deg: 30}
requirements:
  min_phase_margin_deg: 30
  min_gain_margin_db: 6
