"""Decode and encode throughput of the link codecs, fed as a serial port delivers bytes.

Not a test: prints one row per (protocol, message). Each stream is fed to a fresh decoder
in 64-byte chunks (a typical serial read); the best of several repeats is kept, since a
shared machine only ever makes a run slower. The last column estimates the CPU share on the
rover's BeagleBone (taken as BBB_SLOWDOWN times slower than this machine) at the rate the
rover needs.

To add a protocol or message, append one ``Case`` to ``CASES``: a sample stream of real
frames and a decoder factory (optionally an encoder call and the rate the rover needs).

    .venv/bin/python bench/codecs.py
"""

from __future__ import annotations

import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from rover_tui.link import hostlink, rcm, xbee, xbus
from rover_tui.link.framing import BadFrame
from rover_tui.nav.types import RunState

CHUNK_BYTES = 64
REPEATS = 9
STREAM_FRAMES = 2000
BBB_SLOWDOWN = 15.0  # the BeagleBone is 10-15x slower than a desktop core


class Decoder(Protocol):
    def feed(self, data: bytes) -> Sequence[object]: ...


@dataclass(frozen=True)
class Case:
    protocol: str
    message: str
    sample: bytes  # a sample stream (one or more frames); the benchmark repeats it
    decoder: Callable[[], Decoder]
    encode: Callable[[], bytes] | None = None  # encodes the same message once
    rate_hz: float | None = None  # rate the rover needs, for the BeagleBone estimate


RANGE_INFO = rcm.RangeInfo(
    msg_id=1, responder_id=106, range_status=0, antenna_mode=0, stopwatch_ms=20,
    prm_mm=2345, cre_mm=2400, fre_mm=2350, prm_err_mm=25, cre_err_mm=300, fre_err_mm=40,
    frv_mm_s=-120, frv_err_mm_s=50, measurement_type=5, req_led_flags=8, resp_led_flags=8,
    noise=250, vpeak=12000, coarse_tof_bins=5000, timestamp_ms=123456,
)  # fmt: skip
MTDATA2_TYPICAL = xbus.MtData2(
    packet_counter=31660,
    sample_time_fine=100_000,
    euler_deg=(-0.4656, -1.2019, 8.1677),
    free_acc_m_s2=(0.0224, 0.0114, 0.1189),
    status_word=3,
)
# The runner's IMU session reads only these fields (rover.imu_session), through the row
# decoder; the simulated MTi packs the same layout by name (sim.mti_device).
SAMPLE_FIELDS = ("euler_deg", "sample_time_fine", "packet_counter", "status_word")
TYPICAL_LAYOUT = (0x1020, 0x1060, 0x2030, 0x4030, 0xE020)  # the encoder's order of TYPICAL
TYPICAL_PACKER = xbus.MtData2Packer(TYPICAL_LAYOUT)
TYPICAL_VALUES = {"packet_counter": 31660, "sample_time_fine": 100_000,
                  "euler_deg": (-0.4656, -1.2019, 8.1677),
                  "free_acc_m_s2": (0.0224, 0.0114, 0.1189), "status_word": 3}
MTDATA2_WIDE = xbus.MtData2(
    temperature_c=31.5,
    packet_counter=1,
    sample_time_fine=100_000,
    quaternion=(1.0, 0.0, 0.0, 0.0),
    euler_deg=(0.0, 0.0, 90.0),
    acc_m_s2=(0.0, 0.0, 9.81),
    free_acc_m_s2=(0.0, 0.0, 0.0),
    rate_of_turn_rad_s=(0.01, 0.02, 0.03),
    mag_au=(0.3, 0.1, -0.9),
    status_word=3,
)

TELEMETRY = hostlink.Telemetry(
    rover_time_ms=123456, plan_id=0xC44EFB30, state=RunState.RUNNING,
    flags=hostlink.TelemetryFlags.POSITION_VALID | hostlink.TelemetryFlags.IMU_OK,
    step_index=2, step_count=7, x_mm=1523, y_mm=-2048, vx_mm_s=70, vy_mm_s=-1,
    cov=hostlink.StateCovariance(std_x_mm=4.5, std_y_mm=5.0, std_vx_mm_s=3.0, std_vy_mm_s=3.5),
    fix=hostlink.Fix(x_mm=1530, y_mm=-2040, age_ms=85), imu_yaw_deg=-87.25, heading_deg=92.5,
    heading_std_deg=0.75, yaw_offset_deg=179.75, left_pwm_pct=70, right_pwm_pct=50,
)  # fmt: skip

