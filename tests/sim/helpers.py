"""Shared drivers for the simulator tests: run a device or a rig on the virtual clock."""

from __future__ import annotations

import math

from rover_tui.link.framing import BadFrame
from rover_tui.link.rcm import RangeInfo, RangeRequest, RcmDecoder, RcmMessage
from rover_tui.link.rcm import encode as rcm_encode
from rover_tui.link.xbus import XbusDecoder, XbusMessage
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import Pose2D
from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.config import SimConfig
from rover_tui.sim.device import UartDevice
from rover_tui.sim.rig import SimRig
from rover_tui.sim.world import SimWorld

START = Pose2D(0.0, 1.0, math.pi / 2)


def still_world(config: SimConfig, start: Pose2D = START) -> tuple[VirtualClock, SimWorld]:
    clock = VirtualClock()
    return clock, SimWorld(DEFAULT_SITE, config, start, clock)


def run_device(dev: UartDevice, until_s: float, now_s: float = 0.0) -> list[tuple[float, bytes]]:
    """Poll ``dev`` at each of its events up to ``until_s``: [(time, bytes)]."""
    out: list[tuple[float, bytes]] = []
    t = now_s
    while True:
        nxt = dev.next_event_s()
        if nxt is None or nxt > until_s:
            break
        t = max(t, nxt)
        data = dev.poll(t)
        if data:
            out.append((t, data))
    data = dev.poll(until_s)
    if data:
        out.append((until_s, data))
    return out


def decode_rcm(chunks: list[tuple[float, bytes]]) -> list[tuple[float, RcmMessage | BadFrame]]:
    dec = RcmDecoder()
    return [(t, m) for t, data in chunks for m in dec.feed(data)]


def decode_xbus(chunks: list[tuple[float, bytes]]) -> list[tuple[float, XbusMessage | BadFrame]]:
    dec = XbusDecoder()
    return [(t, m) for t, data in chunks for m in dec.feed(data)]


def range_loop(rig: SimRig, n: int, anchors: tuple[int, ...] | None = None,
               t_max_s: float = 1e6) -> list[RangeInfo]:
    """Send the next request as soon as the previous RANGE_INFO is in; return n infos."""
    anchors = anchors or rig.site.anchor_ids
    dec = RcmDecoder()
    infos: list[RangeInfo] = []
    msg_id, pending = 0, False
    while not rig.rcm.ready:
        rig.advance_to(rig.next_event_s() or rig.now_s + 0.01)
    rig.rcm_port.read_available()
    while len(infos) < n and rig.now_s < t_max_s:
        if not pending:
            msg_id = (msg_id + 1) & 0xFFFF
            rig.rcm_port.write(rcm_encode(RangeRequest(msg_id, anchors[msg_id % len(anchors)])))
            pending = True
        nxt = rig.next_event_s()
        rig.advance_to(nxt if nxt is not None else rig.now_s + 0.01)
        for m in dec.feed(rig.rcm_port.read_available()):
            if isinstance(m, RangeInfo) and m.msg_id == msg_id:
                infos.append(m)
                pending = False
    return infos
