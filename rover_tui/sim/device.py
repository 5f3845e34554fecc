"""The shape every simulated serial device shares: sans-I/O, on the virtual clock, with UART timing.

A device is driven only through

* ``receive(data, now_s)``: bytes the host wrote at ``now_s``. They arrive over the wire
  (10 bits per byte at the device's baud) and are handled when a write's last byte is in;
* ``poll(now_s) -> bytes``: every byte the device has put on the wire up to ``now_s``, in
  order (a partial frame when polled mid-frame, as from a real port);
* ``next_event_s()``: when the next complete frame will be out, so an event-driven loop can
  jump there. Exact for frames the device emits on its own (ranges, MTData2, boot
  messages); after a host write it is a lower bound (the answer is not known yet).
* ``power_on(now_s)`` / ``power_off(now_s)``: a cable pulled and plugged back: everything
  in flight is lost and the device boots again.

Internally a device keeps a small heap of timed events (a write arriving, a conversation
finishing, a sample tick) and handles them lazily, in time order, when polled; it samples
the world's truth at each event's own time (``SimWorld`` keeps a short history for that).
"""

from __future__ import annotations

import heapq
from abc import ABC, abstractmethod
from typing import Protocol

from rover_tui.sim.uart import UartLine, byte_time_s
from rover_tui.sim.world import TruthState

EV_RX = 0  # payload: the bytes of one host write, handled when its last byte is in


class TruthSource(Protocol):
    """What a device needs from the world."""

    def truth_at(self, t_s: float) -> TruthState: ...

    def position_at(self, t_s: float) -> tuple[float, float]: ...


class SerialDevice(Protocol):
    """The interface ports and bridges use (implemented by ``UartDevice``)."""

    name: str

    @property
    def powered(self) -> bool: ...

    def receive(self, data: bytes, now_s: float) -> None: ...

    def poll(self, now_s: float) -> bytes: ...

    def next_event_s(self) -> float | None: ...

    def power_on(self, now_s: float) -> None: ...

    def power_off(self, now_s: float) -> None: ...


class UartDevice(ABC):
    """Base of ``SimRcm`` and ``SimMti``; see the module docstring."""

    reply_latency_s = 0.0002  # processing time before a reply starts
    min_reply_bytes = 5  # smallest frame a host write can cause (lower bound for planning)

    def __init__(self, name: str, baud: int, power_on_s: float | None) -> None:
        self.name = name
        self.baud = baud
        self._tx = UartLine(baud)
        self._rx_byte_s = byte_time_s(baud)
        self._rx_free_s = float("-inf")
        self._events: list[tuple[float, int, int, object]] = []
        self._seq = 0
        self._powered = False
        self.power_on_s: float | None = None
        if power_on_s is not None:
            self.power_on(power_on_s)

    # ------------------------------------------------------------------ host side
    @property
    def powered(self) -> bool:
        return self._powered

    def receive(self, data: bytes, now_s: float) -> None:
        if not self._powered or not data:
            return
        start = max(self._rx_free_s, now_s)
        self._rx_free_s = start + len(data) * self._rx_byte_s
        self._schedule(self._rx_free_s, EV_RX, bytes(data))

    def poll(self, now_s: float) -> bytes:
        if not self._powered:
            return b""
        if self._events and self._events[0][0] <= now_s:
            self._run_until(now_s)
        return self._tx.take(now_s)

    def next_event_s(self) -> float | None:
        if not self._powered:
            return None
        head = self._tx.head_end_s()
        if head is not None:
            return head
        best: float | None = None
        for t, _, kind, payload in self._events:
            p: float | None
            if kind == EV_RX:
                p = t + self.reply_latency_s + self.min_reply_bytes * self._tx.byte_s
            else:
                p = self._predict(t, kind, payload)
            if p is not None and (best is None or p < best):
                best = p
        return best

    def power_on(self, now_s: float) -> None:
        if self._powered:
            return
        self._powered = True
        self.power_on_s = now_s
        self._rx_free_s = float("-inf")
        self._on_power_on(now_s)

    def power_off(self, now_s: float) -> None:
        if not self._powered:
            return
        self._powered = False
        self._events.clear()
        self._tx.clear()
        self._on_power_off(now_s)

    # ------------------------------------------------------------------ for subclasses
    def _schedule(self, t_s: float, kind: int, payload: object = None) -> None:
        self._seq += 1
        heapq.heappush(self._events, (t_s, self._seq, kind, payload))

    def _cancel(self, kind: int) -> None:
        """Drop every pending event of ``kind``."""
        kept = [e for e in self._events if e[2] != kind]
        if len(kept) != len(self._events):
            heapq.heapify(kept)
            self._events = kept

    def _send(self, frame: bytes, ready_s: float) -> float:
        """Put a frame on the wire when ready; returns when its last byte is out."""
        return self._tx.send(frame, ready_s)

    def _run_until(self, now_s: float) -> None:
        events = self._events
        while events and events[0][0] <= now_s and self._powered:
            t, _, kind, payload = heapq.heappop(events)
            if kind == EV_RX:
                self._on_bytes(t, payload)  # type: ignore[arg-type]
            else:
                self._handle(t, kind, payload)

    @abstractmethod
    def _on_power_on(self, now_s: float) -> None: ...

    @abstractmethod
    def _on_power_off(self, now_s: float) -> None: ...

    @abstractmethod
    def _on_bytes(self, t_s: float, data: bytes) -> None: ...

    @abstractmethod
    def _handle(self, t_s: float, kind: int, payload: object) -> None: ...

    @abstractmethod
    def _predict(self, t_s: float, kind: int, payload: object) -> float | None:
        """When the frame this pending event will emit is out (None: it emits nothing)."""
