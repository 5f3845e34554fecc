"""The runner's end of the host link: the endpoint, the radio framing, the stream budget and
the run-time parameters.

This module owns the plumbing between the XBee byte stream and ``RoverEndpoint``
(docs/link-protocol.md §11.1): in transparent mode the stream goes to ``receive``, in API
mode each RX packet to ``receive_packet``; every outgoing frame is wrapped for the radio
(one TX packet per frame) and charged to the ``StreamScheduler``'s byte budget. It also
owns the parameter table that ``SetParam`` / ``GetParam`` reach. What the events *mean*
(commands, plans) is the core's business (``rover.core``).

Parameters (f64 on the wire):

================================  ===  =========================================================
``link.telemetry_hz``             rw   Telemetry rate, 0..50 (0 stops it)
``link.ranges_hz``                rw   RangeBatch rate, 0..50 (0 stops it)
``link.budget_bytes_s``           rw   rover -> host byte budget, 10..1e7
``safety.link_lost_pause``        rw   1: PAUSE a running mission on link loss, 0: continue
``control.hz``                    ro   control rate
``rcm.pii``                       ro   ranging PII
``imu.rate_hz``                   ro   IMU output rate
``safety.watchdog_s``             ro   motor watchdog
================================  ===  =========================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import LogLevel, Reason
from rover_tui.link.hostlink_session import (
    ParamGetRequested,
    ParamSetRequested,
    RoverEndpoint,
    RoverEvent,
)
from rover_tui.link.xbee import RadioAdapter, RadioPayload
from rover_tui.rover.telemetry import StreamScheduler


@dataclass(frozen=True, slots=True)
class Param:
    name: str
    lo: float
    hi: float
    writable: bool


PARAMS = {p.name: p for p in (
    Param("link.telemetry_hz", 0.0, 50.0, True),
    Param("link.ranges_hz", 0.0, 50.0, True),
    Param("link.budget_bytes_s", 10.0, 1e7, True),
    Param("safety.link_lost_pause", 0.0, 1.0, True),
    Param("control.hz", 0.0, 1e3, False),
    Param("rcm.pii", 4.0, 10.0, False),
    Param("imu.rate_hz", 0.0, 100.0, False),
    Param("safety.watchdog_s", 0.0, 10.0, False),
)}


class HostSession:
    """See the module docstring."""

    def __init__(self, endpoint: RoverEndpoint, radio: RadioAdapter,
                 scheduler: StreamScheduler, values: dict[str, float],
                 on_param: Callable[[str, float], None]) -> None:
        self.endpoint = endpoint
        self.radio = radio
        self.scheduler = scheduler
        self.values = dict(values)
        self._on_param = on_param
        self.radio_events = 0  # TX reports, AT responses, modem status: not link frames
        self.bad_radio_frames = 0

    def receive(self, data: bytes, now_s: float) -> list[RoverEvent]:
        if not self.radio.packetized:
            return self.endpoint.receive(data, now_s)
        events: list[RoverEvent] = []
        for item in self.radio.unwrap(data):
            if isinstance(item, RadioPayload):
                events += self.endpoint.receive_packet(item.data, now_s)
            elif isinstance(item, BadFrame):
                self.bad_radio_frames += 1
            else:
                self.radio_events += 1
        return events

    def take_output(self, now_s: float) -> bytes:
        """Every queued frame, wrapped for the radio and charged to the budget."""
        self.scheduler.refill(now_s)
        parts = [self.radio.wrap(frame) for frame in self.endpoint.outgoing()]
        data = b"".join(parts)
        if data:
            self.scheduler.charge(len(data))
        return data

    def event(self, level: LogLevel, code: str, text: str, now_s: float) -> None:
        self.endpoint.send_event(level, code[:16], text, now_s=now_s)

    # -- parameters ----------------------------------------------------------------------------
    def handle_param(self, ev: ParamSetRequested | ParamGetRequested, now_s: float) -> None:
        p = PARAMS.get(ev.name)
        if p is None:
            self.endpoint.ack_command(ev.request_id, False, Reason.UNKNOWN_PARAM,
                                      f"no parameter {ev.name!r}; known: {', '.join(PARAMS)}",
                                      now_s=now_s)
            return
        if isinstance(ev, ParamGetRequested):
            self.endpoint.reply_param(ev.request_id, ev.name, self.values[ev.name], now_s=now_s)
            return
        if not p.writable:
            self.endpoint.ack_command(ev.request_id, False, Reason.REFUSED,
                                      f"{ev.name} is read-only at run time", now_s=now_s)
            return
        v = ev.value
        if not (math.isfinite(v) and p.lo <= v <= p.hi):
            self.endpoint.ack_command(ev.request_id, False, Reason.BAD_VALUE,
                                      f"{ev.name} must be in {p.lo:g}..{p.hi:g}; got {v!r}",
                                      now_s=now_s)
            return
        self.values[ev.name] = v
        if ev.name == "link.telemetry_hz":
            self.scheduler.set_rates(telemetry_hz=v)
        elif ev.name == "link.ranges_hz":
            self.scheduler.set_rates(ranges_hz=v)
        elif ev.name == "link.budget_bytes_s":
            self.scheduler.set_rates(budget_bytes_s=v)
        self._on_param(ev.name, v)
        self.endpoint.ack_command(ev.request_id, True, Reason.OK, f"{ev.name} = {v:g}",
                                  now_s=now_s)
