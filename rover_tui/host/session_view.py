"""The session's state translated into the frozen view parts the screens render.

``HostSession.view`` assembles a :class:`~rover_tui.host.view.RoverView` from these pure
functions: the link panel's numbers (``link_view``), the latest telemetry in SI units
(``telemetry_view``) and the alarms the banner shows (``alarms``). They take everything
they read as arguments and keep nothing, so the words and thresholds the operator sees
are decided in one place, apart from the event handling that gathers the state, and can
be tested from hand-built inputs.
"""

from __future__ import annotations

from rover_tui.host.view import Alarm, AlarmKind, EstopStatus, LinkView, TelemetryView
from rover_tui.link.hostlink import RoverHeartbeat, Telemetry
from rover_tui.link.hostlink_session import HostEndpoint
from rover_tui.link.hostlink_wire import PROTOCOL_MAJOR
from rover_tui.link.transport import LinkState
from rover_tui.nav.types import RunState

__all__ = ["alarms", "link_view", "telemetry_view"]


def link_view(
    ep: HostEndpoint,
    now_s: float,
    *,
    heartbeat: RoverHeartbeat | None,
    transport: LinkState | None,
    transport_detail: str,
    auth_failures: int,
    radio_tx_failures: int,
    url: str,
) -> LinkView:
    """The link panel: the port, the endpoint's statistics and the rover's identity."""
    st = ep.stats(now_s)
    hb = heartbeat
    proto = (hb.protocol_major, hb.protocol_minor) if hb is not None else None
    return LinkView(
        transport=transport,
        transport_detail=transport_detail,
        ready=ep.ready,
        link_ok=ep.link_ok(now_s),
        heartbeat_age_s=st.heartbeat_age_s,
        loss_ratio=st.loss_ratio,
        frames_received=st.frames_received,
        frames_lost=st.frames_lost,
        frames_sent=st.frames_sent,
        retries=st.retries,
        rtt_s=st.rtt_smoothed_s,
        crc_errors=st.crc_errors,
        bad_frames=st.bad_frames,
        auth_failures=auth_failures,
        rover_auth_failures=st.rover_auth_failures,
        radio_tx_failures=radio_tx_failures,
        rover_id=hb.rover_id if hb is not None else None,
        rover_software=hb.software_version if hb is not None else "",
        rover_protocol=proto,
        protocol_mismatch=proto is not None and proto[0] != PROTOCOL_MAJOR,
        boot_id=ep.boot_id,
        url=url,
    )


def telemetry_view(t: Telemetry | None, age_s: float) -> TelemetryView | None:
    """The latest telemetry in SI units (None before any), received ``age_s`` ago."""
    if t is None:
        return None
    c = t.cov
    fix = t.fix
    return TelemetryView(
        age_s=age_s,
        rover_time_ms=t.rover_time_ms,
        state=t.state,
        plan_id=t.plan_id,
        step_index=t.step_index,
        step_count=t.step_count,
        x_m=t.x_mm / 1000.0,
        y_m=t.y_mm / 1000.0,
        vx_m_s=t.vx_mm_s / 1000.0,
        vy_m_s=t.vy_mm_s / 1000.0,
        std_x_m=c.std_x_mm / 1000.0,
        std_y_m=c.std_y_mm / 1000.0,
        std_vx_m_s=c.std_vx_mm_s / 1000.0,
        std_vy_m_s=c.std_vy_mm_s / 1000.0,
        heading_deg=t.heading_deg,
        heading_std_deg=t.heading_std_deg,
        imu_yaw_deg=t.imu_yaw_deg,
        yaw_offset_deg=t.yaw_offset_deg,
        left_pwm_pct=t.left_pwm_pct,
        right_pwm_pct=t.right_pwm_pct,
        flags=t.flags,
        fix_x_m=fix.x_mm / 1000.0 if fix is not None else None,
        fix_y_m=fix.y_mm / 1000.0 if fix is not None else None,
        fix_age_ms=fix.age_ms if fix is not None else None,
    )


def alarms(
    link: LinkView,
    state: RunState | None,
    now_s: float,
    *,
    link_timeout_s: float,
    transport_open_s: float | None,
    estop: EstopStatus,
    fault_text: str,
    rover_refused: int | None,
) -> tuple[Alarm, ...]:
    """The banner's alarms, most urgent kinds first.

    ``transport_open_s`` is when the port opened (None unless open), ``fault_text`` the
    last rover error line, ``rover_refused`` the host frames the rover refused while that
    alarm lasts (None otherwise).
    """
    out: list[Alarm] = []
    timeout = link_timeout_s
    if link.transport is LinkState.LOST:
        out.append(Alarm(AlarmKind.LINK_LOST, "LINK LOST",
                         f"port lost: {link.transport_detail}"))
    elif link.transport is LinkState.CLOSED:
        out.append(Alarm(AlarmKind.LINK_LOST, "LINK CLOSED", "the port is closed"))
    elif link.ready and not link.link_ok:
        age = link.heartbeat_age_s
        since = f"{age:.1f} s" if age is not None else "a while"
        out.append(Alarm(AlarmKind.LINK_LOST, "LINK LOST",
                         f"no rover frame for {since} (timeout {timeout:g} s)"))
    elif (not link.ready and transport_open_s is not None
          and now_s - transport_open_s > timeout):
        out.append(Alarm(AlarmKind.LINK_LOST, "NO ROVER",
                         f"port open for {now_s - transport_open_s:.0f} s, no "
                         "verified rover heartbeat"))
    if estop is EstopStatus.REQUESTED:
        where = "retrying" if link.ready else "no rover heard: sent as soon as it is"
        out.append(Alarm(AlarmKind.ESTOP, "E-STOP SENT",
                         f"not yet acknowledged by the rover ({where})"))
    elif state is RunState.ESTOPPED:
        out.append(Alarm(AlarmKind.ESTOP, "E-STOPPED",
                         "latched on the rover: RESET when it is safe"))
    if state is RunState.FAULT:
        out.append(Alarm(AlarmKind.FAULT, "ROVER FAULT",
                         fault_text or "safe stop after a fault; see the events"))
    if link.auth_failures and not link.ready:
        out.append(Alarm(AlarmKind.AUTH, "AUTHENTICATION FAILING",
                         f"{link.auth_failures} rover frame(s) refused: wrong key file?"))
    elif rover_refused is not None:
        out.append(Alarm(AlarmKind.AUTH, "ROVER REFUSED FRAMES",
                         f"{rover_refused} host-direction frame(s) failed authentication on "
                         "the rover: tampering, a replay or another host"))
    if link.protocol_mismatch and link.rover_protocol is not None:
        out.append(Alarm(AlarmKind.PROTOCOL, "PROTOCOL MISMATCH",
                         f"rover protocol {link.rover_protocol[0]}, TUI {PROTOCOL_MAJOR}"))
    return tuple(out)
