# Bitcraze Crazyflie 2.x, X layout: the datasheet-style numbers quadctl shipped as `crazyflie`
# before the measured preset (kept for comparison; its motors are ideal, its inertia and yaw
# authority are not those measured on real Crazyflie 2.1 flights, see `crazyflie`).
# Source: RotorPy (Folk et al., 2023), rotorpy/vehicles/crazyflie_params.py, which cites
#   Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", ETH 2015, and
#   bitcraze.io "measuring propeller rpm part 3" (k_thrust from 14.5 g of thrust at 2500 rad/s).
# RotorPy lists a motor response time of 0.072 s; quadctl keeps the ideal-motor default here
# (as in the quadctl vehicle example) and studies add lag through simulation.mismatch or a vehicle file.
name: crazyflie_rotorpy
source: "RotorPy crazyflie_params.py (Foerster 2015; bitcraze.io)"
mass: 0.030                              # kg
inertia: [1.43e-5, 1.43e-5, 2.89e-5]     # kg m^2, principal
gravity: 9.81                            # m/s^2
k_thrust: 2.3e-8                         # N/(rad/s)^2
k_moment: 7.8e-10                        # N m/(rad/s)^2
rotor_speed: {min: 0.0, max: 2500.0}     # rad/s
motor_time_constant: 0.0                 # s
rotors:
  layout: x
  arm_length: 0.043                      # m
