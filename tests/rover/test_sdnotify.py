"""The runner tells systemd it is ready and that its control loop is alive (WatchdogSec)."""

from __future__ import annotations

import os
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rover_tui.rover.sdnotify import SdNotify
from tests.rover.test_cli import hardware_config, hardware_run


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    path = str(tmp_path / "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(5.0)
    yield sock, path
    sock.close()


def received(sock: socket.socket) -> list[str]:
    out: list[str] = []
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recv(4096).decode())
    except BlockingIOError:
        return out
    finally:
        sock.settimeout(5.0)


def test_keep_alives_come_every_quarter_of_the_timeout(
        listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    n = SdNotify({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "400000"})  # 0.4 s: every 0.1 s
    n.send("READY=1")
    for k in range(31):  # a 100 Hz loop for 0.3 s
        n.alive(10.0 + k * 0.01)
    assert received(sock) == ["READY=1"] + ["WATCHDOG=1"] * 4  # at 10.0, 10.1, 10.2, 10.3
    n.close()


def test_without_systemd_or_for_another_pid_it_sends_nothing(
        listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    off = SdNotify({})
    assert not off.enabled
    off.send("READY=1")
    off.alive(1.0)
    other = SdNotify({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "400000",
                      "WATCHDOG_PID": str(os.getpid() + 1)})  # the watchdog is not ours
    other.alive(1.0)
    assert received(sock) == [] and other.sent == 0
    gone = SdNotify({"NOTIFY_SOCKET": path + ".missing", "WATCHDOG_USEC": "400000"})
    gone.alive(1.0)  # a failed send is dropped, never raised into the control loop
    assert gone.sent == 0
    for n in (other, gone):
        n.close()


def test_the_hardware_runner_is_ready_then_kept_alive_by_its_ticks(
        tmp_path: Path, listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="400000")

    def at_boot() -> None:
        assert sock.recv(4096).decode().startswith("READY=1\nSTATUS=boot ")
        t0 = time.monotonic()
        alive = [sock.recv(4096).decode() for _ in range(5)]
        assert alive == ["WATCHDOG=1"] * 5 and time.monotonic() - t0 < 2.0

    code, _err = hardware_run(hardware_config(tmp_path), signal.SIGTERM, env=env,
                              at_boot=at_boot)
    assert code == 0 and "STOPPING=1" in received(sock)
