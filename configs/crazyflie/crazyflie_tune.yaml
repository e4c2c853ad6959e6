# A teaching case for `quadctl tune` over the Crazyflie firmware's own parameters: the tune of
# crazyflie_tuned.yaml with the rate loop's D gain back at its stock 2.5, so the rate loop's phase margin
# (and the roll and pitch axes') falls below 45 deg on the measured Crazyflie. Search the D gain of both
# axes together, in firmware units, then hand the result back to the vehicle:
#   quadctl tune configs/crazyflie/crazyflie_tune.yaml \
#       --tune "controller.params.pid_rate.roll_kd,pitch_kd:2:10" --budget 8 -o tuned.yaml
#   quadctl export tuned.yaml --to crazyflie -o tune.txt
name: crazyflie-pid-tune
description: >
  The Crazyflie's PID cascade with too little rate-loop D for the measured motor lag: quadctl tune finds
  the firmware's pid_rate.roll_kd / pitch_kd that meet the margins on every loop and axis.
vehicle: crazyflie
controller:
  type: crazyflie
  params:
    pid_rate.roll_kp: 200        # stock 250
    pid_rate.roll_ki: 400        # stock 500
    pid_rate.roll_kd: 2.5        # stock: the rate loop's D, tuned below
    pid_rate.pitch_kp: 200
    pid_rate.pitch_ki: 400
    pid_rate.pitch_kd: 2.5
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
