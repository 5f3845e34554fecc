"""What the runner's CPU would be without some of its work: ablations of Part 2's runner.

    .venv/bin/python bench/runner_ablations.py [--rounds 3] [--seconds 15] [CASE ...]

Part 2 of ``bench/missions.py`` (the runner in hardware mode against the pty bridge, a
straight mission, PII 5, IMU 100 Hz), with the runner changed in its own process by this
script (it re-runs itself as the runner with ``--as-runner CASE``) or through its config
alone, to bound what a redesign could save. Most of these drop a requirement, so their
figures say which requirement the CPU budget is spent on, not what to ship; the last two
are configs the runner accepts (docs/runner-cpu.md, "What would meet it").

    base        the runner as shipped
    imu_last    of each IMU read (~10 samples), only the newest goes through the navigator
                (yaw filter, EKF buffer, log); all are still decoded: the most batching the
                samples could save
    ranges_half a range request at every other tick only (5 ranges/s instead of 10)
    telemetry_5 ``link.telemetry_hz: 5`` (a config key, not a change of code)
    light_ticks while cruising, every other tick only reads the IMU and feeds the motors
                (no filter, executor, telemetry or log): the most a 10 Hz inner heading
                loop under a 5 Hz navigation loop could save
    control_5   ``control_hz: 5`` with the motor watchdog at 0.6 s and telemetry at 5 Hz
                (the issue asks 0.2 s, which needs >= 7.5 Hz: ``WATCHDOG_MIN_TICKS``): half
                the wake-ups
    control_7_5 ``control_hz: 7.5`` and telemetry at 7.5 Hz: the slowest loop the 0.2 s
                watchdog allows (drops nothing)
    lean        ``bench/missions.py --lean``'s set: control and telemetry at 5 Hz, a 0.4 s
                watchdog, fine ticks from 0.6 s before a stop (drops the 0.2 s watchdog)

Rounds alternate the cases (the VM's speed drifts by ~10 % within minutes): compare the
medians, and each case's ratio to ``base`` in the same rounds.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CASES = ("base", "imu_last", "ranges_half", "telemetry_5", "light_ticks", "control_5",
         "control_7_5", "lean")


def case_configs(missions: Any) -> dict[str, tuple[str, str]]:
    """(extra rover config YAML, extra ``link:`` keys) of the cases made by config alone;
    ``missions``: bench/missions.py (imported by the measuring process only, never by a
    runner, whose imports are part of what is measured)."""
    return {"telemetry_5": ("", ", telemetry_hz: 5"),
            "control_5": ("control_hz: 5\nsafety: {watchdog_s: 0.6}\n", ", telemetry_hz: 5"),
            "control_7_5": ("control_hz: 7.5\n", ", telemetry_hz: 7.5"),
            "lean": (missions.LEAN_CONFIG, f", telemetry_hz: {missions.LEAN_TELEMETRY_HZ}")}


def _imu_last() -> None:
    from rover_tui.rover import core

    original = core.RoverCore.receive

    def receive(self: Any, port: str, data: bytes, t_s: float) -> None:
        if port != "imu":
            original(self, port, data, t_s)
            return
        self.now_s = max(self.now_s, t_s)
        samples = self.imu.feed(data, t_s)
        if samples:
            t, yaw, pc, _ = samples[-1]
            self.nav.on_imu(t, yaw, pc)
        out = self.imu.take_output()
        if out:
            self._writes["imu"].append(out)
        if self.rcm.events or self.imu.events or self.nav.events or self.nav.notes:
            self._flush_events(t_s)
        if self._host_dirty:
            self._collect(t_s)

    core.RoverCore.receive = receive  # type: ignore[method-assign]


def _on_odd_calls(cls: type, name: str, instead: Callable[..., bool]) -> None:
    """``cls.name`` patched: at its 1st, 3rd, 5th... call ``instead(self, *args)`` runs
    first, and the method only when that returns False."""
    original = getattr(cls, name)
    calls = [0]

    def patched(self: Any, *args: Any) -> Any:
        calls[0] += 1
        if calls[0] % 2 and instead(self, *args):
            return None
        return original(self, *args)

    setattr(cls, name, patched)


def _ranges_half() -> None:
    from rover_tui.rover import rcm_session

    _on_odd_calls(rcm_session.RcmSession, "tick", lambda self, now_s: True)  # no request


def _light_tick(loop: Any, now: float) -> bool:
    """While cruising: read the IMU and feed the motors, nothing else (True: done)."""
    if loop.core.next_tick_s() != math.inf:
        return False
    loop._read("imu")
    now = loop.clock()
    loop._apply_wheels(now)
    if loop.motors.check_watchdog(now) and not loop._tripped:
        loop._tripped = True
        loop.core.motor_watchdog_tripped(now)
    return True


def _light_ticks() -> None:
    from rover_tui.rover import realtime

    _on_odd_calls(realtime.RealtimeLoop, "_tick", _light_tick)


PATCHES = {"imu_last": _imu_last, "ranges_half": _ranges_half, "light_ticks": _light_ticks}


def as_runner(case: str, argv: list[str]) -> int:
    """This process as ``rover-runner`` with ``case``'s change."""
    sys.path.insert(0, str(ROOT))
    patch = PATCHES.get(case)
    if patch is not None:
        patch()
    from rover_tui.rover.cli import main

    sys.argv = ["rover-runner", *argv]
    return main()


def measure(cases: list[str], rounds: int, seconds: float) -> int:
    sys.path.insert(0, str(ROOT / "bench"))
    import missions

    print(missions.machine())
    configs = case_configs(missions)
    got: dict[str, list[float]] = {c: [] for c in cases}
    for r in range(rounds):
        for case in cases:
            extra, link = configs.get(case, ("", ""))
            res = missions.split_process_cost(
                seconds, runner_prefix=(__file__, "--as-runner", case), extra_config=extra,
                link_extra=link)
            if not res["completed"]:
                raise RuntimeError(f"{case}: the mission did not complete")
            got[case].append(res["cpu_pct"])
            print(f"  round {r + 1} {case:12s} {res['cpu_pct']:.3f} % "
                  f"({res['ticks_s']:.1f} logged ticks/s, {res['ranges_s']:.1f} ranges/s)",
                  flush=True)
    base = got.get("base")
    print(f"\nrunner CPU, % of one core, medians of {rounds} alternating ~{seconds:.0f} s runs:")
    for case, values in got.items():
        med = statistics.median(values)
        ratio = ""
        if base and case != "base":
            ratio = f"  ({statistics.median(v / b for v, b in zip(values, base)) - 1:+.0%}" \
                    " vs base, paired)"
        print(f"  {case:12s} {med:5.2f}{ratio}")
    return 0


def main() -> int:
    if len(sys.argv) > 2 and sys.argv[1] == "--as-runner":
        return as_runner(sys.argv[2], sys.argv[3:])
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", nargs="*", metavar="CASE", help=f"of {', '.join(CASES)} "
                    "(default: all)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=15.0)
    args = ap.parse_args()
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        ap.error(f"unknown case {unknown[0]!r}; expected one of {', '.join(CASES)}")
    cases = list(args.cases) or list(CASES)
    if "base" not in cases:
        cases.insert(0, "base")
    os.chdir(ROOT)
    return measure(cases, args.rounds, args.seconds)


if __name__ == "__main__":
    sys.exit(main())
