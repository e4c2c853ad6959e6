# Bitcraze Crazyflie 2.1 (27 g, brushed motors), measured on real flights.
# Every number below except mass and geometry was identified by quadctl from three real
# Crazyflie 2.1 flights logged at 1 kHz (Eschmann, Albani, Loianno, "Data-Driven System
# Identification of Quadrotors Subject to Motor Delays", 2024; the logs, MIT licence, are in
# tests/data/crazyflie-flights), with this command (tests/test_presets.py re-runs it):
#   quadctl identify log10 log15 log16 --mass 0.027 --name crazyflie -o crazyflie.yaml
# Mass: the paper's 0.027 kg (given, not identified). Geometry and motor numbering: the paper's
#   (x forward, y left; rotors 0.028 m from each axis; m1 front right ... m4 front left).
# Motor lag: MEASURED, 0.0714 s (the paper: 0.072 s). Izz: 1.832 x mean(Ixx, Iyy), the ratio the
#   paper takes (the yaw flight gives the yaw moment per thrust relative to Izz, not Izz itself).
# The RotorPy-derived numbers quadctl shipped before are kept as `crazyflie_rotorpy`.
# Identified by quadctl identify on 2026-12-18 from:
#   tests/data/crazyflie-flights/log10
#   tests/data/crazyflie-flights/log15
#   tests/data/crazyflie-flights/log16
# Windows used [s]:
#   tests/data/crazyflie-flights/log10: 31.94 - 68.60
#   tests/data/crazyflie-flights/log15: 51.23 - 93.12
#   tests/data/crazyflie-flights/log16: 31.85 - 38.86
#   tests/data/crazyflie-flights/log16: 44.50 - 49.22
# Estimates with 95 % block-bootstrap intervals:
#   motor time constant [s] (measured, first order on the normalised command): 0.07145 [0.06738, 0.07619]
#   thrust per motor F(c) = c0 + c1 c + c2 c^2 [N], c in [0, 1]: c0 0.02222 [0.01958, 0.02569], c1 0.001722 [-0.01341, 0.01467], c2 0.1081 [0.09286, 0.122]
#   Ixx, Iyy [kg m^2]: 1.015e-05 [9.613e-06, 1.065e-05], 1.068e-05 [1.001e-05, 1.128e-05]
#   Izz [kg m^2]: 1.908e-05 [1.801e-05, 1.995e-05] (1.832 x mean(Ixx, Iyy) (the ratio the published identification takes))
#   yaw moment per thrust [m]: 0.007637 [0.006461, 0.008964]
#   hover command: 0.6298 [0.6288, 0.653]
#   each motor's thrust over the common curve: m1 1.027 [0.9913, 1.06], m2 0.9349 [0.8994, 0.969], m3 1.003 [0.9659, 1.039], m4 0.962 [0.9214, 1.005] (this file flies the common curve on every rotor)
# Mass and rotor geometry: given. k_thrust and rotor_speed are the command-equivalent of the curve
# (w = 1000 sqrt(F / F(1)) rad/s): the thrust range is the curve's exactly and the lag about hover the
# measured one; away from hover quadctl lags sqrt(F), the vehicle lags the command.
name: crazyflie
source: quadctl identify on the real Crazyflie 2.1 flights log10, log15, log16 (Eschmann et al. 2024)
mass: 0.027
inertia:
- 1.0149215521904862e-05
- 1.0683053263770873e-05
- 1.9082358207678974e-05
gravity: 9.81
k_thrust: 1.319945284809998e-07
k_moment: 1.008103794144357e-09
rotor_speed:
  min: 410.2667197681564
  max: 1000.0
motor_time_constant: 0.07144943661656496
rotors:
  layout: custom
  positions:
  - - 0.028
    - -0.028
    - 0.0
  - - -0.028
    - -0.028
    - 0.0
  - - -0.028
    - 0.028
    - 0.0
  - - 0.028
    - 0.028
    - 0.0
  yaw_signs:
  - -1
  - 1
  - -1
  - 1
