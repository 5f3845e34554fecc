"""The run log survives a crash as a valid prefix, and a replay reproduces the estimates."""

from __future__ import annotations

import datetime
import errno
import itertools
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rover_tui.rover.replay import replay
from rover_tui.rover.runlog import LogError, RunLog, read_log
from rover_tui.sim.config import SimConfig
from tests.rover.helpers import MISSIONS, ROOT, run_mission


@pytest.fixture(scope="module")
def square_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("log") / "square.jsonl"
    _run, s = run_mission("square-1m", 3, log_path=path)
    assert s["status"] == "completed"
    return path


def test_the_log_holds_every_kind_of_record(square_log: Path) -> None:
    log = read_log(square_log)
    assert not log.torn_tail and log.records[0]["k"] == "hdr" and log.runs() == [
        range(len(log.records))]
    kinds = {r["k"] for r in log.records}
    assert {"hdr", "rng", "imu", "tick", "op", "plan", "ev", "truth", "end"} <= kinds
    rng = next(log.of_kind("rng"))
    assert len(rng["raw"]) == 20 and {"ok", "r", "s", "why", "pred", "inn", "v"} <= set(rng)
    ticks = list(log.of_kind("tick"))
    imu = list(log.of_kind("imu"))
    duration = ticks[-1]["t"] - ticks[0]["t"]
    # a 10 Hz control rate, plus the executor's 50 Hz ticks close to each stop and turn
    assert 10.0 < len(ticks) / duration < 20.0
    fine = sum(1 for a, b in itertools.pairwise(ticks) if b["t"] - a["t"] < 0.05)
    assert fine > 100
    assert len(imu) / duration == pytest.approx(100, rel=0.02)
    assert log.records[-1]["k"] == "end"
    utc = datetime.datetime.fromisoformat(log.records[0]["utc"])  # ties t to the date
    assert abs((datetime.datetime.now(datetime.UTC) - utc).total_seconds()) < 600


def test_replay_reproduces_the_logged_estimates_exactly(square_log: Path) -> None:
    rep = replay(square_log)
    assert rep.exact, rep.as_dict()
    assert rep.ticks > 800 and rep.ranges > 800 and rep.final_state == "COMPLETED"
    assert rep.replay_truth_rmse_m is not None and rep.replay_truth_rmse_m < 0.02
    assert rep.replay_truth_rmse_m == pytest.approx(rep.logged_truth_rmse_m, abs=1e-5)  # rounding


def test_a_lost_device_is_an_input_the_replay_feeds(tmp_path: Path) -> None:
    from rover_tui.link.transport import LinkState
    from rover_tui.sim.config import Fault, SimConfig

    path = tmp_path / "unplug.jsonl"
    sim = SimConfig(faults=(Fault("rcm", unplug_at_s=12.0),))
    run, s = run_mission("straight-3m", sim=sim, log_path=path)
    assert s["status"] == "fault"
    assert [(r["dev"], r["lost"]) for r in read_log(path).of_kind("dev")] == [("rcm", True)]
    rep = replay(path)
    assert rep.exact and rep.final_state == "FAULT", rep.as_dict()
    run.core.port_state("rcm", LinkState.OPEN, "", 13.0)  # back: its data counts again
    assert run.core.nav.devices_lost == {}


def test_the_samples_the_runner_did_not_use_are_in_the_log_and_not_replayed(
        tmp_path: Path) -> None:
    """While the MTi's filter settles its samples are not used, but the log holds them
    (``imu_unused``, with the status word); a replay knows the kind and skips it."""
    path = tmp_path / "settle.jsonl"
    run, s = run_mission("straight-3m", sim=SimConfig(imu_filter_settle_s=2.0), log_path=path)
    assert s["status"] == "completed", s
    log = read_log(path)
    unused = list(log.of_kind("imu_unused"))
    assert len(unused) == run.core.imu.stats.filter_invalid > 100
    assert {(r["why"], r["sw"] & 0x2) for r in unused} == {("filter", 0)}
    assert all(isinstance(r["yaw"], float) and isinstance(r["pc"], int) for r in unused)
    first_used = next(log.of_kind("imu"))["t"]
    assert max(r["t"] for r in unused) < first_used  # settling, then used
    rep = replay(path)
    assert rep.exact and rep.final_state == "COMPLETED", rep.as_dict()
    assert not any("unknown kind" in n for n in rep.notes), rep.notes