CASES: list[Case] = [
    Case(
        "rcm",
        "RANGE_INFO",
        rcm.encode(RANGE_INFO),
        rcm.RcmDecoder,
        lambda: rcm.encode(RANGE_INFO),
        rate_hz=113.0,
    ),
    Case(
        "xbus",
        "MTData2 cnt+time+euler+freeacc+status",
        xbus.encode(MTDATA2_TYPICAL),
        xbus.XbusDecoder,
        lambda: xbus.encode(MTDATA2_TYPICAL),
        rate_hz=100.0,
    ),
    Case(
        "xbus",
        "  the same, rows of 4 fields / packer",
        TYPICAL_PACKER.frame(TYPICAL_VALUES),
        lambda: xbus.MtData2RowDecoder(SAMPLE_FIELDS),
        lambda: TYPICAL_PACKER.frame(TYPICAL_VALUES),
        rate_hz=100.0,
    ),
    Case(
        "xbus",
        "MTData2 10 items",
        xbus.encode(MTDATA2_WIDE),
        xbus.XbusDecoder,
        lambda: xbus.encode(MTDATA2_WIDE),
        rate_hz=100.0,
    ),
    # XBee RX16 carrying a 60-byte host-link payload (it holds 0x11 and 0x13, escaped in
    # AP=2); rate: a 9600-baud radio link full of these frames, ~14 frames/s.
    Case(
        "xbee",
        "RX16 60-byte payload, AP=1",
        xbee.encode(xbee.Rx16Packet(0x0001, -40, bytes(range(60)))),
        xbee.XbeeDecoder,
        lambda: xbee.encode(xbee.Rx16Packet(0x0001, -40, bytes(range(60)))),
        rate_hz=14.0,
    ),
    Case(
        "xbee",
        "RX16 60-byte payload, AP=2",
        xbee.encode(xbee.Rx16Packet(0x0001, -40, bytes(range(60))), escaped=True),
        lambda: xbee.XbeeDecoder(escaped=True),
        lambda: xbee.encode(xbee.Rx16Packet(0x0001, -40, bytes(range(60))), escaped=True),
        rate_hz=14.0,
    ),
    # Our host link: the telemetry frame the rover sends at 10 Hz (decoded on the host).
    Case(
        "link",
        "Telemetry",
        hostlink.encode(TELEMETRY, seq=1),
        hostlink.LinkDecoder,
        lambda: hostlink.encode(TELEMETRY, seq=1),
        rate_hz=10.0,
    ),
]


def frames_in(case: Case) -> int:
    """Frames in one sample; a sample that does not decode cleanly is a broken entry."""
    out = case.decoder().feed(case.sample)
    if not out or any(isinstance(item, BadFrame) for item in out):
        raise SystemExit(f"{case.protocol} {case.message}: sample decodes to {out!r}")
    return len(out)


def decode_rate(case: Case) -> tuple[float, float]:
    """Best (frames/s, bytes/s) over REPEATS runs of >= STREAM_FRAMES frames, 64 B at a time."""
    per_sample = frames_in(case)
    stream = case.sample * -(-STREAM_FRAMES // per_sample)
    expected = len(stream) // len(case.sample) * per_sample
    chunks = [stream[k : k + CHUNK_BYTES] for k in range(0, len(stream), CHUNK_BYTES)]
    best = 0.0
    for _ in range(REPEATS):
        decoder = case.decoder()
        decoded = 0
        start = time.perf_counter()
        for chunk in chunks:
            decoded += len(decoder.feed(chunk))
        elapsed = time.perf_counter() - start
        if decoded != expected:
            raise SystemExit(f"{case.protocol} {case.message}: decoded {decoded}/{expected}")
        best = max(best, decoded / elapsed)
    return best, best * len(stream) / expected


def encode_rate(encode: Callable[[], bytes]) -> float:
    best = 0.0
    for _ in range(REPEATS):
        start = time.perf_counter()
        for _ in range(STREAM_FRAMES):
            encode()
        best = max(best, STREAM_FRAMES / (time.perf_counter() - start))
    return best


def cpu_name() -> str:
    """platform.processor(), or the model name from /proc/cpuinfo where that is empty."""
    name = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return f"{name} {line.split(':', 1)[1].strip()}".strip()
    except OSError:
        pass
    return name or "?"


def main() -> None:
    if TYPICAL_PACKER.frame(TYPICAL_VALUES) != xbus.encode(MTDATA2_TYPICAL):
        raise SystemExit("the packer's frame differs from encode's: a broken entry")
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}")
    impl = platform.python_implementation()
    print(f"python:  {impl} {platform.python_version()} ({sys.executable})")
    print(f"feed:    {CHUNK_BYTES}-byte chunks, best of {REPEATS} x {STREAM_FRAMES} frames")
    print(f"BBB:     CPU share at the needed rate, assuming {BBB_SLOWDOWN:g}x slower\n")
    head = (
        f"{'protocol':8} {'message':38} {'bytes':>5} {'decode/s':>10} {'MB/s':>6}"
        f" {'encode/s':>10} {'BBB CPU':>8}"
    )
    print(head)
    print("-" * len(head))
    for case in CASES:
        rate, bytes_s = decode_rate(case)
        mb_s = bytes_s / 1e6
        enc = f"{encode_rate(case.encode):10,.0f}" if case.encode else f"{'-':>10}"
        bbb = f"{100 * case.rate_hz * BBB_SLOWDOWN / rate:7.2f}%" if case.rate_hz else f"{'-':>8}"
        print(
            f"{case.protocol:8} {case.message:38} {len(case.sample):5} {rate:10,.0f}"
            f" {mb_s:6.2f} {enc} {bbb}"
        )


if __name__ == "__main__":
    main()
