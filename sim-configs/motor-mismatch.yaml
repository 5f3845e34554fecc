# Worn motors: the rear-left is 20 % weak and the front-right 10 % strong, with a larger
# dead band and more slip. The heading loop's trim integrator must learn this.
seed: 5
motor_gain: [1.54, 1.0, 1.4, 0.8]
motor_deadband_pct: 15
wheel_slip_sigma: 0.03
motor_lag_s: 0.15
