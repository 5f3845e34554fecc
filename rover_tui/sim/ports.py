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

import errno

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
        # The host buffer: chunks as the device sent them (usually one frame, handed over
        # without a copy) and their total size.
        self._chunks: list[bytes] = []
        self._held = 0
        self._open = True
        self._plugged = True
        self.live = True  # plugged and open: the rig's per-step check, kept by the methods below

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
        return self._held

    def fileno(self) -> None:
        """No descriptor: an in-process port cannot be select()ed (like ``loop://``)."""
        return

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if not self.live:
            self._check("write")
        raw = bytes(data)
        self.device.receive(raw, self.clock.now_s)
        return len(raw)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes available now; never waits (the clock is virtual)."""
        self._check("read")
        self.pump()
        data = b"".join(self._chunks)
        out, rest = data[:size], data[size:]
        self._chunks = [rest] if rest else []
        self._held = len(rest)
        return out

    def read_available(self) -> bytes:
        """Everything the device has sent up to the clock's now."""
        if not self.live:
            self._check("read")
        chunks = self._chunks
        if not chunks:  # the usual case: hand the device's bytes straight over
            now = self.clock.now_s
            if now < self.device.quiet_until_s:
                return b""
            data = self.device.poll(now)
            if len(data) > self.buffer_bytes:
                self.overrun_bytes += len(data) - self.buffer_bytes
                return data[: self.buffer_bytes]
            return data
        now = self.clock.now_s
        if now >= self.device.quiet_until_s:
            self._append(self.device.poll(now))
        out = chunks[0] if len(chunks) == 1 else b"".join(chunks)
        chunks.clear()
        self._held = 0
        return out

    def close(self) -> None:
        self._open = self.live = False
        self._drop()

    def open(self) -> None:
        if not self._plugged:
            raise serial.SerialException(  # as pyserial says it for a missing device
                errno.ENOENT,
                f"could not open port {self.port}: [Errno 2] No such file or directory")
        self._open = True
        self.live = True
        self._drop()

    def reset_input_buffer(self) -> None:
        self._check("read")
        self.pump()
        self._drop()

    # ------------------------------------------------------------------ simulation side
    def pump(self) -> None:
        """Move what the device has sent by now into the host buffer (or drop it if closed)."""
        if not self._plugged:
            return
        data = self.device.poll(self.clock.now_s)
        if data and self._open:
            held = self._held + len(data)
            if held <= self.buffer_bytes:
                self._chunks.append(data)
                self._held = held
            else:
                self._append(data)

    def _append(self, data: bytes) -> None:
        room = self.buffer_bytes - self._held
        if len(data) > room:
            self.overrun_bytes += len(data) - max(room, 0)
            data = data[: max(room, 0)]
        if data:
            self._chunks.append(data)
            self._held += len(data)

    def _drop(self) -> None:
        self._chunks.clear()
        self._held = 0

    def unplug(self) -> None:
        self._plugged = self.live = False
        self._drop()
        self.device.power_off(self.clock.now_s)

    def replug(self) -> None:
        self._plugged = True
        self.live = self._open
        self.device.power_on(self.clock.now_s)

    def _check(self, what: str) -> None:
        if not self._plugged:
            if what == "read":
                raise serial.SerialException(
                    "device reports readiness to read but returned no data "
                    "(device disconnected or multiple access on port?)"
                )
            raise serial.SerialException(
                f"write failed: [Errno 5] Input/output error ({self.port})"
            )
        if not self._open:
            raise serial.PortNotOpenError()
