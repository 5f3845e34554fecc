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
  in flight is lost and the device boots again;
* ``quiet_until_s``: before this time ``poll`` would return b"" and change nothing (never
  later than ``next_event_s()``), so the rig and the ports skip those calls.

Internally a device keeps a small heap of timed events (a write arriving, a conversation
finishing, a sample tick) and handles them lazily, in time order, when polled; it samples
the world's truth at each event's own time (``SimWorld`` keeps a short history for that).
"""

from __future__ import annotations

import heapq
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Protocol

from rover_tui.sim.uart import UartLine, byte_time_s
from rover_tui.sim.world import TruthState

EV_RX = 0  # payload: the bytes of one host write, handled when its last byte is in
_INF = float("inf")


class TruthSource(Protocol):
    """What a device needs from the world."""

    def truth_at(self, t_s: float) -> TruthState: ...

    def position_at(self, t_s: float) -> tuple[float, float]: ...


class SerialDevice(Protocol):
    """The interface ports and bridges use (implemented by ``UartDevice``)."""

    name: str
    quiet_until_s: float  # before this, ``poll`` returns b"" and changes nothing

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
        # Before this time ``poll`` has nothing to do and returns b"": no event is due and
        # no new byte is on the wire (inf while off); never later than ``next_event_s()``.
        # Kept by _schedule / _send and recomputed after each poll; the rig and the ports
        # read it to skip calls that would do nothing.
        self.quiet_until_s = _INF
        # next_event_s() memo: None when stale. Everything it depends on (the event heap,
        # the line, a subclass's output plan) changes only inside receive / poll /
        # power_on / power_off, which clear it (as do _schedule, _send and _cancel).
        self._next_memo: tuple[float | None] | None = None
        # kind -> handler(t_s, payload) for the hot event kinds; the others go to _handle.
        # Subclasses add theirs (the dispatch saves a call per event).
        self._dispatch: dict[int, Callable[[float, Any], None]] = {EV_RX: self._on_bytes}
        self.power_on_s: float | None = None
        self._poll_s = _INF  # the time of the poll now handling events (while it does)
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
        if now_s < self.quiet_until_s:  # the usual case: nothing due, nothing new
            return b""
        if not self._powered:
            return b""
        events = self._events
        tx = self._tx
        taken = tx.frames_taken
        if events and events[0][0] <= now_s:
            # Handle what is due, in time order.
            self._poll_s = now_s
            dispatch, pop = self._dispatch, heapq.heappop
            while events and events[0][0] <= now_s and self._powered:
                t, _, kind, payload = pop(events)
                handler = dispatch.get(kind)
                if handler is not None:
                    handler(t, payload)
                else:
                    self._handle(t, kind, payload)
            self._next_memo = None
        data = tx.take(now_s)
        if tx.frames_taken != taken:  # a partial frame leaves next_event_s() as it was
            self._next_memo = None
        quiet = tx.quiet_until_s
        if events and events[0][0] < quiet:
            quiet = events[0][0]
        self.quiet_until_s = quiet
        return data

    def next_event_s(self) -> float | None:
        memo = self._next_memo
        if memo is None:
            memo = self._next_memo = (self._next_event_s(),)
        return memo[0]

    def _next_event_s(self) -> float | None:
        if not self._powered:
            return None
        frames = self._tx.frames
        if frames:
            return frames[0][1]  # the frame on the wire is complete then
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
        self._next_memo = None
        self._on_power_on(now_s)

    def power_off(self, now_s: float) -> None:
        if not self._powered:
            return
        self._powered = False
        self._events.clear()
        self._tx.clear()
        self.quiet_until_s = _INF
        self._next_memo = None
        self._on_power_off(now_s)

    # ------------------------------------------------------------------ for subclasses
    def _schedule(self, t_s: float, kind: int, payload: object = None) -> None:
        self._seq += 1
        heapq.heappush(self._events, (t_s, self._seq, kind, payload))
        self.quiet_until_s = min(self.quiet_until_s, t_s)
        self._next_memo = None

    def _cancel(self, kind: int) -> None:
        """Drop every pending event of ``kind``."""
        kept = [e for e in self._events if e[2] != kind]
        if len(kept) != len(self._events):
            heapq.heapify(kept)
            self._events[:] = kept  # in place: a poll may be walking this list
        self._next_memo = None

    def _send(self, frame: bytes, ready_s: float) -> float:
        """Put a frame on the wire when ready; returns when its last byte is out."""
        tx = self._tx
        end = tx.send(frame, ready_s)
        self.quiet_until_s = min(self.quiet_until_s, tx.quiet_until_s)
        self._next_memo = None
        return end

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
