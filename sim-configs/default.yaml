# Thesis-realistic defaults, spelled out (every key is optional; see rover_tui/sim/config.py).
seed: 0
# start: {x_cm: 0, y_cm: 100, heading_deg: 90}  # unset: the runner starts at the mission's start
trace_interval_s: 0.05

# P410 RCM (thesis 2.6, protocols §1)
pii: 5                    # power-on PII, 8.5 ms conversations (thesis fig. 2.6.5);
                          # the runner sets its own (rover config ranging.pii)
rcm_baud: 115200
range_sigma_mm: 23        # LOS precision, 2.3 cm
range_bias_mm: {}         # anchor id -> mm (measured - true)
range_dropout: 0.01       # 1 % of conversations time out (status 1)
nlos: []
anchors_in_range: null    # null: every anchor of the site answers

# Xsens MTi-3 (thesis 3.2.3, protocols §2)
imu_rate_hz: 100          # factory output rate (quaternion + packet counter); the
                          # runner configures its own (devices.imu.rate_hz)
imu_baud: 115200
yaw_sigma_deg: 1.0
yaw_drift_deg_per_min: 0.1
yaw_offset_deg: 0.0
roll_pitch_sigma_deg: 0.2
imu_filter_settle_s: 0.0  # status word "filter valid" clear for this long after power-up
gyro_sigma_rad_s: 0.003
acc_sigma_m_s2: 0.02

# Rover 5 (thesis 3.0-3.3): motor1 FR, motor2 FL, motor3 RR, motor4 RL, mm/s per % PWM.
# Left 70 % and right 50 % both give 70 mm/s: the thesis's straight line at ~7 cm/s.
motor_gain: [1.4, 1.0, 1.4, 1.0]
motor_lag_s: 0.1
motor_deadband_pct: 10
track_width_mm: 190
turn_slip: 1.5
wheel_slip_sigma: 0.01

faults: []