def test_replay_notices_a_changed_navigation_core(square_log: Path, tmp_path: Path) -> None:
    lines = square_log.read_text().splitlines()
    hdr = json.loads(lines[0])
    hdr["nav"]["filter_params"] = [["gate_probability", 0.99]]
    changed = tmp_path / "changed.jsonl"
    changed.write_text("\n".join([json.dumps(hdr), *lines[1:]]) + "\n")
    rep = replay(changed)
    assert not rep.exact and rep.estimate_mismatches > 0
    assert rep.first_mismatch_t_s is not None


@pytest.mark.parametrize("fraction", [0.13, 0.5, 0.91])
def test_a_log_cut_anywhere_is_a_valid_prefix_that_replays(square_log: Path, tmp_path: Path,
                                                           fraction: float) -> None:
    data = square_log.read_bytes()
    cut = tmp_path / "cut.jsonl"
    cut.write_bytes(data[: int(len(data) * fraction) + 7])  # mid-line, as a crash leaves it
    log = read_log(cut)
    assert log.torn_tail and log.records[0]["k"] == "hdr"
    rep = replay(cut)
    assert rep.exact and rep.torn_tail
    # Appending to a torn log (a restart) first drops the torn line.
    again = RunLog(cut)
    again.record("hdr", 0.0, v=1)
    again.close()
    assert not read_log(cut).torn_tail


def test_a_bad_line_in_the_middle_is_corruption(tmp_path: Path) -> None:
    p = tmp_path / "bad.jsonl"
    p.write_text('{"k":"hdr","t":0}\nnot json\n{"k":"end","t":1}\n')
    with pytest.raises(LogError, match="line 2"):
        read_log(p)
    with pytest.raises(LogError, match="no header"):
        p.write_text('{"k":"tick","t":0}\n')
        replay(p)


