"""The host-link endpoints, sans-I/O (h11/h2 style): one import for the runner and the TUI.

``RoverEndpoint`` (``hostlink_rover``) and ``HostEndpoint`` (``hostlink_host``) turn bytes
and the caller's ``now_s`` into typed events and frames to send; neither touches a port,
thread or clock. Their events, configs and statistics live in ``hostlink_events``. The
frames and messages are in ``hostlink``, the authentication in ``hostlink_auth``, the
normative spec in docs/link-protocol.md.

A runner loop, in outline::

    ep = RoverEndpoint(key, rover_id=3, boot_id=new_boot_id(), start_s=time.monotonic())
    for event in ep.receive(radio.read(), now_s) + ep.poll(now_s):
        ...                       # CommandReceived -> executor, then ep.ack_command(...)
    ep.send_telemetry(telemetry, now_s)
    for frame in ep.outgoing():
        radio.write(frame)        # one frame per XBee TX packet in API mode
"""

from __future__ import annotations

from rover_tui.link.hostlink_events import (
    AuthRejected,
    CommandAcked,
    CommandFailed,
    CommandReceived,
    EventReceived,
    HeartbeatReceived,
    HostEvent,
    HostHeartbeatReceived,
    HostLinkConfig,
    HostLinkStats,
    LinkLost,
    LinkNotReady,
    LinkRestored,
    ParamAcked,
    ParamGetRequested,
    ParamSetRequested,
    ParamValueReceived,
    PeerUnsupported,
    PlanReceived,
    PlanTransferExpired,
    RangesReceived,
    RequestKind,
    RoverEvent,
    RoverLinkConfig,
    RoverLinkStats,
    RoverRebooted,
    TelemetryReceived,
    UploadFailed,
    UploadProgress,
    UploadSucceeded,
)
from rover_tui.link.hostlink_host import HostEndpoint
from rover_tui.link.hostlink_rover import RoverEndpoint, clip_utf8

__all__ = [
    "AuthRejected",
    "CommandAcked",
    "CommandFailed",
    "CommandReceived",
    "EventReceived",
    "HeartbeatReceived",
    "HostEndpoint",
    "HostEvent",
    "HostHeartbeatReceived",
    "HostLinkConfig",
    "HostLinkStats",
    "LinkLost",
    "LinkNotReady",
    "LinkRestored",
    "ParamAcked",
    "ParamGetRequested",
    "ParamSetRequested",
    "ParamValueReceived",
    "PeerUnsupported",
    "PlanReceived",
    "PlanTransferExpired",
    "RangesReceived",
    "RequestKind",
    "RoverEndpoint",
    "RoverEvent",
    "RoverLinkConfig",
    "RoverLinkStats",
    "RoverRebooted",
    "TelemetryReceived",
    "UploadFailed",
    "UploadProgress",
    "UploadSucceeded",
    "clip_utf8",
]
