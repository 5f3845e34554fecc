"""``rover-runner``: the summary line, exit codes, one-line errors, serving a host link."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.link.hostlink_session import HostEndpoint, TelemetryReceived
from rover_tui.rover.cli import main
from rover_tui.rover.runlog import read_log
from tests.rover.helpers import MISSIONS, ROOT

SUMMARY_KEYS = {"status", "steps_done", "final_error_cm", "stop_errors_cm",
                "cross_track_rmse_cm", "heading_errors_deg", "sim_time_s", "wall_time_s",
                "cpu_time_s"}


def runner(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_tui.rover.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, check=False)


def test_a_mission_prints_the_summary_as_its_last_line(capsys: pytest.CaptureFixture[str],
                                                       tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    code = main(["--sim", "--mission", str(MISSIONS / "l-shape.yaml"), "--seed", "4",
                 "--log", str(log)])
    out = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(out[-1])
    assert code == 0 and summary["status"] == "completed"
    assert SUMMARY_KEYS <= set(summary) and "fault" not in summary
    assert summary["steps_done"] == 3 and len(summary["stop_errors_cm"]) == 2
    assert len(summary["heading_errors_deg"]) == 1
    assert summary["sim_time_s"] > 40 and summary["cpu_time_s"] > 0
    assert main(["--replay", str(log)]) == 0
    assert '"exact": true' in capsys.readouterr().out


def test_a_faulted_mission_exits_1_with_the_reason(tmp_path: Path) -> None:
    cfg = tmp_path / "unplug.yaml"
    cfg.write_text("faults: [{device: rcm, unplug_at_s: 3}]\n")
    p = runner("--sim", "--mission", str(MISSIONS / "straight-3m.yaml"), "--sim-config",
               str(cfg))
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    assert p.returncode == 1 and summary["status"] == "fault"
    assert "position" in summary["fault"] and SUMMARY_KEYS <= set(summary)


@pytest.mark.parametrize("args, expect", [
    (["--sim", "--mission", "missing.yaml"], "cannot read the mission file"),
    (["--config", "CONFIG", "--sim", "--mission", str(MISSIONS / "zigzag.yaml")],
     "line 2, field 'ranging.pii'"),
    (["--sim", "--mission", "BADMISSION"], "step 1"),
    (["--sim", "--sim-config", "SIMCFG", "--mission", str(MISSIONS / "zigzag.yaml")],
     "pii"),
    (["--replay", "missing.jsonl"], "cannot read the log"),
    ([], "give --config FILE"),
    (["--sim", "--speed", "max"], "--speed max needs --mission"),
    (["--sim", "--mission", str(MISSIONS / "zigzag.yaml"), "--site", "NOTUTF8"],
     "cannot read site file: 'utf-8' codec can't decode byte 0xff in position 8"),
    (["--sim", "--host", "no.such.host.invalid"], "cannot serve on no.such.host.invalid:0: "),
    (["--sim", "--log", "/proc/version"], "/proc/version: cannot write the run log: "),
    (["--sim", "--mission", str(MISSIONS / "zigzag.yaml"), "--log", "PLAIN/run.jsonl"],
     "PLAIN/run.jsonl: cannot write the run log: Not a directory (--log)"),  # a file there
    (["--sim", "--mission", str(MISSIONS / "zigzag.yaml"), "--log", "NODIR/run.jsonl"],
     "NODIR/run.jsonl: cannot write the run log: No such file or directory (--log)"),
])
def test_bad_input_is_one_clear_line_and_exit_2(tmp_path: Path, args: list[str],
                                                expect: str) -> None:
    (tmp_path / "c.yaml").write_text("rover_id: 3\nranging: {pii: 99}\n")
    (tmp_path / "m.yaml").write_text("name: m\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\n"
                                     "steps:\n  - forward: -5\n")
    (tmp_path / "s.yaml").write_text("pii: 99\n")
    (tmp_path / "site.yaml").write_bytes(b"name: x\n\xff\n")
    (tmp_path / "file").write_text("")
    subst = {"CONFIG": str(tmp_path / "c.yaml"), "BADMISSION": str(tmp_path / "m.yaml"),
             "SIMCFG": str(tmp_path / "s.yaml"), "NOTUTF8": str(tmp_path / "site.yaml"),
             "PLAIN/run.jsonl": str(tmp_path / "file/run.jsonl"),
             "NODIR/run.jsonl": str(tmp_path / "typo/run.jsonl")}  # no folder is made
    expect = expect.replace("PLAIN", str(tmp_path / "file")).replace("NODIR",
                                                                     str(tmp_path / "typo"))
    p = runner(*[subst.get(a, a) for a in args])
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and expect in p.stderr, p.stderr
    assert p.stderr.startswith("rover-runner: error: ")
    assert not (tmp_path / "typo").exists()


@contextlib.contextmanager
def served(*args: str) -> Iterator[subprocess.Popen[str]]:
    """``rover-runner --sim *args`` in the background, killed if the test left it running."""
    proc = subprocess.Popen([sys.executable, "-m", "rover_tui.rover.cli", "--sim", *args],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def _read_line(stream: object) -> str:
    line = stream.readline()  # type: ignore[attr-defined]
    assert line, "the runner exited"
    return str(line)


@pytest.mark.parametrize("serve", ["tcp", "pty"])
def test_serving_a_host_link_until_sigterm(serve: str) -> None:
    with served("--serve", serve) as proc:
        first = _read_line(proc.stdout)
        assert first.startswith("host link: ")
        url = first.split(": ", 1)[1].strip()
        key = load_key_file(ROOT / "configs/dev-link.key")
        host = HostEndpoint(key, counter_offset=1024)
        if serve == "tcp":
            assert url.startswith("socket://127.0.0.1:")
            conn = socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1])))
            recv, send = (lambda: conn.recv(4096)), conn.sendall
        else:
            fd = os.open(url, os.O_RDWR | os.O_NOCTTY)
            recv, send = (lambda: os.read(fd, 4096)), (lambda b: os.write(fd, b))
        events: list[object] = []
        t = 0.0
        while not any(isinstance(e, TelemetryReceived) for e in events):
            data = recv()  # blocks until the rover sends (heartbeat 1 Hz, telemetry 10 Hz)
            assert data
            t += 0.01
            events += host.receive(data, t)
            for frame in host.outgoing():
                send(frame)
        assert host.ready and host.last_heartbeat is not None
        assert host.last_heartbeat.software_version.startswith("runner")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0


def test_a_served_rover_greets_a_new_host_at_once_where_start_puts_it() -> None:
    """--start places the simulated rover (the TUI opens a mission and serves the rover at
    its start); a host that connects gets a heartbeat at once, not at the next one."""
    with served("--start=-150,200,90") as proc:
        url = _read_line(proc.stdout).split(": ", 1)[1].strip()
        host = HostEndpoint(load_key_file(ROOT / "configs/dev-link.key"), counter_offset=1024)
        time.sleep(0.6)  # the rover's own heartbeat timer is somewhere in its 1 s period
        conn = socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1])))
        conn.settimeout(10.0)
        t0 = time.monotonic()
        while not host.ready:
            host.receive(conn.recv(4096), time.monotonic())
        assert time.monotonic() - t0 < 0.3
        telemetry = None
        while telemetry is None:
            for e in host.receive(conn.recv(4096), time.monotonic()):
                if isinstance(e, TelemetryReceived) and e.telemetry.fix is not None:
                    telemetry = e.telemetry
        assert telemetry.fix is not None
        assert abs(telemetry.fix.x_mm + 1500) < 100 and abs(telemetry.fix.y_mm - 2000) < 100
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0


@pytest.mark.parametrize(("args", "expect"), [
    (["--sim", "--start", "1,2"], "X_CM,Y_CM,HEADING_DEG"),
    (["--sim", "--start", "1,2,nan"], "finite"),
    (["--sim", "--start=0,0,0", "--mission", str(MISSIONS / "zigzag.yaml")], "for serving"),
    (["--sim", "--start", "99999,0,0"], "--start: (99999.0, 0.0) cm is outside site"),
])
def test_bad_start_poses(args: list[str], expect: str) -> None:
    p = runner(*args)
    assert p.returncode == 2 and expect in p.stderr, p.stderr


@pytest.mark.parametrize(("args", "expect"), [
    (["--sim", "--port", "99999"], "argument --port: expected 0..65535"),
    (["--sim", "--port", "-1"], "argument --port: expected 0..65535"),
    (["--replay", "x.jsonl", "--sim", "--mission", str(MISSIONS / "zigzag.yaml")],
     "--replay LOG takes no other options; got --sim, --mission"),
    (["--replay", "x.jsonl", "--port", "0"],  # 0 is given, not the default
     "--replay LOG takes no other options; got --port"),
    (["--config", "c.yaml", "--log", "x.jsonl", "--seed", "1"], "--seed, --log: only with --sim"),
    (["--sim", "--mission", str(MISSIONS / "zigzag.yaml"), "--serve", "tcp"],
     "--serve: for serving, not with --mission"),
    (["--sim", "--serve", "pty", "--host", "0.0.0.0"], "--host: only with --serve tcp"),
])
def test_options_the_mode_would_ignore_are_argparse_errors(args: list[str],
                                                          expect: str) -> None:
    p = runner(*args)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"rover-runner: error: {expect}" in p.stderr, p.stderr


def test_a_port_in_use_is_named(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        p = runner("--sim", "--port", str(port))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.strip() == (f"rover-runner: error: cannot serve on 127.0.0.1:{port}: "
                                "Address already in use")


def hardware_config(tmp_path: Path, **changes: str) -> Path:
    """A rover config whose devices are paths that do not exist, motors off, log in tmp."""
    text = (f"site: {ROOT / 'sites/default.yaml'}\n"
            f"devices:\n  rcm: {{url: {tmp_path}/ttyO1}}\n  imu: {{url: {tmp_path}/ttyO4}}\n"
            f"  xbee: {{url: {tmp_path}/ttyO5}}\n"
            f"link: {{key_file: {ROOT / 'configs/dev-link.key'}}}\n"
            f"motors: {{driver: none}}\nlog: {{path: {tmp_path}/run.jsonl}}\n")
    for old, new in changes.items():
        text = text.replace(old, new)
    path = tmp_path / "rover.yaml"
    path.write_text(text)
    return path


def test_files_a_config_names_are_reported_with_its_line(tmp_path: Path) -> None:
    cfg = hardware_config(tmp_path, **{"sites/default.yaml": "sites/missing.yaml",
                                       "configs/dev-link.key": "configs/missing.key"})
    p = runner("--config", str(cfg))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.startswith(f"rover-runner: error: {ROOT / 'sites/missing.yaml'}: cannot "
                               "read site file: ")
    assert p.stderr.rstrip().endswith(f"(named by {cfg}, line 1, field 'site')"), p.stderr
    cfg = hardware_config(tmp_path, **{"configs/dev-link.key": "configs/missing.key"})
    p = runner("--config", str(cfg))
    assert p.returncode == 2
    assert p.stderr.rstrip().endswith(f"(named by {cfg}, line 6, field 'link.key_file')")


def hardware_run(cfg: Path, signum: signal.Signals, *, after_boot_s: float = 0.0,
                 env: dict[str, str] | None = None,
                 at_boot: Callable[[], None] | None = None) -> tuple[int, str]:
    """Start the hardware runner on ``cfg``; once it has printed its boot line (and
    ``at_boot`` ran, ``after_boot_s`` passed) send ``signum``: its exit status and stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "rover_tui.rover.cli", "--config", str(cfg)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert _read_line(proc.stdout).startswith("rover-runner: boot ")
        if at_boot is not None:
            at_boot()
        time.sleep(after_boot_s)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    return proc.returncode, err


