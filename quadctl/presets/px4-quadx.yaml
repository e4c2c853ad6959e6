# Generic 1 kg PX4 quad X: the default vehicle of PX4's Simulation-In-Hardware (SIH) model.
# Source: PX4 SIH parameters (docs.px4.io, "Simulation-In-Hardware"; src/modules/simulation/sensor_sim/sih):
#   SIH_MASS = 1.0 kg, SIH_IXX = SIH_IYY = 0.025 kg m^2, SIH_IZZ = 0.030 kg m^2,
#   SIH_T_MAX = 5.0 N per rotor, SIH_Q_MAX = 0.1 N m per rotor, SIH_L_ROLL = SIH_L_PITCH = 0.2 m
#   (moment arms, so rotors at (+-0.2, +-0.2) m: arm length 0.2 * sqrt(2) m), SIH_T_TAU = 0.05 s.
# SIH is parametrised by thrust, not speed; quadctl assumes a 1000 rad/s maximum rotor speed, so
#   k_thrust = T_MAX / 1000^2 and k_moment = Q_MAX / 1000^2 (this choice does not change the dynamics).
# Motor lag: SIH_T_TAU = 0.05 s, SIH's simulated motor (a simulator default, not measured on a vehicle).
name: px4-quadx
source: "PX4 SIH default parameters (SIH_MASS, SIH_IXX.., SIH_T_MAX, SIH_Q_MAX, SIH_L_ROLL, SIH_T_TAU)"
mass: 1.0                                # kg
inertia: [0.025, 0.025, 0.030]           # kg m^2, principal
gravity: 9.81                            # m/s^2
k_thrust: 5.0e-6                         # N/(rad/s)^2
k_moment: 1.0e-7                         # N m/(rad/s)^2
rotor_speed: {min: 0.0, max: 1000.0}     # rad/s (assumed, see above)
motor_time_constant: 0.05                # s (SIH_T_TAU)
rotors:
  layout: x
  arm_length: 0.28284271247461906        # m, 0.2 * sqrt(2)
