"""The headless rover runner (``rover-runner``): the same code on the BeagleBone and in
simulation.

* ``core.RoverCore``: the whole program without I/O (sessions, navigation, link, log);
* ``rcm_session`` / ``imu_session`` / ``host_session``: the three conversations;
* ``navigator``: the filter and the mission executor, deterministic and replayable;
* ``telemetry``: what the operator is told, within the radio's byte budget;
* ``realtime.RealtimeLoop`` (wall clock, select) and ``simloop.SimLoop`` (virtual clock);
* ``motors``: sysfs PWM/GPIO, simulated and null drivers, the motor watchdog;
* ``runlog`` / ``replay``: the JSON-lines run log and ``--replay``;
* ``config`` (+ ``yaml_walk``): the rover config file;
* ``cli``, ``simrun``, ``selfhost``, ``hostports``: the command line and its simulated runs.

Never imports the UI; the hardware path never imports the simulator.
"""
