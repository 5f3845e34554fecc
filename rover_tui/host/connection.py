"""The operator side's I/O edge: the radio link opened by URL, and its two callbacks.

``Connection`` opens a device path or pyserial URL (``/dev/ttyUSB0``, ``socket://...`` for
the simulated rover, ``loop://`` in tests) with ``link.transport.SerialLink``, whose reader
thread calls ``on_bytes(data, t_s)`` and ``on_state(state, detail, t_s)``. Those callbacks
run on the reader thread, so the caller passes functions that only hand the data to its
own loop (the TUI posts a Textual message and does nothing else there); everything that
touches session state runs on the caller's thread (``host.operator``). Transport states
(CONNECTING / OPEN / LOST) are reported as they happen, so a pulled cable is shown at once
rather than after the link protocol's timeout.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rover_tui.link.transport import Backoff, LinkState, Opener, SerialLink, open_port

__all__ = ["BytesCallback", "Connection", "StateCallback"]

# Return values are ignored (Textual's post_message returns a bool).
BytesCallback = Callable[[bytes, float], object]
StateCallback = Callable[[LinkState, str, float], object]


class Connection:
    """One radio link by URL; see the module docstring. ``start`` it, ``write`` frames,
    ``close`` it (joins the reader thread)."""

    def __init__(
        self,
        url: str,
        *,
        on_bytes: BytesCallback,
        on_state: StateCallback,
        baudrate: int = 9600,
        clock: Callable[[], float] = time.monotonic,
        backoff: Backoff | None = None,
        opener: Opener = open_port,
    ) -> None:
        self.url = url
        self._clock = clock
        self._on_state = on_state
        self._on_bytes = on_bytes
        self._link = SerialLink(
            url,
            self._bytes,
            self._state,
            baudrate=baudrate,
            clock=clock,
            backoff=backoff or Backoff(initial_s=0.2, max_s=2.0),
            opener=opener,
        )

    def _bytes(self, data: bytes, t_s: float) -> None:
        self._on_bytes(data, t_s)

    def _state(self, state: LinkState, detail: str) -> None:
        self._on_state(state, detail, self._clock())

    @property
    def state(self) -> LinkState:
        return self._link.state

    @property
    def reconnects(self) -> int:
        return max(0, self._link.opens - 1)

    def start(self) -> None:
        self._link.start()

    def write(self, data: bytes) -> bool:
        """Hand bytes to the port; False when it is not open (the session retries)."""
        return self._link.write(data)

    def close(self) -> None:
        self._link.close()
