"""One direction of a UART on the virtual clock: frames leave back to back, byte by byte.

Why it exists: at 115200 baud 8N1 a byte takes 10 bits = 86.8 us, so a 58-byte RANGE_INFO
occupies the wire for ~5 ms, which is as long as half a PII 5 conversation and limits the
range rate. A device queues each frame with the time it is ready; the line sends it as
soon as the previous frame is out; ``take(now_s)`` returns every byte whose stop bit has
passed, so a host polling mid-frame gets a partial frame, as from a real port.
"""

from __future__ import annotations

from collections import deque

BITS_PER_BYTE_8N1 = 10  # start bit, 8 data bits, stop bit


def byte_time_s(baud: int) -> float:
    """Seconds one 8N1 byte occupies the wire."""
    return BITS_PER_BYTE_8N1 / baud


class UartLine:
    """Frames queued on one wire; see the module docstring."""

    __slots__ = ("_frames", "_free_s", "byte_s")

    def __init__(self, baud: int) -> None:
        if baud <= 0:
            raise ValueError(f"baud must be positive; got {baud}")
        self.byte_s = byte_time_s(baud)
        # [start_s, data, bytes already taken]
        self._frames: deque[list[object]] = deque()
        self._free_s = float("-inf")

    @property
    def free_at_s(self) -> float:
        """When the last queued frame's last byte is out (-inf when nothing was sent)."""
        return self._free_s

    @property
    def idle(self) -> bool:
        return not self._frames

    def send(self, data: bytes, ready_s: float) -> float:
        """Queue ``data`` ready at ``ready_s``; returns when its last byte is out."""
        start = max(self._free_s, ready_s)
        self._free_s = start + len(data) * self.byte_s
        self._frames.append([start, data, 0])
        return self._free_s

    def end_of_frame_s(self, n_bytes: int, ready_s: float) -> float:
        """When a frame of ``n_bytes`` ready at ``ready_s`` would be out, if sent next."""
        start = max(self._free_s, ready_s)
        return start + n_bytes * self.byte_s

    def head_end_s(self) -> float | None:
        """When the frame now on the wire is complete (None when the line is idle)."""
        if not self._frames:
            return None
        start, data, _ = self._frames[0]
        return start + len(data) * self.byte_s  # type: ignore[operator, arg-type]

    def backlog_bytes(self, now_s: float) -> float:
        """Bytes queued but not yet on the wire at ``now_s``."""
        return max(0.0, (self._free_s - now_s) / self.byte_s)

    def take(self, now_s: float) -> bytes:
        """Every byte completely transmitted by ``now_s`` and not taken before."""
        frames = self._frames
        if not frames:
            return b""
        out: list[bytes] = []
        byte_s = self.byte_s
        while frames:
            f = frames[0]
            start: float = f[0]  # type: ignore[assignment]
            data: bytes = f[1]  # type: ignore[assignment]
            sent: int = f[2]  # type: ignore[assignment]
            # Byte k is complete at start + (k + 1) * byte_s; the epsilon absorbs the
            # rounding of a caller that polls at exactly head_end_s().
            done = int((now_s - start) / byte_s + 1e-6)
            if done >= len(data):
                out.append(data[sent:] if sent else data)
                frames.popleft()
                continue
            if done > sent:
                out.append(data[sent:done])
                f[2] = done
            break
        return b"".join(out)

    def clear(self) -> None:
        """Drop everything queued (power loss)."""
        self._frames.clear()
        self._free_s = float("-inf")
