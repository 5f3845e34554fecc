"""Cost of the simulator per simulated second (a measurement script, not a test).

    .venv/bin/python tests/sim/bench_sim_cost.py [--seconds 60] [--rcm-baud 115200]

Drives a ``SimRig`` the way the runner's ``--sim --speed max`` loop will: an event-driven
loop that sends the next SEND_RANGE_REQUEST (round robin over the anchors) as soon as the
previous RANGE_INFO is in, lets the MTi stream Euler + free acceleration at 100 Hz, and
sets a wheel command every 20 ms (50 Hz). Like the runner, it decodes both streams as they
come. It reports the time per simulated second with that host-side decoding (and the
request encoding) subtracted, measured again separately on the same bytes, and per device
event. Times are this process's CPU time (``time.process_time``), so other jobs on a
shared machine disturb them less than wall time; the best of ``--repeat`` runs is shown.
"""

from __future__ import annotations

import argparse
import math
import time

from rover_tui.link.rcm import RangeInfo, RangeRequest, RcmDecoder
from rover_tui.link.rcm import encode as rcm_encode
from rover_tui.link.xbus import (
    GoToConfig,
    GoToMeasurement,
    SetOutputConfiguration,
    XbusDecoder,
    Xdi,
)
from rover_tui.link.xbus import encode as xbus_encode
from rover_tui.nav.types import WheelCommand
from rover_tui.sim.config import SimConfig
from rover_tui.sim.rig import SimRig


def run(seconds: float, rcm_baud: int) -> dict[str, float]:
    rig = SimRig(SimConfig(seed=1, rcm_baud=rcm_baud))
    rcm_dec, imu_dec = RcmDecoder(), XbusDecoder()
    rcm_bytes: list[bytes] = []
    imu_bytes: list[bytes] = []
    anchors = rig.site.anchor_ids
    # Configure the IMU like the runner will: Euler + free acceleration at 100 Hz.
    rig.advance_to(0.06)
    rig.imu_port.write(xbus_encode(GoToConfig()))
    rig.advance_to(0.08)
    rig.imu_port.write(xbus_encode(SetOutputConfiguration(
        ((Xdi.PACKET_COUNTER, 0xFFFF), (Xdi.SAMPLE_TIME_FINE, 0xFFFF),
         (Xdi.EULER_ANGLES, 100), (Xdi.FREE_ACCELERATION, 100), (Xdi.STATUS_WORD, 0xFFFF)))))
    rig.advance_to(0.10)
    rig.imu_port.write(xbus_encode(GoToMeasurement()))
    rig.advance_to(0.12)
    rig.rcm_port.read_available()
    rig.imu_port.read_available()
    msg_id, next_cmd, ranges, wakes = 0, 0.12, 0, 0
    pending = False
    t_end = 0.12 + seconds
    wall0 = time.process_time()
    while rig.now_s < t_end:
        ev = rig.next_event_s()
        t = min(next_cmd, t_end, ev if ev is not None else math.inf)
        rig.advance_to(t)
        wakes += 1
        data = rig.rcm_port.read_available()
        if data:
            rcm_bytes.append(data)
            for m in rcm_dec.feed(data):
                if isinstance(m, RangeInfo):
                    ranges += 1
                    pending = False
        data = rig.imu_port.read_available()
        if data:
            imu_bytes.append(data)
            imu_dec.feed(data)  # as the runner does; subtracted below with the RCM decoding
        if not pending:
            msg_id = (msg_id + 1) & 0xFFFF
            rig.rcm_port.write(rcm_encode(RangeRequest(msg_id, anchors[msg_id % len(anchors)])))
            pending = True
        if rig.now_s >= next_cmd:
            k = int(rig.now_s / 5.0) % 2  # drive 5 s, turn 5 s, ...
            rig.motors.set(WheelCommand(70.0, 50.0) if k == 0 else WheelCommand(-50.0, 36.0))
            next_cmd += 0.02
    total = time.process_time() - wall0
    # Host-side decoding of the same bytes, to subtract (it is the runner's cost).
    wall1 = time.process_time()
    d1, d2 = RcmDecoder(), XbusDecoder()
    for b in rcm_bytes:
        d1.feed(b)
    for b in imu_bytes:
        d2.feed(b)
    decode = time.process_time() - wall1
    # Host-side request encoding, also the runner's.
    wall2 = time.process_time()
    for k in range(ranges):
        rcm_encode(RangeRequest(k & 0xFFFF, anchors[k % len(anchors)]))
    encode = time.process_time() - wall2
    imu_frames = rig.imu.stats.frames
    events = ranges + imu_frames + seconds * 50
    sim_s = total - decode - encode
    return {
        "simulated_s": seconds,
        "ranges_per_s": ranges / seconds,
        "imu_frames_per_s": imu_frames / seconds,
        "loop_wakes_per_s": wakes / seconds,
        "total_ms_per_sim_s": 1000 * total / seconds,
        "host_decode_ms_per_sim_s": 1000 * (decode + encode) / seconds,
        "sim_ms_per_sim_s": 1000 * sim_s / seconds,
        "sim_us_per_event": 1e6 * sim_s / events,
        "speedup_sim_only": seconds / sim_s,
    }


def codec_floor_ms(ranges_per_s: float, imu_frames_per_s: float) -> float:
    """CPU ms per simulated second spent in the link codecs alone (no simulator code):
    per exchange one request decode, a RangeConfirm and a RangeInfo built and encoded; per
    IMU frame one MtData2 built and encoded. The simulator cannot go below this."""
    import timeit

    from rover_tui.link.rcm import RangeConfirm
    from rover_tui.link.xbus import MtData2

    def best(f: object, n: int = 2000) -> float:
        return min(timeit.repeat(f, number=n, repeat=15, timer=time.process_time)) / n  # type: ignore[arg-type]

    req = rcm_encode(RangeRequest(5, 101))
    dec = RcmDecoder()
    exchange = (
        best(lambda: rcm_encode(RangeInfo(1, 106, 0, 0, 9, 2345, 2400, 2350, 25, 300, 40, -12,
                                          50, 7, 9, 9, 250, 12000, 5000, 123456)))
        + best(lambda: rcm_encode(RangeConfirm(7, 0)))
        + best(lambda: dec.feed(req))
    )
    layout = (0x1020, 0x1060, 0x2030, 0x4030, 0xE020)
    frame = best(lambda: xbus_encode(MtData2(
        packet_counter=5, sample_time_fine=100, euler_deg=(1.0, 2.0, 3.0),
        free_acc_m_s2=(0.1, 0.2, 0.3), status_word=3, layout=layout)))
    return 1000 * (ranges_per_s * exchange + imu_frames_per_s * frame)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rcm-baud", type=int, default=115200)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    runs = [run(args.seconds, args.rcm_baud) for _ in range(args.repeat)]
    best = min(runs, key=lambda r: r["sim_ms_per_sim_s"])
    best["codec_floor_ms_per_sim_s"] = codec_floor_ms(best["ranges_per_s"],
                                                      best["imu_frames_per_s"])
    for k, v in best.items():
        print(f"{k:28s} {v:10.2f}")


if __name__ == "__main__":
    main()
