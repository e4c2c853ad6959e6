# Ideal motors (crazyflie_rotorpy), for the exact boundary: the PD cascade with no attitude damping
# (kd = 0 on roll and pitch). The attitude loops become undamped oscillators: the closed loop is on (or just
# beyond) the stability boundary. With the measured `crazyflie`'s 72 ms motor lag there is no boundary left
# to sit on: it is unstable (--set vehicle=crazyflie).
name: teaching-no-attitude-damping
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 1]}
controller:
  type: pd_cascade
  position: {kp: [4, 4, 9], kd: [4, 4, 6]}
  attitude: {kp: [200, 200, 60], kd: [0, 0, 15]}
simulation: {duration: 3.0, initial_offset: {attitude_deg: [5, 0, 0]}}
steps:
  - {axis: x, size: 0.2}
