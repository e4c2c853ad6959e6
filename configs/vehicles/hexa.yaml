# A custom hexarotor (illustrative numbers, scaled from the Hummingbird): six rotors at 60 deg spacing.
name: hexa-demo
source: "illustrative; inertia and rotor constants scaled from RotorPy hummingbird_params.py"
mass: 0.8
inertia: [6.0e-3, 6.0e-3, 1.1e-2]
k_thrust: 5.57e-6
k_moment: 1.36e-7
rotor_speed: {min: 0.0, max: 1200.0}
motor_time_constant: 0.01
rotors:
  layout: custom
  positions: [[0.2, 0.0, 0.0], [0.1, 0.17320508, 0.0], [-0.1, 0.17320508, 0.0],
              [-0.2, 0.0, 0.0], [-0.1, -0.17320508, 0.0], [0.1, -0.17320508, 0.0]]
  yaw_signs: [1, -1, 1, -1, 1, -1]
