"""bench/runner_work.py: reading callgrind's totals, and counting a window of a live process."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import runner_work

CALLGRIND = """# callgrind format
version: 1
creator: callgrind-3.19.0
pid: 4495
cmd:  python -c
part: 1

desc: I1 cache: 32768 B, 64 B, 4-way associative
positions: line
events: Ir Dr Dw I1mr D1mr D1mw ILmr DLmr DLmw
summary: 3004546 900000 400000 2100 5300 700 300 1200

fl=(1) ???
fn=(1) main
0 3004546 900000 400000 2100 5300 700 300 1200

totals: 3004546 900000 400000 2100 5300 700 300 1200
"""


def test_reads_the_summary_by_event_name(tmp_path: Path) -> None:
    f = tmp_path / "cg.4495.1"
    f.write_text(CALLGRIND)
    got = runner_work.read_callgrind(f)
    assert got["Ir"] == 3004546 and got["D1mr"] == 5300 and got["DLmr"] == 1200
    assert got["DLmw"] == 0  # a trailing zero count left out of the line
    rates = {k: v / 2.0 for k, v in got.items()}
    rates["ticks"] = 10.0
    assert "1.50 M instructions/s" in runner_work.describe(rates)
    assert "L1 misses     4 k/s" in runner_work.describe(rates)  # (2100+5300+700)/2


def test_a_file_without_totals_is_an_error_naming_it(tmp_path: Path) -> None:
    f = tmp_path / "cg.1"
    f.write_text("version: 1\nevents: Ir\n")
    with pytest.raises(ValueError, match=r"cg\.1: no totals"):
        runner_work.read_callgrind(f)


@pytest.mark.skipif(shutil.which("callgrind_control") is None, reason="needs valgrind")
def test_counts_only_the_window_between_zero_and_dump(tmp_path: Path) -> None:
    """A process under callgrind doing the same work at every 50 ms tick, as the runner
    does: a 3 s window counts twice a 1.5 s one. Without the zero the first window would
    hold the interpreter's start-up too (several times a second's ticks)."""
    code = ("import select, time\nend = time.monotonic() + 12\n"
            "while time.monotonic() < end:\n"
            "    select.select([], [], [], 0.05)\n    sorted(range(3000), key=str)\n")
    proc = subprocess.Popen(["valgrind", "--tool=callgrind",
                             f"--callgrind-out-file={tmp_path}/cg.%p", sys.executable,
                             "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    counting = runner_work.Counting(tmp_path)
    try:
        time.sleep(3.0)  # valgrind's start-up and the interpreter's
        windows = []
        for seconds in (1.5, 3.0):
            counting("start", proc.pid)
            t0 = time.monotonic()
            time.sleep(seconds)
            counting("end", proc.pid)
            windows.append(time.monotonic() - t0)
    finally:
        proc.wait(60)
    first, second = (runner_work.read_callgrind(tmp_path / f"cg.{proc.pid}.{n}")["Ir"]
                     for n in (1, 2))
    assert counting.counts()["Ir"] == first  # the first dump of the process
    assert 0.75 < (second / windows[1]) / (first / windows[0]) < 1.33
