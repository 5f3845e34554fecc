"""Link health: is the rover heard, how well, and who it is.

Transport state and URL, the rover's id, software and protocol version (with a warning
when the major differs), heartbeat age, packet loss, retries, round-trip time, and the
counters of refused frames (CRC, malformed, authentication on both sides, XBee TX
failures); with ``detail`` (tall terminals) also the frame counts, the rover's boot id
and what the transport last said. ``compact_text`` is the two-line form for short
terminals, ``column_text`` a narrow one-item-a-line form for small ones (beside the
mission panel). They are pure, for the tests; the widget only shows them.
"""

from __future__ import annotations

from rich.text import Text

from rover_tui.host.view import LinkView
from rover_tui.widgets.live_text import LiveText

__all__ = ["LinkHealth", "column_text", "compact_text", "health_text"]

_DETAIL_COLS = 42  # the Live screen's link panel


def health_text(link: LinkView, *, detail: bool = False) -> Text:
    text = Text()
    state = link.transport.value.upper() if link.transport is not None else "REPLAY"
    bad = link.transport is not None and link.transport.value in ("lost", "closed")
    text.append("port ", style="bold")
    text.append(state, style="bold red" if bad else "bold green")
    if link.url:
        text.append(f" {link.url}")
    text.append("\nrover ", style="bold")
    if link.rover_id is None:
        text.append("not heard", style="bold red" if link.auth_failures else "")
    else:
        proto = ("?" if link.rover_protocol is None
                 else f"{link.rover_protocol[0]}.{link.rover_protocol[1]}")
        text.append(f"{link.rover_id} · {link.rover_software or '?'} · protocol {proto}")
        if link.protocol_mismatch:
            text.append(" MISMATCH", style="bold red")
    text.append("\nheartbeat ", style="bold")
    age = link.heartbeat_age_s
    if age is None:
        text.append("none")
    else:
        text.append(f"{age:.1f} s ago", style="" if link.link_ok else "bold red")
    rtt = "-" if link.rtt_s is None else f"{1000 * link.rtt_s:.0f} ms"
    text.append(f"   rtt {rtt}")
    text.append("\nloss ", style="bold")
    loss = 100.0 * link.loss_ratio
    text.append(f"{loss:.1f} %", style="bold red" if loss >= 5.0 else "")
    text.append(f" ({link.frames_lost}/{link.frames_received + link.frames_lost})")
    text.append(f"   retries {link.retries}")
    text.append("\nerrors ", style="bold")
    refused = (f"crc {link.crc_errors} bad {link.bad_frames} auth {link.auth_failures}"
               f" rover refused {link.rover_auth_failures}")  # fits the 42-column panel
    alarming = link.auth_failures or link.rover_auth_failures
    text.append(refused, style="bold red" if alarming else "")
    if link.radio_tx_failures:
        text.append(f" · radio tx {link.radio_tx_failures}", style="bold red")
    if detail:
        text.append("\nframes ", style="bold")
        text.append(f"rx {link.frames_received} tx {link.frames_sent} lost {link.frames_lost}")
        text.append("\nboot ", style="bold")
        text.append("-" if link.boot_id is None else f"0x{link.boot_id:08X}")
        # one line (the panel's height follows its line count)
        if link.transport_detail and link.transport_detail != link.url:
            said = link.transport_detail
            said = said if len(said) <= _DETAIL_COLS else said[:_DETAIL_COLS - 1] + "…"
            text.append("\n")
            text.append(said, style="bold red" if bad else "dim")
    return text


def _pulse(link: LinkView) -> tuple[str, str, str, str, str]:
    """(heartbeat age, its style, loss %, its style, rtt) as the short forms show them."""
    age = link.heartbeat_age_s
    loss = 100.0 * link.loss_ratio
    return ("none" if age is None else f"{age:.1f} s", "" if link.link_ok else "bold red",
            f"{loss:.1f} %", "bold red" if loss >= 5.0 else "",
            "-" if link.rtt_s is None else f"{1000 * link.rtt_s:.0f} ms")


def _counters(link: LinkView, text: Text, before: str) -> None:
    alarming = link.auth_failures or link.rover_auth_failures
    text.append(before)
    text.append(f"crc {link.crc_errors} auth {link.auth_failures}/{link.rover_auth_failures}",
                style="bold red" if alarming else "")


def compact_text(link: LinkView) -> Text:
    """Two lines for short terminals: the pulse, then who and the error counters."""
    hb, hb_style, loss, loss_style, rtt = _pulse(link)
    text = Text()
    text.append("hb ", style="bold")
    text.append(hb, style=hb_style)
    text.append(f"  loss {loss}", style=loss_style)
    text.append(f"  retries {link.retries}  rtt {rtt}")
    who = "rover ?" if link.rover_id is None else f"rover {link.rover_id} {link.rover_software}"
    _counters(link, text, f"\n{who}  ")
    return text


def column_text(link: LinkView) -> Text:
    """Six short lines (at most 16 cells but the rover's software name) for a small
    terminal, where the panel sits beside the mission panel: the pulse first."""
    hb, hb_style, loss, loss_style, rtt = _pulse(link)
    text = Text()
    for label, value, style in (("hb ", hb, hb_style), ("\nloss ", loss, loss_style),
                                ("\nretries ", str(link.retries), ""), ("\nrtt ", rtt, "")):
        text.append(label, style="bold")
        text.append(value, style=style)
    text.append("\nrover ", style="bold")
    text.append("?" if link.rover_id is None else f"{link.rover_id} {link.rover_software}")
    _counters(link, text, "\n")
    return text


class LinkHealth(LiveText):
    """See the module docstring; ``show(link)`` sets it."""

    DEFAULT_CSS = """
    LinkHealth {
        height: auto;
        padding: 0 1;
    }
    """

    def show(self, link: LinkView, *, compact: bool = False, detail: bool = False,
             column: bool = False) -> None:
        """``column`` (a small terminal) wins over ``compact`` (a short one)."""
        if column:
            self.show_text(column_text(link))
        elif compact:
            self.show_text(compact_text(link))
        else:
            self.show_text(health_text(link, detail=detail))
