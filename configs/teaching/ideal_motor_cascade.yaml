# Ideal motors: the seeds' near-hover PD cascade, continuous time, poles placed on the rigid body of
# crazyflie_rotorpy (gains as natural frequency and damping). It passes there; on the measured
# `crazyflie` (72 ms motor lag) it keeps PM 7.6 deg and damping 0.08 and fails
# (quadctl report configs/teaching/ideal_motor_cascade.yaml --set vehicle=crazyflie). The cascade placed
# for the motors is configs/crazyflie_pd_cascade.yaml.
name: crazyflie-pd-cascade-ideal-motors
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 1]}
controller:
  type: pd_cascade
  position: {wn: [2.0, 2.0, 3.0], zeta: [0.9, 0.9, 0.9]}      # rad/s, -
  attitude: {wn: [15.0, 15.0, 8.0], zeta: [0.8, 0.8, 0.8]}    # rad/s, -
  max_tilt_deg: 30
  tilt_compensation: true
simulation:
  duration: 5.0
  initial_offset: {position: [0.3, 0.3, -0.2], attitude_deg: [0, 0, 30]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 0.5}
  - {axis: y, size: -0.5}
  - {axis: z, size: 0.5}
  - {axis: yaw, size_deg: 45}
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 40
  max_settling_time_s: 3.0
  max_overshoot: 10
