"""The measuring helpers of bench/missions.py: what the runner-CPU bar is computed from."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import missions


def _burn(seconds: float, then: threading.Event | None = None,
          done: threading.Event | None = None) -> None:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass
    if done is not None and then is not None:
        done.set()
        then.wait()  # alive while measured, like the runner's watchdog thread


def test_process_cpu_counts_every_live_thread() -> None:
    pid = os.getpid()
    before = missions.proc_cpu_s(pid)
    release, burnt = threading.Event(), threading.Event()
    worker = threading.Thread(target=_burn, args=(0.15, release, burnt))
    worker.start()
    burnt.wait()  # mostly the worker burns: a main-thread-only count would miss it
    _burn(0.05)
    spent = missions.proc_cpu_s(pid) - before
    release.set()
    worker.join()
    assert 0.19 <= spent <= 0.5


@pytest.mark.skipif(not os.access(f"/proc/{os.getpid()}/clear_refs", os.W_OK),
                    reason="clear_refs needs root")
def test_page_probe_counts_the_pages_a_process_touches() -> None:
    buf = bytearray(4096 * 3000)
    probe = missions.PageProbe(os.getpid())
    t = 2.0
    while len(probe.counts) < 3 and not probe.error:
        probe.step(t)  # clears the referenced bits
        for i in range(0, len(buf), 4096):
            buf[i] = 1  # touch 3000 pages
        t += probe.WINDOW_S
        probe.step(t)  # counts them
        t += 0.01
    assert not probe.error
    # At least most of the 3000: a kernel running DAMON (the AMD host's, 2026-12-25) clears
    # the accessed bits of the pages it samples too, so up to a few per cent go uncounted
    # (medians 2938-3523 in 30 tries there, 2903 in a failed run); not every page (~14k).
    assert 2700 <= probe.median() <= 8000