def test_killing_the_runner_mid_run_leaves_a_replayable_prefix(tmp_path: Path) -> None:
    # The runner logs into a FIFO; what has come through when it is SIGKILLed (plus what
    # the pipe still holds) is exactly what a file would hold after the crash: the lines
    # it flushed. No clock involved: the test blocks on the pipe.
    fifo = tmp_path / "killed.fifo"
    os.mkfifo(fifo)
    proc = subprocess.Popen(
        [sys.executable, "-m", "rover_tui.rover.cli", "--sim", "--mission",
         str(MISSIONS / "square-1m.yaml"), "--log", str(fifo)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    got = bytearray()
    try:
        with open(fifo, "rb", buffering=0) as pipe:
            while len(got) < 400_000:
                chunk = pipe.read(65536)
                assert chunk, proc.stderr.read() if proc.stderr else "runner exited"
                got += chunk
            os.kill(proc.pid, signal.SIGKILL)
            while chunk := pipe.read(65536):
                got += chunk
    finally:
        proc.wait(30)
    assert proc.returncode == -signal.SIGKILL
    log = tmp_path / "killed.jsonl"
    log.write_bytes(bytes(got))
    rep = replay(log)
    assert rep.exact and rep.ticks > 100
    records = read_log(log).records
    assert records[-1]["k"] != "end"  # it really died mid-run
    assert rep.notes == [(f"the run has no end record: the runner was killed or crashed (its "
                          f"last record is line {len(records)}, t = {records[-1]['t']:.3f} s)")]


def test_the_header_names_the_filter_engine_and_older_logs_replay_with_filterpy(
        square_log: Path, tmp_path: Path) -> None:
    """Logs written before ``filter.engine`` existed were made with filterpy's EKF: a header
    without the key replays with it (here: a filterpy run with the key removed)."""
    import dataclasses

    from rover_tui.rover.config import RoverConfig

    hdr = json.loads(square_log.read_text().splitlines()[0])
    assert hdr["nav"]["filter_engine"] == "float"
    rover = RoverConfig()
    rover = dataclasses.replace(rover, filter=dataclasses.replace(rover.filter,
                                                                  engine="filterpy"))
    path = tmp_path / "filterpy.jsonl"
    _run, s = run_mission("l-shape", 2, rover=rover, log_path=path)
    assert s["status"] == "completed"
    lines = path.read_text().splitlines()
    old = json.loads(lines[0])
    assert old["nav"].pop("filter_engine") == "filterpy"
    (tmp_path / "old.jsonl").write_text("\n".join([json.dumps(old), *lines[1:]]) + "\n")
    rep = replay(tmp_path / "old.jsonl")
    assert rep.exact, rep.as_dict()


def test_the_log_is_written_in_whole_lines_every_flush_interval(tmp_path: Path) -> None:
    p = tmp_path / "run.jsonl"
    log = RunLog(p, flush_interval_s=0.1)
    log.record("hdr", 0.0, v=1)
    log.flush_due(0.0)  # a rare record: at once
    assert read_log(p).records[-1]["k"] == "hdr"
    log.imu(0.01, 0.5, 1)
    log.tick(0.02, None, 0.0, 0.0, 0)
    log.flush_due(0.02)  # the interval has not passed: nothing written yet
    assert len(read_log(p).records) == 1
    log.flush_due(0.1)
    got = read_log(p)
    assert [r["k"] for r in got.records] == ["hdr", "imu", "tick"] and not got.torn_tail
    log.tick(0.12, (1.0, 2.0, 0.0, 0.0, math.nan, math.nan, 0.01, 0.01), 10.0, 10.0, 2)
    log.close()  # everything pending, and only whole lines
    last = read_log(p).records[-1]
    assert last["k"] == "tick" and last["e"] == [1.0, 2.0, 0.0, 0.0, None, None, 0.01, 0.01]
    assert p.read_bytes().endswith(b"\n")


class _FailingWrites:
    """``os.write`` that fails (ENOSPC) for one file after ``ok`` writes to it, optionally
    after writing ``partial`` bytes of the failing write (a disk filling mid-write)."""

    def __init__(self, path: Path, ok: int, partial: int = 0) -> None:
        self.path, self.ok, self.partial = str(path), ok, partial
        self.real = os.write
        self.calls = 0

    def __call__(self, fd: int, data: bytes | memoryview) -> int:
        if os.readlink(f"/proc/self/fd/{fd}") != self.path:
            return self.real(fd, data)
        self.calls += 1
        if self.calls <= self.ok:
            return self.real(fd, data)
        if self.partial:
            n, self.partial = self.real(fd, bytes(data[: self.partial])), 0
            return n
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("partial", [0, 25])
def test_a_failed_write_stops_the_log_and_keeps_what_was_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, partial: int) -> None:
    path = tmp_path / "full.jsonl"
    log = RunLog(path)
    monkeypatch.setattr(os, "write", _FailingWrites(path, ok=1, partial=partial))
    log.record("hdr", 0.0, v=1)
    log.flush()
    for k in range(3):
        log.imu(0.01 * k, 0.5, k)
    log.flush()  # fails (after 25 bytes: a torn line)
    assert log.failure is not None and "No space left on device" in log.failure
    assert str(path) in log.failure and "after 1 record," in log.failure
    log.imu(0.05, 0.5, 5)  # accepted by nobody: counted, never written
    log.record("end", 1.0)
    log.close()
    assert log.closed and log.dropped == 5
    got = read_log(path)
    assert [r["k"] for r in got.records] == ["hdr"] and got.torn_tail == bool(partial)


def test_the_run_goes_on_when_its_log_cannot_be_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The disk fills 2 s into a mission: the mission completes, the operator is told once,
    and the log is a prefix that replays exactly."""
    path = tmp_path / "full.jsonl"
    monkeypatch.setattr(os, "write", _FailingWrites(path, ok=20))
    run, s = run_mission("straight-3m", log_path=path)
    assert s["status"] == "completed", s
    assert run.client is not None
    failed = [e.log for e in run.client.events if e.log.code == "LOG.FAILED"]
    assert len(failed) == 1 and failed[0].level.name == "ERROR", failed
    assert "No space left on device" in failed[0].text and "the run goes on" in failed[0].text
    log = read_log(path)
    assert log.records[0]["k"] == "hdr" and log.records[-1]["k"] != "end"
    assert 1.0 < log.records[-1]["t"] - log.records[0]["t"] < 5.0
    rep = replay(path)
    assert rep.exact and rep.ticks > 10, rep.as_dict()
    assert any("no end record" in n for n in rep.notes), rep.notes


def test_a_log_that_cannot_take_its_header_stops_the_start(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "full.jsonl"
    monkeypatch.setattr(os, "write", _FailingWrites(path, ok=0))
    with pytest.raises(LogError, match="cannot write the run log: No space left on device"):
        run_mission("straight-3m", log_path=path)


def test_the_runner_says_so_in_a_line_when_its_log_is_full_at_start() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "rover_tui.rover.cli", "--sim", "--mission",
         str(MISSIONS / "straight-3m.yaml"), "--log", "/dev/full"],
        check=False, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip() == ("rover-runner: error: /dev/full: cannot write the run log: "
                                   "No space left on device"), proc.stderr
