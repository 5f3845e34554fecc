"""A tiny app showing the Logs screen on a folder of deterministic session logs."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from rover_tui.host.recorder import LogHeader, SessionRecorder, key_id
from rover_tui.link.transport import LinkState
from rover_tui.nav.mission import load_mission
from rover_tui.screens.logs import LogsScreen
from tests.host.fake_rover import KEY, FakeRover, Wire, session
from tests.ui.snapshot_apps.operator_keys import OperatorKeysApp

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def record_session(folder: Path, started: datetime, seconds: float) -> Path:
    """A scripted session (connect, upload, start, run), recorded as the app records."""
    header = LogHeader(started.isoformat(timespec="seconds"), "socket://127.0.0.1:54321", 0,
                       key_id(KEY), "tui-0.1.0")
    rec = SessionRecorder.create(folder, header, start_s=0.0, started=started)
    w = Wire(session(url="socket://127.0.0.1:54321"), FakeRover(speed_m_s=0.1),
             on_rx=rec.rx, on_tx=rec.tx)
    rec.port(LinkState.OPEN, "socket://127.0.0.1:54321", 0.0)
    w.host.transport_changed(LinkState.OPEN, "socket://127.0.0.1:54321", 0.0)
    w.run(1.5)
    w.host.upload(load_mission(MISSIONS / "square-1m.yaml"), w.now_s)
    w.run(1.0)
    w.host.start(w.now_s)
    w.flush()
    w.run(seconds)
    rec.close()
    return rec.path


def make_logs(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [record_session(folder, datetime(2026, 12, 14, 9, 30, 5, tzinfo=UTC), 6.0),
            record_session(folder, datetime(2026, 12, 15, 14, 2, 40, tzinfo=UTC), 12.0)]


class LogsApp(OperatorKeysApp):
    def __init__(self, folder: Path) -> None:
        super().__init__()
        self._folder = folder

    def on_mount(self) -> None:
        self.push_screen(LogsScreen(self._folder))