def test_ports_that_cannot_be_opened_are_reported_once_each(tmp_path: Path) -> None:
    # the backoff retries 0.1, 0.2, 0.4, 0.8, 1, 1 s later: said once
    code, err = hardware_run(hardware_config(tmp_path), signal.SIGINT, after_boot_s=2.5)
    assert code == 0 and "Traceback" not in err, err
    lines = err.splitlines(keepends=True)
    assert lines[0].startswith("rover-runner: warning: the link key is the public "
                               "development key")
    assert lines[-1] == "rover-runner: stopping (SIGINT): motors off, log closed\n"
    lines = lines[1:-1]
    assert sorted(lines) == [
        f"rover-runner: {name} {tmp_path}/{tty}: cannot open (No such file or directory); "
        "retrying, backing off to every 1 s\n"
        for name, tty in (("imu", "ttyO4"), ("rcm", "ttyO1"), ("xbee", "ttyO5"))]
    log = read_log(tmp_path / "run.jsonl")
    events = [(r["code"], r["text"]) for r in log.of_kind("ev")]
    assert log.records[0]["utc"].endswith("+00:00")  # the hardware header has the date
    assert events.pop() == ("RUNNER.STOP", "runner stopping: stopped (SIGINT)")
    assert sorted(code for code, _ in events) == ["IMU.PORT", "RCM.PORT", "XBEE.PORT"]
    assert sorted(f"rover-runner: {text}\n" for _, text in events) == sorted(lines)
    assert [r["reason"] for r in log.of_kind("end")] == ["stopped (SIGINT)"]


