# PD cascade on the measured Crazyflie (72 ms motor lag), its loops placed for the motors.
name: crazyflie-pd-cascade
# Flight-stack form: body-rate PID with D on the gyro through an 80 Hz 2nd-order Butterworth, attitude P,
# position PD in acceleration units (D on the velocity) at 100 Hz. Each loop is placed for its crossover and phase
# margin with the motor lag, the one-sample delay, the zero-order hold and the gyro filter in the loop
# (quadctl.controllers.cascade_design); the report's "Margins inside the cascade" table shows each placed
# loop. The seeds' pole-placed cascade (attitude wn 15, zeta 0.8 on ideal motors) has PM 7.7 deg here:
# quadctl report configs/teaching/ideal_motor_cascade.yaml --set vehicle=crazyflie.
vehicle: crazyflie
hover: {position: [0, 0, 1]}
controller:
  type: pd_cascade
  rate_hz: 500            # rate and attitude loops [Hz]
  position_hz: 100        # the position loop, as the Crazyflie firmware runs it (set-point held between)
  gyro_cutoff_hz: 80
  design:
    rate: {crossover: [40, 40, 15], phase_margin_deg: 60, integral: 0.1}   # rad/s; roll, pitch, yaw
    attitude: {crossover: [10, 10, 4], phase_margin_deg: 60}
    position: {crossover: [3, 3, 4], phase_margin_deg: 50}                 # rad/s; x, y, z
  max_tilt_deg: 30
  tilt_compensation: true
simulation:
  duration: 5.0
  delay_steps: 1
  initial_offset: {position: [0.3, 0.3, -0.2], attitude_deg: [0, 0, 30]}  # what `quadctl simulate` recovers from
steps:
  - {axis: x, size: 0.5}
  - {axis: y, size: -0.5}
  - {axis: z, size: 0.5}
  - {axis: yaw, size_deg: 45}
requirements:
  # A reviewer's margins, at every input channel.
  min_phase_margin_deg: 45
  min_gain_margin_db: 6
  min_delay_margin_s: 0.01
  min_damping: 0.5
  # What the placed cascade reaches with them (measured: z 1.90 s / 2.8 %, x 1.8 s / 1.2 %, yaw 1.1 s).
  max_settling_time_s: 2.0
  max_overshoot: 10
  max_tilt_deg: 15
