# Linear MPC on OSQP at 100 Hz on the measured Crazyflie (72 ms motor lag), with rotor-thrust and
# 15 deg tilt limits (soft).
name: crazyflie-mpc
# design_model: lag_augmented predicts with the motors and the commands in flight in the model, bounds
# the commanded and the predicted motor thrusts, and takes the motor state from the LQR's observer; its
# terminal cost is the lag-aware DARE's, so where no constraint binds it is the lag-aware DLQR. The
# rigid-body MPC (design_model: rigid_body) is unstable on this vehicle (damping -0.050) and its x step
# diverges: quadctl report configs/crazyflie_mpc.yaml --set controller.design_model=rigid_body.
vehicle: crazyflie
hover: {position: [0, 0, 1]}
controller:
  type: mpc
  rate_hz: 100
  horizon: 20
  design_model: lag_augmented
  Q: [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.05, 0.05, 0.05]
  # Gentler moments than on ideal motors: what buys the phase margin on a lagging rotor.
  R: [10, 3.0e+5, 3.0e+5, 1.0e+5]
  terminal: dare
  max_tilt_deg: 15
  soft: {weight: 1.0e+4}
simulation:
  duration: 5.0
  # `quadctl simulate` flies back from here: 0.5 m off and 20 deg rolled, against the 15 deg limit.
  initial_offset: {position: [0.5, 0.0, 0.0], attitude_deg: [20, 0, 0]}
steps:
  - {axis: x, size: 1.0}      # m: large enough that the 15 deg tilt limit binds
  - {axis: z, size: 0.5}
requirements:
  # A reviewer's margins, for the MPC where no constraint binds (its loop is then the lag-aware DLQR's).
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  min_damping: 0.5
  max_settling_time_s: 2.0
  max_overshoot: 10
  max_tilt_deg: 16
