"""Helpers for pilot tests of the whole app against the simulated rover (no tests here):
settings in a temporary folder, waiting on a condition, and port wrappers that tamper
with uploads or cut the link (they wrap the real transport's ports, like pyserial spy://)."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import serial

from rover_tui.app import RoverApp
from rover_tui.config import DEV_KEY_FILE, Settings
from rover_tui.errors import TransportError
from rover_tui.host.operator import OperatorLink, build_operator_link
from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.link.transport import Port, open_port
from rover_tui.messages import LinkData, PortState
from rover_tui.nav.site import DEFAULT_SITE

REPO = Path(__file__).resolve().parents[3]
DEV_KEY = load_key_file(DEV_KEY_FILE)


def settings_in(tmp: Path, **changes: Any) -> Settings:
    """Settings whose folders are all under ``tmp`` (missions copied from the repo)."""
    missions = tmp / "missions"
    if not missions.exists():
        shutil.copytree(REPO / "missions", missions)
    base = Settings(missions_dir=missions, sites_dir=REPO / "sites", logs_dir=tmp / "logs",
                    state_dir=tmp / "state", mission_file=missions / "square-1m.yaml")
    return base.replace(**changes)


def make_app(tmp: Path, *, key: bytes = DEV_KEY,
             link_factory: Callable[[RoverApp], OperatorLink] | None = None,
             **changes: Any) -> RoverApp:
    return RoverApp(settings_in(tmp, **changes), key=key, site=DEFAULT_SITE,
                    link_factory=link_factory)


async def wait_until(pilot: Any, cond: Callable[[], bool], what: str,
                     timeout_s: float = 20.0) -> None:
    """Let the app run (``pilot.pause``) until ``cond()``; fail naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        await pilot.pause(0.05)


@dataclass
class PortControl:
    """Wraps the ports the transport opens: ``cut`` makes the link fail (reads raise,
    re-opens fail) until it is cleared; ``tamper`` rewrites each written frame."""

    cut: bool = False
    tamper: Callable[[bytes], bytes] | None = None
    opens: int = 0
    ports: list[Any] = field(default_factory=list)

    def opener(self, url: str, baudrate: int, *, timeout: float | None,
               write_timeout: float | None) -> Port:
        if self.cut:
            raise TransportError(f"cannot open {url!r}: cable unplugged (test)")
        port = _ControlledPort(open_port(url, baudrate, timeout=timeout,
                                         write_timeout=write_timeout), self)
        self.opens += 1
        self.ports.append(port)
        return port  # type: ignore[return-value]

    def link_factory(self, app: RoverApp) -> OperatorLink:
        return build_operator_link(
            app.settings, DEV_KEY, clock=time.monotonic,
            on_bytes=lambda d, t: app.post_message(LinkData(d, t)),
            on_state=lambda s, det, t: app.post_message(PortState(s, det, t)),
            started=datetime.now(UTC),
            sim_start=app.mission.start if app.mission is not None else None,
            opener=self.opener)


class _ControlledPort:
    def __init__(self, inner: Port, control: PortControl) -> None:
        self._inner = inner
        self._control = control

    @property
    def timeout(self) -> float | None:
        return self._inner.timeout

    @timeout.setter
    def timeout(self, value: float | None) -> None:
        self._inner.timeout = value

    @property
    def is_open(self) -> bool:
        return self._inner.is_open

    @property
    def in_waiting(self) -> int:
        return self._inner.in_waiting

    def fileno(self) -> int:
        return self._inner.fileno()

    def read(self, size: int = 1) -> bytes:
        if self._control.cut:
            raise serial.SerialException("device disconnected (test)")
        return self._inner.read(size)

    def write(self, data: bytes) -> int | None:
        if self._control.cut:
            raise serial.SerialException("device disconnected (test)")
        tamper = self._control.tamper
        return self._inner.write(tamper(data) if tamper is not None else data)

    def close(self) -> None:
        self._inner.close()
