"""The runner's work per second of a mission, counted instead of timed (valgrind).

    .venv/bin/python bench/runner_work.py [--cache] [--seconds 20] [CASE ...]

``bench/missions.py`` Part 2 times the runner on this VM, and that figure moves by 15-50 %
with the hour and the host (docs/runner-cpu.md): two configs or two commits compare only
in alternating rounds, and never across days or machines. This runs the same runner
(hardware mode, the simulated devices on pseudo-terminals, a straight mission, PII 5, IMU
100 Hz, the log on) under valgrind's callgrind, which counts the instructions the runner
executes: the same work gives nearly the same count on any x86-64 machine at any hour.
The counters are zeroed when the mission starts and dumped when it ends
(``callgrind_control``), so start-up is not in them.

``--cache`` also simulates the caches of the BeagleBone's Cortex-A8 (32 KB 4-way L1
instruction and data caches, a 256 KB 8-way L2, 64-byte lines) and counts their misses:
what the runner's memory footprint would cost on the rover, where a miss to DRAM costs
100-200 cycles of its 1 GHz core. The counts are of x86-64 code, not ARM's: they compare
configs and changes, they are not the rover's cycle count.

Cases are ``bench/runner_ablations.py``'s config cases (base, telemetry_5, control_5,
control_7_5, lean). Valgrind executes ~170 M instructions a second here (``--cache``: ~90 M;
a one-off timing, ~50x and ~90x slower than natively), so a 2 M-instruction cruising tick
takes ~12 ms (~22 ms) of its 100 ms period and the loop keeps real time (9.9-10.3 ticks/s
in the counted 20 s missions, 10.4-10.5 in bench/missions.py's timed 30 s ones); the 20 ms
ticks near a stop may run late under the cache model. The timed CPU is meaningless there
and not printed. Needs ``valgrind`` on the PATH (Debian's package ``valgrind``); without
it the script says so and exits 0, so ``make bench`` runs anywhere.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
STARTUP_SLACK_S = 300.0  # start-up under valgrind: 61 s to the log's header with --cache
CORTEX_A8 = ("--cache-sim=yes", "--I1=32768,4,64", "--D1=32768,4,64", "--LL=262144,8,64")


def read_callgrind(path: Path) -> dict[str, int]:
    """The totals of a callgrind (or cachegrind) output file: {event: count}; ``Ir`` is
    instructions, and with the cache simulation ``I1mr`` / ``D1mr`` / ``D1mw`` count L1
    misses and ``ILmr`` / ``DLmr`` / ``DLmw`` last-level ones."""
    events: list[str] = []
    totals: list[int] = []
    for line in path.read_text().splitlines():
        if line.startswith("events:"):
            events = line.split()[1:]
        elif line.startswith(("summary:", "totals:")) and not totals:
            totals = [int(v) for v in line.split()[1:]]
    if not events or len(totals) > len(events) or not totals:
        raise ValueError(f"{path}: no totals (events {events}, totals {totals})")
    totals += [0] * (len(events) - len(totals))  # trailing zero counts may be left out
    return dict(zip(events, totals, strict=True))


class Counting:
    """``split_process_cost``'s ``on_window``: zero the runner's counters when the mission
    starts, dump them when it ends, and read that dump."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.pid: int | None = None

    def __call__(self, edge: str, pid: int) -> None:
        self.pid = pid
        flag = "--zero" if edge == "start" else "--dump=mission"
        subprocess.run(["callgrind_control", flag, str(pid)], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def counts(self) -> dict[str, int]:
        first = self.out_dir / f"cg.{self.pid}.1"  # callgrind numbers its dumps from 1
        if self.pid is None or not first.exists():
            raise RuntimeError("callgrind wrote no dump of the mission")
        return read_callgrind(first)


def run_case(missions: Any, case_config: tuple[str, str], seconds: float, cache: bool,
             out_dir: Path) -> dict[str, float]:
    """Part 2's runner under callgrind for one mission of ``seconds``: per second of the
    mission, each event's count and the control ticks."""
    tool = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out_dir}/cg.%p",
            *(CORTEX_A8 if cache else ())]
    # The bench starts the runner as [python, *prefix, --config, FILE]: this prefix makes
    # that process exec valgrind on the same interpreter (the same pid, which the bench
    # waits for and stops). sys.executable as it is, not resolved: a venv's python is a
    # link to the base interpreter, which finds the venv from the path it was started by.
    wrapper = out_dir / "under_valgrind.py"
    wrapper.write_text(
        "import os, sys\n"
        f"tool = {tool!r}\n"
        "argv = [*tool, sys.executable, '-m', 'rover_tui.rover.cli', *sys.argv[1:]]\n"
        "os.execvp(argv[0], argv)\n")
    counting = Counting(out_dir)
    extra, link = case_config
    res = missions.split_process_cost(seconds, runner_prefix=(str(wrapper),),
                                      extra_config=extra, link_extra=link,
                                      on_window=counting, slack_s=STARTUP_SLACK_S)
    if not res["completed"]:
        raise RuntimeError("the mission did not complete under valgrind")
    span = res["wall_s"]
    rates = {k: v / span for k, v in counting.counts().items()}
    rates["ticks"] = res["ticks_s"]
    return rates


def describe(rates: dict[str, float]) -> str:
    text = (f"{rates['Ir'] / 1e6:6.2f} M instructions/s, {rates['ticks']:5.1f} ticks/s, "
            f"{rates['Ir'] / max(rates['ticks'], 1e-9) / 1e6:5.2f} M per tick")
    if "I1mr" in rates:
        l1 = rates["I1mr"] + rates["D1mr"] + rates["D1mw"]
        l2 = rates["ILmr"] + rates["DLmr"] + rates["DLmw"]
        text += f"; Cortex-A8 L1 misses {l1 / 1e3:5.0f} k/s, L2 {l2 / 1e3:5.1f} k/s"
    return text


def main() -> int:
    sys.path.insert(0, str(ROOT / "bench"))
    import runner_ablations

    import missions

    configs = {"base": ("", ""), **runner_ablations.case_configs(missions)}
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", nargs="*", metavar="CASE",
                    help=f"of {', '.join(configs)} (default: base lean)")
    ap.add_argument("--cache", action="store_true",
                    help="simulate a Cortex-A8's L1 and L2 caches (slower)")
    ap.add_argument("--seconds", type=float, default=20.0, help="the mission's length")
    args = ap.parse_args()
    unknown = [c for c in args.cases if c not in configs]
    if unknown:
        ap.error(f"unknown case {unknown[0]!r}; expected one of {', '.join(configs)}")
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        print("runner_work: skipped: valgrind is not installed (Debian: apt install valgrind)")
        return 0
    os.chdir(ROOT)
    print(missions.machine())
    print(f"the runner under valgrind{' with a Cortex-A8 cache' if args.cache else ''}, "
          f"a ~{args.seconds:.0f} s straight mission, per second of it:")
    cases = list(args.cases) or ["base", "lean"]
    got: dict[str, dict[str, float]] = {}
    for case in cases:
        with tempfile.TemporaryDirectory(prefix="rover-work-") as tmp:
            got[case] = run_case(missions, configs[case], args.seconds, args.cache,
                                 Path(tmp))
        print(f"  {case:12s} {describe(got[case])}", flush=True)
    first = cases[0]
    if len(got) > 1:
        print(f"\nagainst {first} (instructions per second of mission):")
        for case, rates in got.items():
            if case != first:
                print(f"  {case:12s} {rates['Ir'] / got[first]['Ir']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
