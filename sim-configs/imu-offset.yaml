# The MTi-3's yaw reference is 37.5 deg off the site's +x axis and drifts 0.5 deg/min:
# the runner must estimate the offset (site heading = IMU yaw + offset).
seed: 11
yaw_offset_deg: 37.5
yaw_drift_deg_per_min: 0.5
yaw_sigma_deg: 1.5
