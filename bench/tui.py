"""TUI benchmark: the operator app, headless, on the simulated rover streaming at full rate.

Prints the machine and its load, the measurements, then the bars as PASS/FAIL (exit
status 1 if any bar fails).

    .venv/bin/python bench/tui.py              # 60 s of mission (about 65 s in all)
    .venv/bin/python bench/tui.py --seconds 20

What runs: ``RoverApp`` with its default settings (a simulated rover started as a
subprocess, ``rover-runner --sim``, connected through the real link code over TCP, the
session recorded to a temporary folder) under Textual's headless driver at 120 x 40
(``App.run_test``), ``--autostart`` on ``missions/square-1m.yaml``. Once the rover is
heard the app raises its streams to the runner's maximum (``link.telemetry_hz`` and
``link.ranges_hz`` = 50) and the mission runs for ``--seconds`` on the Live screen.

Measured: Live screen updates (``LiveScreen.show`` calls that render; the app calls it at
a fixed 10 Hz from the newest view, whatever the telemetry rate), their rate and the worst
and median time between them; Textual frames actually composited; telemetry and range
frames received; the app process's CPU time over the mission (its reader thread
included, the simulated rover not) as a share of one core; start-up to the first live
frame (from constructing the app to the first Live update showing telemetry), split into
the runner's boot, connecting, and waiting for its first verified heartbeat.

Bars: Live updates >= 5 Hz with the worst gap <= 0.5 s; the app <= 25 % of one core;
start-up to the first live frame <= 2 s.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rover_tui.app import RoverApp
from rover_tui.config import DEV_KEY_FILE, Settings
from rover_tui.host.view import EventRow
from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.link.hostlink_session import RangesReceived, TelemetryReceived
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.screens.live import LiveScreen

BAR_RATE_HZ = 5.0
BAR_GAP_S = 0.5
BAR_CPU = 0.25
BAR_STARTUP_S = 2.0


def machine(load: tuple[float, float, float]) -> str:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        model = platform.processor()
    return (f"{platform.node()} · {platform.system()} {platform.release()} · Python "
            f"{platform.python_version()} · {os.cpu_count()} CPUs ({model or 'unknown'}) · "
            f"load before {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1, 5, 15 min)")


def first_event_s(events: tuple[EventRow, ...], code: str, text: str = "") -> float | None:
    return next((e.t_s for e in events if e.code == code and text in e.text), None)


async def run(seconds: float) -> int:
    load_before = os.getloadavg()
    logs = Path(tempfile.mkdtemp(prefix="rover-tui-bench-"))
    settings = Settings(mission_file=REPO / "missions" / "square-1m.yaml", autostart=True,
                        missions_dir=REPO / "missions", sites_dir=REPO / "sites",
                        logs_dir=logs / "logs", state_dir=logs / "state")
    key = load_key_file(DEV_KEY_FILE)
    updates: list[float] = []
    original_show = LiveScreen.show

    def counting_show(self: LiveScreen, *args: object, **kw: object) -> None:
        original_show(self, *args, **kw)  # type: ignore[arg-type]
        if self.ready:
            updates.append(time.monotonic())

    LiveScreen.show = counting_show  # type: ignore[method-assign]
    rx = {"telemetry": 0, "ranges": 0}
    t0 = time.monotonic()
    app = RoverApp(settings, key=key, site=DEFAULT_SITE)
    frames = 0
    async with app.run_test(size=(120, 40)) as pilot:
        original_refresh = app._display  # the composited frames Textual writes out

        def counting_display(*args: object, **kw: object) -> object:
            nonlocal frames
            frames += 1
            return original_refresh(*args, **kw)  # type: ignore[arg-type]

        app._display = counting_display  # type: ignore[method-assign]
        while app.first_live_frame_s is None:
            if time.monotonic() - t0 > 30:
                print("FAIL: no live frame within 30 s")
                return 1
            await pilot.pause(0.01)
        startup_s = app.first_live_frame_s - t0
        session = app.session
        now = time.monotonic()
        session.set_param("link.telemetry_hz", 50.0, now)
        session.set_param("link.ranges_hz", 50.0, now)
        app.link.flush(now)  # type: ignore[union-attr]
        original_receive = session.receive

        def counting_receive(data: bytes, now_s: float) -> list[object]:
            events = original_receive(data, now_s)
            for ev in events:
                if isinstance(ev, TelemetryReceived):
                    rx["telemetry"] += 1
                elif isinstance(ev, RangesReceived):
                    rx["ranges"] += 1
            return events  # type: ignore[return-value]

        session.receive = counting_receive  # type: ignore[method-assign]
        await pilot.pause(1.0)  # let the new rates settle
        updates.clear()
        frames = 0
        rx.update(telemetry=0, ranges=0)
        cpu0, wall0 = time.process_time(), time.monotonic()
        await pilot.pause(seconds)
        cpu1, wall1 = time.process_time(), time.monotonic()
        view = app.view
        state = view.state_text if view is not None else "?"
        events = view.events if view is not None else ()
    wall = wall1 - wall0
    gaps = [b - a for a, b in itertools.pairwise(updates)]
    rate = len(updates) / wall
    worst = max(gaps) if gaps else float("inf")
    median = statistics.median(gaps) if gaps else float("inf")
    cpu = (cpu1 - cpu0) / wall
    sim_up = first_event_s(events, "SIM", "serving")
    port_open = first_event_s(events, "PORT.OPEN")
    heard = first_event_s(events, "ROVER")
    print(f"machine: {machine(load_before)}")
    print(f"mission: square-1m, {wall:.1f} s measured, rover state at the end {state}")
    print(f"received: {rx['telemetry'] / wall:.1f} telemetry/s, {rx['ranges'] / wall:.1f} "
          "range batches/s (runner maximum 50 + 50)")
    print(f"Live screen updates: {len(updates)} ({rate:.2f} Hz); gap median {median * 1000:.0f}"
          f" ms, worst {worst * 1000:.0f} ms; Textual frames composited: {frames} "
          f"({frames / wall:.1f}/s)")
    print(f"app CPU: {cpu1 - cpu0:.2f} s in {wall:.1f} s = {100 * cpu:.1f} % of one core")
    split = ""
    if sim_up is not None and port_open is not None and heard is not None:
        split = (f" (runner boot to 'host link:' {sim_up:.2f} s, port open {port_open:.2f} s,"
                 f" first verified heartbeat {heard:.2f} s)")
    print(f"start-up to first live frame: {startup_s:.2f} s{split}")
    bars = [
        (f"Live updates >= {BAR_RATE_HZ:g} Hz", rate >= BAR_RATE_HZ),
        (f"worst gap <= {BAR_GAP_S:g} s", worst <= BAR_GAP_S),
        (f"app CPU <= {100 * BAR_CPU:.0f} % of one core", cpu <= BAR_CPU),
        (f"start-up to first live frame <= {BAR_STARTUP_S:g} s", startup_s <= BAR_STARTUP_S),
    ]
    for name, ok in bars:
        print(f"{'PASS' if ok else 'FAIL'}: {name}")
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0 if all(ok for _, ok in bars) else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="mission time to measure")
    args = ap.parse_args()
    return asyncio.run(run(args.seconds))


if __name__ == "__main__":
    raise SystemExit(main())
