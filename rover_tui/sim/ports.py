"""An in-process, pyserial-like byte port between the runner and a simulated device.

The runner on hardware reads and writes pyserial ports; in simulation it gets a
``SimPort`` with the same small surface (``write``, ``read``, ``read_available``,
``in_waiting``, ``fileno() -> None``, ``close``, ``open``, ``is_open``, ``timeout``), so its
loop and ``link.transport.PolledLink`` (via ``SimRig.open_port``) cannot tell the difference.

Like a tty, the port keeps what the device sent in a host-side buffer of ``buffer_bytes``
(Linux N_TTY: 4096); bytes beyond it are lost and counted in ``overrun_bytes``. While the
port is closed, what the device sends is discarded.

Fault injection: ``unplug()`` cuts the device's power and makes ``read``/``write`` raise
``serial.SerialException`` with the messages pyserial gives for a vanished USB adapter;
``replug()`` powers the device again (it boots: READY_INFO / WakeUp) and the port works
again. ``open()`` on an unplugged port raises, as reopening a missing /dev node does.
"""

from __future__ import annotations

import serial

from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.device import SerialDevice

HOST_BUFFER_BYTES = 4096


class SimPort:
    """See the module docstring."""

    def __init__(self, device: SerialDevice, clock: VirtualClock, name: str, *,
                 buffer_bytes: int = HOST_BUFFER_BYTES) -> None:
        self.device = device
        self.clock = clock
        self.name = name
        self.port = f"sim://{name}"
        self.timeout: float | None = 0.0
        self.write_timeout: float | None = None
        self.buffer_bytes = buffer_bytes
        self.overrun_bytes = 0
        self._buf = bytearray()
        self._open = True
        self._plugged = True

    # ------------------------------------------------------------------ pyserial surface
    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def plugged(self) -> bool:
        return self._plugged

    @property
    def in_waiting(self) -> int:
        self._check("read")
        self.pump()
        return len(self._buf)

    def fileno(self) -> None:
        """No descriptor: an in-process port cannot be select()ed (like ``loop://``)."""
        return

    def write(self, data: bytes | bytearray | memoryview) -> int:
        self._check("write")
        raw = bytes(data)
        self.device.receive(raw, self.clock.now_s)
        return len(raw)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes available now; never waits (the clock is virtual)."""
        self._check("read")
        self.pump()
        out = bytes(self._buf[:size])
        del self._buf[:size]
        return out

    def read_available(self) -> bytes:
        """Everything the device has sent up to the clock's now."""
        if not (self._plugged and self._open):
            self._check("read")
        data = self.device.poll(self.clock.now_s)
        if not self._buf:  # the usual case: hand the device's bytes straight over
            if len(data) > self.buffer_bytes:
                self.overrun_bytes += len(data) - self.buffer_bytes
                return data[: self.buffer_bytes]
            return data
        self._append(data)
        out = bytes(self._buf)
        self._buf.clear()
        return out

    def close(self) -> None:
        self._open = False
        self._buf.clear()

    def open(self) -> None:
        if not self._plugged:
            raise serial.SerialException(
                f"[Errno 2] could not open port {self.port}: No such file or directory"
            )
        self._open = True
        self._buf.clear()

    def reset_input_buffer(self) -> None:
        self._check("read")
        self.pump()
        self._buf.clear()

    # ------------------------------------------------------------------ simulation side
    def pump(self) -> None:
        """Move what the device has sent by now into the host buffer (or drop it if closed)."""
        if not self._plugged:
            return
        data = self.device.poll(self.clock.now_s)
        if data and self._open:
            self._append(data)

    def _append(self, data: bytes) -> None:
        room = self.buffer_bytes - len(self._buf)
        if len(data) > room:
            self.overrun_bytes += len(data) - max(room, 0)
            data = data[: max(room, 0)]
        self._buf += data

    def unplug(self) -> None:
        self._plugged = False
        self._buf.clear()
        self.device.power_off(self.clock.now_s)

    def replug(self) -> None:
        self._plugged = True
        self.device.power_on(self.clock.now_s)

    def _check(self, what: str) -> None:
        if not self._plugged:
            if what == "read":
                raise serial.SerialException(
                    "device reports readiness to read but returned no data "
                    "(device disconnected or multiple access on port?)"
                )
            raise serial.SerialException(f"write failed: [Errno 5] Input/output error ({self.port})")
        if not self._open:
            raise serial.PortNotOpenError()
