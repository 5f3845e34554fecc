# Rover config for the simulator (rover-runner --sim --config configs/sim.yaml).
# Devices are simulated in-process, so "devices" only sets the bauds the UART timing uses;
# everything else is what the BeagleBone runs (configs/beaglebone.yaml).
rover_id: 3
site: ../sites/default.yaml
devices:
  rcm:  {url: "sim://rcm", baud: 115200}
  imu:  {url: "sim://imu", baud: 115200, rate_hz: 100}
  xbee: {url: "sim://xbee", baud: 115200, mode: transparent}
link:
  key_file: dev-link.key       # development key, see the file
  telemetry_hz: 10
  ranges_hz: 5
ranging:
  policy: default              # nav.ranging.POLICIES: default, strict, thesis, legacy-firmware
  pii: 5
  schedule: tick               # tick: one range per control cycle; reply: the radio's rate
filter:
  kind: ekf                    # ekf (ours) or thesis (the thesis's KF on averaged fixes)
  engine: float                # float (cheap) or filterpy (filterpy's EKF class, same filter)
safety:
  watchdog_s: 0.2
  on_link_lost: continue
log:
  truth_hz: 10
