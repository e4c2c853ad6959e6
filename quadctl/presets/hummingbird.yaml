# AscTec Hummingbird research quadrotor (0.5 kg).
# Source: RotorPy (Folk et al., 2023), rotorpy/vehicles/hummingbird_params.py, which cites
#   digitalrepository.unm.edu ece_etds article 1189 and IEEE Xplore 7991501.
# RotorPy places the rotors at d(+-1, +-1)/sqrt(2), d = 0.17 m, i.e. an X layout.
# Motor lag: RotorPy's tau_m = 0.005 s, taken from the source (not measured by quadctl).
name: hummingbird
source: "RotorPy hummingbird_params.py (UNM ECE ETD 1189; IEEE 7991501)"
mass: 0.500                              # kg
inertia: [3.65e-3, 3.68e-3, 7.03e-3]     # kg m^2, principal
gravity: 9.81                            # m/s^2
k_thrust: 5.57e-6                        # N/(rad/s)^2
k_moment: 1.36e-7                        # N m/(rad/s)^2
rotor_speed: {min: 0.0, max: 1500.0}     # rad/s
motor_time_constant: 0.005               # s (RotorPy tau_m)
rotors:
  layout: x
  arm_length: 0.17                       # m
