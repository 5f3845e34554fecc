# Rover config for the BeagleBone Black (thesis chapter 5): rover-runner --config FILE.
# Relative paths are relative to this file. Every key is optional except devices.*.url
# and the link key (link.key_file, or --key-file FILE on the command line).
rover_id: 3                          # u16, announced in heartbeats
site: /etc/rover-runner/site.yaml    # anchors (mm), the rover's radio id, the boundary
control_hz: 10                       # executor / motor update rate while cruising; near a
                                     # stop, a turn's end or a nudge the executor asks for
                                     # 50 Hz itself (executor: {fine_period_s: 0.02}).
                                     # 5 to 200; the lightest: 5 with link.telemetry_hz 5,
                                     # safety.watchdog_s 0.4 and executor.fine_horizon_s
                                     # 0.6 (docs/runner-cpu.md)

devices:
  # UART1 (P9.24 TX, P9.26 RX): the P410 RCM, 115200 8N1 (thesis 5.1.2).
  rcm:  {url: /dev/ttyO1, baud: 115200}
  # UART4 (P9.13 TX, P9.11 RX): the MTi-3; Euler + free acceleration at rate_hz.
  imu:  {url: /dev/ttyO4, baud: 115200, rate_hz: 100}
  # UART5 (P8.37 TX, P8.38 RX): the XBee to the operator's PC. mode: transparent (AP=0),
  # api1 (AP=1) or api2 (AP=2, escaped); family and dest_addr are used in API mode.
  xbee: {url: /dev/ttyO5, baud: 115200, mode: transparent, family: 802.15.4-16, dest_addr: 0x0001}

link:
  key_file: /etc/rover-runner/link.key   # 32-byte hex key, mode 0640 root:rover
  telemetry_hz: 10                       # changeable at run time: link.telemetry_hz
  ranges_hz: 5                           # RangeBatch frames/s (two anchors each)
  budget_bytes_s: null                   # null: 60 % of the XBee UART byte rate

ranging:
  policy: default          # default (PRM, EKF) | strict | thesis (FRE, 6-average) | legacy-firmware
  pii: 5                   # the thesis's choice: 8.5 ms conversations
  antenna_mode: 0          # 0 A, 1 B, 2 TX A / RX B, 3 TX B / RX A, + 0x80 toggle
  request_timeout_s: 0.1   # give up a RANGE_INFO after this (tick: at least 1.5 ticks)
  check_node_id: true      # the radio must be the site's rover radio
  # When the next range request goes out; the range rate against the runner's CPU:
  #   tick  - one request per control tick, read at the next one: control_hz ranges/s
  #           (10/s cruising, up to 50/s in the fine ticks near stops and turns) and ONE
  #           wake-up per tick (the loop never waits on the RCM).
  #   reply - a request as soon as each RANGE_INFO is in: the radio's full rate (~66/s at
  #           PII 5, 115200 baud: ~15 ms per exchange), one more wake-up per range.
  # Measured on the dev VM (2 vCPU, CPython 3.11; bench/missions.py Part 2, devices on ptys,
  # control_hz 10, PII 5, IMU 100 Hz, log on; 2026-12-15 17:29 / 19:00): tick 1.18 / 1.19 %
  # of a core (10.4 ranges/s on a straight leg), reply 2.31 / 2.84 % (63 ranges/s). With
  # tick, Part 1 (20 seeds x 5 missions): stop error median / p95 0.69 / 1.59 cm, turns p95
  # 1.10 deg. The wake-up count and the
  # code run per wake decide the figure (bench/missions.py --variants).
  schedule: tick

filter:
  kind: ekf                # ekf | thesis
  params: {}               # nav.ekf.EkfParams overrides, e.g. {gate_probability: 0.999}
  # The EKF's arithmetic (the same filter: steps agree to 1e-12, whole runs to 1e-9, same
  # verdicts; tests/nav/test_ekf.py): float - plain Python floats, 8.8 us median per update
  # (bench/tracking.py); filterpy - filterpy's ExtendedKalmanFilter on numpy arrays, several
  # times slower, and ~1 s more start-up (filterpy imports scipy; more on a Cortex-A8).
  # engine: filterpy and kind: thesis need scipy and filterpy installed (deploy/README.md 3).
  engine: float

control: {}                # nav.control.ControlParams overrides, e.g. {left_base_pct: 70}
executor: {}               # nav.executor.ExecutorParams overrides

safety:
  watchdog_s: 0.2          # no motor update for this long: motors off (thread); two
                           # ticks of the 10 Hz loop (at least 1.5 ticks, or the config is
                           # refused). Not a whole-process stall or death:
                           # deploy/README.md 5 (ExecStopPost --motors-off)
  on_link_lost: continue   # continue | pause (PAUSE a running mission when the link drops)

motors:
  driver: sysfs            # sysfs | none
  sysfs_root: /            # a fake tree for bench tests; / on the rover
  period_ns: 50000         # 20 kHz PWM
  # Chip numbers vary by kernel: check /sys/class/pwm/pwmchip*/device (deploy/README.md).
  motor1: {pwm_chip: 4, pwm_index: 0, dir_gpio: 66}   # front-right  P9_14 EHRPWM1A, P8_7
  motor2: {pwm_chip: 4, pwm_index: 1, dir_gpio: 67}   # front-left   P9_16 EHRPWM1B, P8_8
  motor3: {pwm_chip: 7, pwm_index: 0, dir_gpio: 69}   # rear-right   P8_19 EHRPWM2A, P8_9
  motor4: {pwm_chip: 7, pwm_index: 1, dir_gpio: 68}   # rear-left    P8_13 EHRPWM2B, P8_10

log:
  path: /var/lib/rover-runner/run-{boot}.jsonl   # {boot}: the boot id; null: no log
  # ~37 MB per hour: prune them (deploy/rover-runner-tmpfiles.conf, deploy/README.md 6)
