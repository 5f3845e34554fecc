"""rover_tui: indoor UWB navigation for small mobile robots.

Layers, from the bytes up (see docs/architecture.md):

- ``link``   sans-I/O codecs (P410 RCM, Xsens Xbus, XBee API, our host link) and the one
             transport module that opens ports by URL;
- ``nav``    the pure navigation core: ranges, multilateration, filters, control, missions;
- ``sim``    fake devices that speak the real bytes, on a virtual clock;
- ``rover``  the headless runner (BeagleBone) that wires devices to the nav core;
- ``host``   the operator side of the link, UI-free;
- ``screens``/``widgets``/``app`` the Textual operator TUI.
"""

__version__ = "0.1.0"
