# Expected to FAIL (exit 1), on ideal motors (crazyflie_rotorpy, the gain alone): pure proportional
# attitude control (kd = 0) has no attitude damping.
name: attitude-p-only
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 2]}
controller:
  type: pd_cascade
  position: {kp: [4, 4, 9], kd: [4, 4, 6]}
  attitude: {kp: [200, 200, 60], kd: [0, 0, 15]}
simulation: {duration: 3.0, initial_offset: {position: [0.2, 0.0, 0.0]}, bounds: {position: 3.0, velocity: 10.0, rate: 60.0}}
steps:
  - {axis: x, size: 0.2}
