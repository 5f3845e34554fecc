# The IMU cable is pulled at 30 s and plugged back at 32 s; the RCM's at 50 s for half a
# second. Reads and writes raise serial.SerialException meanwhile; on replug the devices
# boot again (WakeUp -> Measurement with the stored output configuration; READY_INFO).
seed: 13
faults:
  - {device: imu, unplug_at_s: 30, replug_at_s: 32}
  - {device: rcm, unplug_at_s: 50, replug_at_s: 50.5}
