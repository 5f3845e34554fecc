"""UI messages shared by several parts of the app: what the link's reader thread posts.

The reader thread of ``host.connection.Connection`` posts exactly these two messages and
does nothing else (STYLE: thread workers only post messages). ``LinkData`` coalesces: when
several are queued, Textual's ``can_replace`` merges them into the newest one, chunks in
order, so a rover streaming at full rate costs one dispatch per event-loop turn instead of
one per read, and no byte is dropped. Screen-specific messages live in their screens.
"""

from __future__ import annotations

from textual.message import Message

from rover_tui.link.transport import LinkState

__all__ = ["LinkData", "PortState"]


class LinkData(Message):
    """Bytes read from the radio port, each chunk with its read time (host clock)."""

    def __init__(self, data: bytes, t_s: float) -> None:
        super().__init__()
        self.chunks: list[tuple[bytes, float]] = [(data, t_s)]

    def can_replace(self, message: Message) -> bool:
        """Called by the message pump (on the app's thread) with the next pending message:
        this one is superseded by a newer ``LinkData`` after handing it our chunks."""
        if isinstance(message, LinkData):
            message.chunks[:0] = self.chunks
            self.chunks = []
            return True
        return False

    @property
    def total_bytes(self) -> int:
        return sum(len(d) for d, _ in self.chunks)


class PortState(Message):
    """The port's transport state changed (connecting, open, lost, closed)."""

    def __init__(self, state: LinkState, detail: str, t_s: float) -> None:
        super().__init__()
        self.state = state
        self.detail = detail
        self.t_s = t_s
