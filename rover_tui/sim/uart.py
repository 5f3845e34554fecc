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
_INF = float("inf")
_QUIET_MARGIN = 1 - 1e-5  # see UartLine.quiet_until_s


def byte_time_s(baud: int) -> float:
    """Seconds one 8N1 byte occupies the wire."""
    return BITS_PER_BYTE_8N1 / baud


class UartLine:
    """Frames queued on one wire; see the module docstring."""

    __slots__ = ("_free_s", "_sent", "byte_s", "frames", "frames_taken", "quiet_until_s")

    def __init__(self, baud: int) -> None:
        if baud <= 0:
            raise ValueError(f"baud must be positive; got {baud}")
        self.byte_s = byte_time_s(baud)
        # (start_s, end_s, data) per queued frame, read-only outside this class; only the
        # head can be partly taken (_sent bytes). frames_taken counts the frames completed.
        self.frames: deque[tuple[float, float, bytes]] = deque()
        self.frames_taken = 0
        self._sent = 0
        self._free_s = float("-inf")
        # Before this time ``take`` returns nothing new (inf: nothing queued). It sits a
        # hundred-thousandth of a byte before the next byte's stop bit, well clear of the
        # rounding that ``take``'s own epsilon absorbs, so polling early is exact and cheap.
        self.quiet_until_s = _INF

    @property
    def free_at_s(self) -> float:
        """When the last queued frame's last byte is out (-inf when nothing was sent)."""
        return self._free_s

    @property
    def idle(self) -> bool:
        return not self.frames

    def send(self, data: bytes, ready_s: float) -> float:
        """Queue ``data`` ready at ``ready_s``; returns when its last byte is out."""
        start = max(self._free_s, ready_s)
        self._free_s = end = start + len(data) * self.byte_s
        frames = self.frames
        if not frames:
            self.quiet_until_s = start + _QUIET_MARGIN * self.byte_s
        frames.append((start, end, data))
        return end

    def end_of_frame_s(self, n_bytes: int, ready_s: float) -> float:
        """When a frame of ``n_bytes`` ready at ``ready_s`` would be out, if sent next."""
        start = max(self._free_s, ready_s)
        return start + n_bytes * self.byte_s

    def head_end_s(self) -> float | None:
        """When the frame now on the wire is complete (None when the line is idle)."""
        frames = self.frames
        return frames[0][1] if frames else None

    def backlog_bytes(self, now_s: float) -> float:
        """Bytes queued but not yet on the wire at ``now_s``."""
        return max(0.0, (self._free_s - now_s) / self.byte_s)

    def take(self, now_s: float) -> bytes:
        """Every byte completely transmitted by ``now_s`` and not taken before."""
        if now_s < self.quiet_until_s:
            return b""
        frames = self.frames  # not empty: quiet_until_s is inf when it is
        byte_s = self.byte_s
        start, _, data = frames[0]
        sent = self._sent
        # Byte k is complete at start + (k + 1) * byte_s; the epsilon absorbs the rounding
        # of a caller that polls at exactly head_end_s().
        done = int((now_s - start) / byte_s + 1e-6)
        if done < len(data):  # mid-frame: a partial frame, as from a real port
            if done <= sent:
                return b""
            self._sent = done
            self.quiet_until_s = start + (done + _QUIET_MARGIN) * byte_s
            return data[sent:done]
        frames.popleft()
        if not frames:  # the usual case: the one frame on the wire is complete
            self._sent = 0
            self.frames_taken += 1
            self.quiet_until_s = _INF
            return data[sent:] if sent else data
        out = [data[sent:] if sent else data]
        taken = 1
        sent = 0
        quiet = _INF
        while frames:
            start, _, data = frames[0]
            done = int((now_s - start) / byte_s + 1e-6)
            if done >= len(data):
                out.append(data)
                frames.popleft()
                taken += 1
                continue
            if done > 0:
                out.append(data[:done])
                sent = done
            quiet = start + (sent + _QUIET_MARGIN) * byte_s
            break
        self._sent = sent
        self.frames_taken += taken
        self.quiet_until_s = quiet
        return out[0] if len(out) == 1 else b"".join(out)

    def clear(self) -> None:
        """Drop everything queued (power loss)."""
        self.frames.clear()
        self._sent = 0
        self._free_s = float("-inf")
        self.quiet_until_s = _INF
