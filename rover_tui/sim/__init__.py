"""Fake devices that speak the real bytes, on a virtual clock (docs/architecture.md).

The simulator owns a ground truth (``world.SimWorld``: a skid-steer Rover 5 on the site
floor) and the devices the rover runner talks to: the P410 RCM (``rcm_device.SimRcm``) and
the MTi-3 (``mti_device.SimMti``) behind pyserial-like ports (``ports.SimPort``), and the
motor driver (``motors.SimMotors``). Every frame is built and parsed with
``rover_tui.link``'s codecs, so the simulator cannot drift from the protocol.

* In process: ``rig.SimRig`` assembles clock, world, devices, ports, motors and the
  config's cable faults; the runner's ``--sim`` loop uses its ports and
  ``next_event_s()`` / ``advance_to(t)``.
* Split process: ``pty_bridge.serve_on_ptys`` serves the devices on pseudo-terminals in
  real time and mirrors a fake sysfs PWM/GPIO tree (``sysfs``) into the world
  (``rover-sim``, ``cli``).
* ``config.SimConfig`` (YAML in ``sim-configs/``) holds every knob; ``evaluate`` scores a
  run's truth trace against its plan.

Nothing here reads the wall clock except ``pty_bridge``; nothing imports the UI.
"""