def test_a_start_that_fails_at_the_motors_is_one_line_and_leaves_no_log(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "sysfs"
    empty.mkdir()
    cfg = hardware_config(tmp_path, **{"driver: none": f"driver: sysfs, sysfs_root: {empty}"})
    assert main(["--config", str(cfg)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("rover-runner: warning: the link key is the public")
    assert err[1].startswith("rover-runner: error: motor1: cannot write") and len(err) == 2
    assert not (tmp_path / "run.jsonl").exists()  # systemd restarts: no file per attempt


def test_a_reader_that_closes_stdout_early_is_no_error(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    assert main(["--sim", "--mission", str(MISSIONS / "straight-3m.yaml"), "--log",
                 str(log)]) == 0
    r, w = os.pipe()
    os.close(r)  # as `| head` that has read enough: every write is EPIPE
    with os.fdopen(w, "wb") as out:
        p = subprocess.run([sys.executable, "-m", "rover_tui.rover.cli", "--replay", str(log)],
                           cwd=ROOT, stdout=out, stderr=subprocess.PIPE, text=True,
                           timeout=60, check=False)
    assert (p.returncode, p.stderr) == (141, "")


def test_motors_off_from_the_config_and_its_mode_errors(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rover_tui.sim.sysfs import make_fake_sysfs

    root = make_fake_sysfs(tmp_path / "sysfs")
    enables = sorted(root.glob("sys/class/pwm/pwmchip*/pwm*/enable"))
    for path in enables:  # as a SIGKILLed runner leaves them
        path.write_text("1\n")
    cfg = hardware_config(tmp_path, **{"driver: none": f"driver: sysfs, sysfs_root: {root}"})
    assert main(["--config", str(cfg), "--motors-off"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 4 and all(ln.endswith("duty 0, disabled") for ln in out)
    assert [p.read_text() for p in enables] == ["0\n"] * 4
    with pytest.raises(SystemExit):
        main(["--motors-off"])
    assert "--motors-off needs --config FILE" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--config", str(cfg), "--motors-off", "--sim"])
    assert "takes no other options; got --sim" in capsys.readouterr().err


def test_a_key_every_user_can_read_is_warned_about(tmp_path: Path) -> None:
    key = tmp_path / "link.key"
    key.write_text("ab" * 32 + "\n")
    key.chmod(0o644)
    cfg = hardware_config(tmp_path, **{str(ROOT / "configs/dev-link.key"): str(key)})
    _code, err = hardware_run(cfg, signal.SIGTERM)
    assert err.splitlines()[0] == (f"rover-runner: warning: link key file {key} is readable "
                                   "by every user (mode 644); chmod 0640 it")
    assert "development key" not in err


def test_a_filter_whose_package_is_not_installed_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [m for m in sys.modules if m.split(".")[0] in ("filterpy", "scipy")
                 or m == "rover_tui.nav.kf_thesis"]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "filterpy", None)  # import filterpy: ModuleNotFoundError
    cfg = tmp_path / "thesis.yaml"
    cfg.write_text("filter: {kind: thesis}\n")
    assert main(["--sim", "--config", str(cfg), "--mission",
                 str(MISSIONS / "straight-3m.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rover-runner: error: the Python package 'filterpy' is not "
                          "installed") and err.count("\n") == 1


def test_check_reports_every_problem_without_starting(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = hardware_config(tmp_path, **{"sites/default.yaml": "sites/missing.yaml",
                                       "configs/dev-link.key": "configs/missing.key"})
    assert main(["--config", str(cfg), "--check"]) == 2  # both files, not the first only
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "missing.yaml" in err[0] and "missing.key" in err[1]
    # Devices not there, the log's folder not writable: exit 1, one line each.
    locked = tmp_path / "locked"
    locked.mkdir()
    cfg = hardware_config(tmp_path, **{f"{tmp_path}/run.jsonl": f"{locked}/sub/run.jsonl"})
    access = os.access  # the rover user's view: these tests may run as root, who may write

    def no_write_in_locked(path: object, mode: int) -> bool:
        return not (str(path) == str(locked) and mode & os.W_OK) and access(path, mode)  # type: ignore[arg-type]

    monkeypatch.setattr("rover_tui.rover.preflight.os.access", no_write_in_locked)
    code = main(["--config", str(cfg), "--check"])
    err = capsys.readouterr().err.splitlines()
    assert code == 1
    assert [ln.split(": ")[2] for ln in err if "not ready" in ln] == [
        f"rcm {tmp_path}/ttyO1", f"imu {tmp_path}/ttyO4", f"xbee {tmp_path}/ttyO5",
        f"log {locked}/sub/run.jsonl"]
    assert not (tmp_path / "run.jsonl").exists() and not (locked / "sub").exists()


def test_check_says_ready_when_devices_and_motors_are_there(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rover_tui.sim.sysfs import make_fake_sysfs

    root = make_fake_sysfs(tmp_path / "sysfs")
    cfg = hardware_config(tmp_path, **{
        "driver: none": f"driver: sysfs, sysfs_root: {root}",
        f"{tmp_path}/ttyO1": "/dev/null", f"{tmp_path}/ttyO4": "/dev/null",
        f"{tmp_path}/ttyO5": "socket://127.0.0.1:9"})
    assert main(["--config", str(cfg), "--check"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"rover-runner: ready: {cfg}: site ") and "motors sysfs" in out
    for p in root.glob("sys/class/pwm/pwmchip*/pwm*"):  # unexported: exportable is enough
        for f in p.iterdir():
            f.unlink()
        p.rmdir()
    assert main(["--config", str(cfg), "--check"]) == 0
    (root / "sys/class/pwm/pwmchip4").rename(root / "sys/class/pwm/pwmchip9")
    assert main(["--config", str(cfg), "--check"]) == 1
    err = capsys.readouterr().err
    assert "motor1 PWM: " in err and "pwmchip4 does not exist (check the PWM overlay" in err


def test_a_sim_start_far_from_the_missions_is_warned_about(
        capsys: pytest.CaptureFixture[str]) -> None:
    from rover_tui.nav.mission import parse_mission
    from rover_tui.nav.types import Pose2D
    from rover_tui.rover.cli import _warn_about_starts
    from rover_tui.rover.config import RoverConfig
    from rover_tui.sim.config import SimConfig

    m = parse_mission("name: m\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\n"
                      "steps:\n  - forward: 10\n")
    _warn_about_starts(SimConfig(start=Pose2D(0.5, 0.5, 0.0)), m, RoverConfig())
    assert capsys.readouterr().err == (
        "rover-runner: warning: the sim config's start (50, 50) cm is 71 cm from the mission's "
        "start (0, 0) cm: the rover will refuse START (limit 25 cm); leave the sim config's "
        "start out to start there\n")
    for near in (SimConfig(start=Pose2D(0.1, 0.0, 0.0)), SimConfig()):
        _warn_about_starts(near, m, RoverConfig())
    assert capsys.readouterr().err == ""


def test_check_wants_the_log_folder_to_exist_as_the_runner_does(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rover_tui.rover.preflight import log_problems

    assert log_problems(tmp_path / "typo" / "run.jsonl") == [
        f"log {tmp_path}/typo/run.jsonl: the folder {tmp_path}/typo does not exist"]
    assert log_problems(tmp_path / "run.jsonl") == []
    monkeypatch.setattr("rover_tui.rover.preflight.os.access", lambda p, m: False)
    assert "is not writable by this user" in log_problems(tmp_path / "run.jsonl")[0]
