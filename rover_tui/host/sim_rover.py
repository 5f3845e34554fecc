"""The simulated rover as a subprocess: ``rover-runner --sim``, the same code as the rover.

``SimRover.start()`` launches the runner in serve mode (it simulates the devices and
serves the host link on a local TCP port) and returns at once; ``poll_url()`` reads the
runner's ``host link: socket://127.0.0.1:PORT`` line without blocking, so the TUI comes up
while the runner boots and connects as soon as the line appears. The runner's output goes
to a file (``output_path``), not a pipe, so a chatty runner can never block on a full
pipe and no thread is needed to drain it. ``stop()`` sends SIGTERM, waits, then kills.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Self

from rover_tui.errors import RoverError
from rover_tui.nav.types import Pose2D

__all__ = ["URL_LINE", "SimRover", "SimRoverError", "runner_command", "start_pose_args"]

URL_LINE = re.compile(r"^host link: (\S+)\s*$", re.MULTILINE)
_TAIL_CHARS = 600


class SimRoverError(RoverError):
    """The simulated rover could not be started, or stopped before serving the link."""


def runner_command() -> list[str]:
    """How to run ``rover-runner``: the console script next to this Python (a venv's
    ``bin``), else on PATH, else the module."""
    beside = Path(sys.executable).with_name("rover-runner")
    if beside.exists():
        return [str(beside)]
    found = shutil.which("rover-runner")
    if found:
        return [found]
    return [sys.executable, "-m", "rover_tui.rover.cli"]


def start_pose_args(start: Pose2D, folder: Path) -> list[str]:
    """``--sim-config FILE`` placing the simulated rover at ``start`` (a mission's start
    pose), so the opened mission can be started at once (the rover refuses to START far
    from a plan's start). The file is written to ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "sim-start.yaml"
    path.write_text(
        "# Written by rover-tui: the simulated rover starts where the opened mission does.\n"
        f"start: {{x_cm: {start.x_m * 100:.1f}, y_cm: {start.y_m * 100:.1f}, "
        f"heading_deg: {math.degrees(start.heading_rad):.3f}}}\n", encoding="utf-8")
    return ["--sim-config", str(path)]


class SimRover:
    """``rover-runner --sim [args]`` in serve mode; see the module docstring."""

    def __init__(
        self,
        args: Sequence[str] = (),
        *,
        command: Sequence[str] | None = None,
        output_path: Path | None = None,
        cwd: Path | None = None,
    ) -> None:
        """``args`` follow ``--sim`` (e.g. ``["--speed", "4"]``); ``command`` replaces
        ``rover-runner`` (tests run a stand-in); ``output_path`` keeps the runner's output
        (a temporary file by default)."""
        self._argv = [*(command if command is not None else runner_command()), "--sim", *args]
        self._cwd = cwd
        self._output_path = output_path
        self._own_output = output_path is None
        self._proc: subprocess.Popen[bytes] | None = None
        self._url: str | None = None

    @property
    def argv(self) -> list[str]:
        return list(self._argv)

    @property
    def url(self) -> str | None:
        return self._url

    @property
    def output_path(self) -> Path | None:
        return self._output_path

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> None:
        """Launch the runner (returns at once); ``SimRoverError`` if it cannot start."""
        if self._proc is not None:
            raise SimRoverError("the simulated rover was already started")
        if self._output_path is None:
            fd, name = tempfile.mkstemp(prefix="rover-sim-", suffix=".log")
            os.close(fd)
            self._output_path = Path(name)
        try:
            with self._output_path.open("wb") as out:
                self._proc = subprocess.Popen(
                    self._argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                    cwd=self._cwd, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                )
        except OSError as exc:
            raise SimRoverError(f"cannot start {' '.join(self._argv)}: {exc}") from exc

    def output(self) -> str:
        """What the runner printed so far."""
        if self._output_path is None:
            return ""
        try:
            return self._output_path.read_text(encoding="utf-8", errors="replace")
        except FileNotFoundError:
            return ""

    def poll_url(self) -> str | None:
        """The ``host link:`` URL once printed, else None; ``SimRoverError`` (with the end
        of the runner's output) if it exited first."""
        if self._url is not None:
            return self._url
        if self._proc is None:
            raise SimRoverError("the simulated rover was not started")
        text = self.output()
        m = URL_LINE.search(text)
        if m:
            self._url = m.group(1)
            return self._url
        code = self._proc.poll()
        if code is not None:
            tail = text[-_TAIL_CHARS:].strip() or "(no output)"
            raise SimRoverError(f"the simulated rover exited with status {code} before "
                                f"serving the link: {tail}")
        return None

    def wait_url(self, timeout_s: float = 20.0, poll_s: float = 0.05) -> str:
        """Block until the URL is printed (scripts and benchmarks; the TUI polls)."""
        deadline = time.monotonic() + timeout_s
        while True:
            url = self.poll_url()
            if url is not None:
                return url
            if time.monotonic() >= deadline:
                raise SimRoverError(f"no 'host link:' line from the simulated rover within "
                                    f"{timeout_s:g} s: {self.output()[-_TAIL_CHARS:].strip()}")
            time.sleep(poll_s)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM, wait ``timeout_s``, then SIGKILL; returns the exit status."""
        proc = self._proc
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout_s)
        if self._own_output and self._output_path is not None:
            self._output_path.unlink(missing_ok=True)
        return proc.returncode

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
