# A Crazyflie PID tune that meets the workbench's margins on the measured Crazyflie (72 ms motor lag),
# every cascade loop and every axis: PM >= 45 deg, GM >= 6 dB, delay margin >= 10 ms. Found from the stock
# tune (crazyflie_stock.yaml) loop by loop, inner first: more rate-loop D relative to P (the lead the motor
# lag needs at the crossover), then the attitude, velocity and position gains each below the loop inside.
# Hand it to the vehicle with: quadctl export configs/crazyflie/crazyflie_tuned.yaml --to crazyflie -o tune.txt
name: crazyflie-tuned-pid
description: >
  The Crazyflie firmware's PID cascade with a tune that meets PM 45 deg, GM 6 dB and a 10 ms delay margin
  on every loop and axis of the measured Crazyflie; the parameters not listed are stock.
vehicle: crazyflie
controller:
  type: crazyflie
  params:
    pid_rate.roll_kp: 200        # stock 250
    pid_rate.roll_ki: 400        # stock 500
    pid_rate.roll_kd: 5          # stock 2.5
    pid_rate.pitch_kp: 200
    pid_rate.pitch_ki: 400
    pid_rate.pitch_kd: 5
    pid_rate.yaw_kp: 45          # stock 120
    pid_rate.yaw_ki: 5           # stock 16.7
    pid_attitude.roll_kp: 9      # stock 6
    pid_attitude.pitch_kp: 9
    pid_attitude.yaw_kp: 3       # stock 6
    pid_attitude.yaw_kd: 0.7     # stock 0.35
    velCtlPid.vxKp: 18           # stock 25
    velCtlPid.vyKp: 18
    velCtlPid.vzKi: 5            # stock 15
    posCtlPid.xKp: 1             # stock 2
    posCtlPid.yKp: 1
    posCtlPid.zKp: 1             # stock 2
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
