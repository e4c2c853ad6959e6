# Crazyflie discrete LQR flown against what the linear model leaves out:
# a 10 % heavier vehicle, a gust, sensor noise and a one-sample computation delay, on the
# Crazyflie measured on real flights (72 ms motor lag, in the design: lag_augmented).
name: crazyflie-lqr-robustness
vehicle: crazyflie
hover: {position: [0, 0, 1], yaw: 0.0}
controller:
  type: lqr
  rate_hz: 500
  design_model: lag_augmented
  bryson:
    max_state:
      position: [0.2, 0.2, 0.2]
      attitude_deg: [15, 15, 15]
      velocity: [1.0, 1.0, 1.0]
      body_rates: [3.0, 3.0, 3.0]
    max_input: [0.15, 5.0e-4, 5.0e-4, 5.0e-4]
simulation:
  duration: 5.0
  delay_steps: 1
  mismatch: {mass_scale: 1.1}
  initial_offset: {position: [0.3, 0.0, 0.0], attitude_deg: [10, 0, 0]}  # what `quadctl simulate` recovers from
  noise:
    std: {position: [0.002, 0.002, 0.002], attitude: [0.002, 0.002, 0.002], velocity: [0.01, 0.01, 0.01],
          body_rates: [0.02, 0.02, 0.02]}
    seed: 1
  disturbances:
    - {kind: pulse, target: force, frame: world, vector: [0.02, 0.0, 0.0], start: 2.5, end: 3.0}   # N, gust
steps:
  - {axis: x, size: 0.5}
  - {axis: z, size: -0.3}
requirements:
  min_damping: 0.5
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  max_tilt_deg: 30
