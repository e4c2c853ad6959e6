# 3DR Iris quad X (1.5 kg), as PX4's Gazebo Classic simulation flies it: the vehicle of PX4's SITL
# airframes 10016 (gazebo-classic_iris) and of the ULogs in tests/data/px4-logs.
# Source: PX4-SITL_gazebo-classic, models/iris/iris.sdf.jinja (BSD-3):
#   base_link mass 1.5 kg, inertia ixx = iyy = 0.029125, izz = 0.055225 kg m^2 (the rotor, IMU and
#   GPS links, about 0.04 kg together, are left out: under 3 % of the mass);
#   motorConstant 5.84e-06 N/(rad/s)^2, momentConstant 0.06 m (k_moment = 0.06 * 5.84e-06);
#   rotors at (x, y) = (0.13, -0.22), (-0.13, 0.2), (0.13, 0.22), (-0.13, -0.2) m (FLU),
#   turning ccw, ccw, cw, cw (a ccw rotor's drag torque on the body is -z: yaw sign -1);
#   mavlink_interface: rotor speed = 100 + 1000 u rad/s (zero_position_armed 100, input_scaling 1000),
#   maxRotVelocity 1100 rad/s.
# Motor lag: timeConstantUp 0.0125 s, timeConstantDown 0.025 s (a simulator's values, not measured);
#   quadctl's one first-order lag takes their mean, 0.01875 s.
# PX4's own allocator geometry for this airframe (CA_ROTOR*_PX/PY 0.1515/0.245 and -0.1515/0.1875 m)
#   differs from the model's rotor positions; an imported tune allocates with PX4's and flies this one.
name: iris
source: "PX4-SITL_gazebo-classic models/iris/iris.sdf.jinja (base_link, motor model, mavlink_interface)"
mass: 1.5                                # kg
inertia: [0.029125, 0.029125, 0.055225]  # kg m^2, principal
gravity: 9.81                            # m/s^2
k_thrust: 5.84e-6                        # N/(rad/s)^2
k_moment: 3.504e-7                       # N m/(rad/s)^2
rotor_speed: {min: 100.0, max: 1100.0}   # rad/s
motor_time_constant: 0.01875             # s (mean of the up and down time constants)
rotors:
  layout: custom
  positions: [[0.13, -0.22, 0.023], [-0.13, 0.2, 0.023], [0.13, 0.22, 0.023], [-0.13, -0.2, 0.023]]  # m
  yaw_signs: [-1, -1, 1, 1]
