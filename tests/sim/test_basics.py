"""Clock, noise streams and UART byte timing: the simulator's foundations."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.sim.clock import ClockError, VirtualClock
from rover_tui.sim.noise import NoiseBank, NoiseStream
from rover_tui.sim.uart import UartLine, byte_time_s


def test_clock_moves_forward_only() -> None:
    c = VirtualClock(1.5)
    assert c.now_s == 1.5
    c.advance_to(1.5)
    c.advance_to(2.0)
    assert c.now_s == 2.0
    with pytest.raises(ClockError, match="backwards"):
        c.advance_to(1.9)
    with pytest.raises(ClockError, match="non-finite"):
        c.advance_to(math.nan)
    with pytest.raises(ClockError):
        VirtualClock(math.inf)


def test_noise_streams_are_seeded_and_independent() -> None:
    s1, s2 = NoiseStream(7, "x"), NoiseStream(7, "x")
    first = [s1.normal() for _ in range(1000)]  # spans two generated blocks
    assert first == [s2.normal() for _ in range(1000)]
    assert len(set(first)) == 1000
    # drawing from another source does not change this one
    bank = NoiseBank(7)
    other = bank.stream("y")
    for _ in range(600):
        other.normal()
    x = bank.stream("x")
    assert [x.normal() for _ in range(1000)] == first
    assert bank.stream("x") is x
    assert NoiseStream(8, "x").normal() != first[0]
    assert NoiseStream(7, "y").normal() != first[0]
    assert 0.0 <= NoiseStream(1, "u").uniform() < 1.0


def test_noise_statistics() -> None:
    s = NoiseStream(3, "stats")
    xs = [s.normal() for _ in range(20000)]
    mean = sum(xs) / len(xs)
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / len(xs))
    assert abs(mean) < 0.03 and abs(sd - 1.0) < 0.03
    us = [s.uniform() for _ in range(20000)]
    assert abs(sum(us) / len(us) - 0.5) < 0.01


def test_uart_byte_timing_at_115200() -> None:
    assert byte_time_s(115200) == pytest.approx(86.806e-6, rel=1e-4)
    line = UartLine(115200)
    end = line.send(bytes(58), ready_s=1.0)
    assert end - 1.0 == pytest.approx(58 * 10 / 115200)  # ~5.03 ms: a RANGE_INFO
    assert 0.00503 < end - 1.0 < 0.00504
    assert line.head_end_s() == end
    assert line.take(1.0) == b""
    part = line.take(1.0 + 10.5 * byte_time_s(115200))
    assert len(part) == 10  # a host polling mid-frame gets a partial frame
    rest = line.take(end)
    assert len(rest) == 48 and line.idle and line.head_end_s() is None


def test_uart_frames_queue_back_to_back() -> None:
    line = UartLine(9600)
    b = byte_time_s(9600)
    e1 = line.send(b"A" * 10, 0.0)
    e2 = line.send(b"B" * 5, 0.001)  # ready while A is still on the wire
    assert e1 == pytest.approx(10 * b)
    assert e2 == pytest.approx(15 * b)
    assert line.end_of_frame_s(4, 0.0) == pytest.approx(19 * b)
    assert line.backlog_bytes(0.0) == pytest.approx(15)
    assert line.take(e2) == b"A" * 10 + b"B" * 5
    e3 = line.send(b"C", 1.0)  # idle line: starts when ready
    assert e3 == pytest.approx(1.0 + b)
    line.clear()
    assert line.idle and line.take(2.0) == b""
    with pytest.raises(ValueError):
        UartLine(0)


def _reference_take(frames: list[list], now_s: float, byte_s: float) -> bytes:
    """The byte timing without shortcuts: byte k of a frame is out at start + (k+1) byte_s."""
    out = b""
    while frames:
        start, data, sent = frames[0]
        done = int((now_s - start) / byte_s + 1e-6)
        if done >= len(data):
            out += data[sent:]
            frames.pop(0)
            continue
        if done > sent:
            out += data[sent:done]
            frames[0][2] = done
        break
    return out


@given(
    st.lists(st.tuples(st.integers(1, 60), st.floats(0.0, 0.02)), min_size=1, max_size=6),
    st.lists(st.floats(0.0, 0.08), min_size=1, max_size=40),
    st.sampled_from([9600, 115200, 921600]),
)
def test_uart_take_matches_the_byte_timing_at_any_poll_times(
    sends: list[tuple[int, float]], polls: list[float], baud: int
) -> None:
    line = UartLine(baud)
    b = byte_time_s(baud)
    ref: list[list] = []
    free = -math.inf
    ready = 0.0
    for k, (n, gap) in enumerate(sends):
        ready += gap
        data = bytes([k]) * n
        line.send(data, ready)
        start = max(free, ready)
        free = start + n * b
        ref.append([start, data, 0])
    for now in sorted(polls) + [free, free + 1.0]:
        expected = _reference_take(ref, now, b)
        assert line.take(now) == expected
        assert (line.head_end_s() is None) == (not ref)
    assert line.idle
