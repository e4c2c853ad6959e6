# Ideal motors (crazyflie_rotorpy), to isolate the delay: the default LQR weights designed at 50 Hz on the
# rigid body, flown with three samples (60 ms) of computation delay the design does not know. Each sample of
# delay eats a sample period of delay margin; two are survivable here, three are not: the sampled loop is
# unstable and the flown step ends saturated (notebook 04 sweeps this). On the measured `crazyflie` this
# rigid-body design is unstable without any delay (the 72 ms motor lag); designed with the lag and the three
# samples in its model it is stable (--set vehicle=crazyflie --set controller.design_model=lag_augmented
# --set controller.input=wrench).
name: teaching-large-delay
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 1]}
controller:
  type: lqr
  rate_hz: 50
  bryson:
    max_state: {position: [0.2, 0.2, 0.2], attitude_deg: [15, 15, 15], velocity: [1.0, 1.0, 1.0], body_rates: [3.0, 3.0, 3.0]}
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]
simulation:
  duration: 3.0
  delay_steps: 3
  initial_offset: {position: [0.2, 0.0, 0.0]}   # m: quadctl simulate shows the divergence
steps:
  - {axis: x, size: 0.2}
