"""Session logs: recording, listing, replaying into a fresh session, CSV export."""

from __future__ import annotations

import csv
import json
from datetime import UTC, datetime
from pathlib import Path

import pytest

from rover_tui.host.recorder import LOG_FORMAT, LogHeader, RecorderError, SessionRecorder, key_id
from rover_tui.host.replay import (
    CSV_COLUMNS,
    LogFormatError,
    LogPlayer,
    export_csv,
    list_logs,
    read_log,
)
from rover_tui.host.view import AlarmKind, EventSource
from rover_tui.link.transport import LinkState
from rover_tui.nav.mission import parse_mission
from rover_tui.nav.types import RunState
from tests.host.fake_rover import KEY, WRONG_KEY, FakeRover, Wire, session

MISSION = parse_mission("name: rec\nsteps:\n  - forward: 50\n  - turn: 90\n  - forward: 30\n")
STARTED = datetime(2026, 12, 14, 9, 30, 5, tzinfo=UTC)


def header(key: bytes = KEY) -> LogHeader:
    return LogHeader(STARTED.isoformat(), "socket://sim", 0, key_id(key), "tui-test")


def record(folder: Path) -> tuple[Path, Wire]:
    """A 6 s session: connect, upload, start, run; port lost and back at the end."""
    rec = SessionRecorder.create(folder, header(), start_s=0.0, started=STARTED)
    w = Wire(session(), FakeRover(), on_rx=rec.rx, on_tx=rec.tx)
    rec.port(LinkState.OPEN, "socket://sim", 0.0)
    w.host.transport_changed(LinkState.OPEN, "socket://sim", 0.0)
    w.run(1.0)
    w.host.upload(MISSION, w.now_s)
    w.run(0.5)
    w.host.start(w.now_s)
    w.flush()
    w.run(4.0)
    rec.port(LinkState.LOST, "end of stream", w.now_s)
    w.host.transport_changed(LinkState.LOST, "end of stream", w.now_s)
    w.run(0.5)
    rec.close()
    return rec.path, w


def test_recorder_writes_header_and_flushed_lines(tmp_path: Path) -> None:
    rec = SessionRecorder.create(tmp_path, header(), start_s=10.0, started=STARTED)
    rec.rx(b"\xa5\x4c", 10.5)
    rec.tx(b"\x01", 10.75)
    rec.rx(b"", 11.0)  # nothing read: nothing written
    lines = rec.path.read_text().splitlines()  # readable before close: flushed per line
    assert rec.path.name == "session-20261214-093005.jsonl"
    first = json.loads(lines[0])
    assert first["format"] == LOG_FORMAT and first["key_id"] == key_id(KEY)
    assert "key" not in first and KEY.hex() not in rec.path.read_text()
    assert [json.loads(x) for x in lines[1:]] == [{"t": 0.5, "rx": "a54c"},
                                                  {"t": 0.75, "tx": "01"}]
    second = SessionRecorder.create(tmp_path, header(), start_s=0.0, started=STARTED)
    assert second.path.name == "session-20261214-093005-2.jsonl"
    rec.close()
    second.close()
    rec.close()  # idempotent
    assert rec.closed


def test_recorder_reports_an_unwritable_folder(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(RecorderError, match="cannot create session log"):
        SessionRecorder(blocker / "x.jsonl", header(), start_s=0.0)


def test_replay_rebuilds_the_live_view_at_any_time(tmp_path: Path) -> None:
    path, live = record(tmp_path)
    log = read_log(path)
    assert not log.truncated_tail and log.duration_s == pytest.approx(live.now_s, abs=0.06)
    player = LogPlayer(log, KEY)
    assert player.key_matches
    player.seek(4.0)
    v = player.view()
    assert v.read_only and v.state is RunState.RUNNING and v.telemetry is not None
    assert v.link.ready and len(v.anchors) == 3 and v.anchors[2].nlos
    ops = [e.text for e in v.events if e.source is EventSource.OPERATOR]
    assert any(t.startswith("upload plan 0x") for t in ops)
    assert any(t.startswith("START plan 0x") for t in ops)
    x_at_4 = v.telemetry.x_m
    player.seek(log.duration_s)
    end = player.view()
    assert end.telemetry is not None
    assert end.telemetry.x_m == live.host.view(live.now_s).telemetry.x_m  # type: ignore[union-attr]
    assert end.alarm(AlarmKind.LINK_LOST) is not None and end.link.transport is LinkState.LOST
    player.seek(1.2)  # backwards: rebuilt from the start
    back = player.view()
    assert back.state in (RunState.IDLE, RunState.LOADED) and back.telemetry is not None
    assert player.position_s == pytest.approx(1.2)
    player.seek(4.0)
    assert player.view().telemetry.x_m == x_at_4  # type: ignore[union-attr]
    assert player.session.outgoing() == []


def test_play_pause_and_speed_follow_the_wall_clock(tmp_path: Path) -> None:
    path, _ = record(tmp_path)
    player = LogPlayer(read_log(path), KEY)
    player.play(100.0)
    player.update(101.0)
    assert player.position_s == pytest.approx(1.0)
    player.set_speed(4.0, 101.0)
    player.update(101.5)
    assert player.position_s == pytest.approx(3.0)
    player.pause(101.5)
    player.update(200.0)
    assert player.position_s == pytest.approx(3.0) and not player.playing
    player.faster(200.0)
    assert player.speed == 8.0
    player.slower(200.0)
    player.slower(200.0)
    assert player.speed == 2.0
    player.toggle(300.0)
    player.update(310.0)
    assert player.at_end and not player.playing
    player.play(400.0)  # from the end: starts over
    assert player.position_s == 0.0 and player.playing
    with pytest.raises(ValueError):
        player.set_speed(0.0, 400.0)


def test_replay_with_another_key_says_so_and_shows_no_rover(tmp_path: Path) -> None:
    path, _ = record(tmp_path)
    player = LogPlayer(read_log(path), WRONG_KEY)
    assert not player.key_matches
    player.seek(3.0)
    v = player.view()
    assert not v.link.ready and v.link.auth_failures > 0


def test_export_csv_has_one_row_per_telemetry_frame(tmp_path: Path) -> None:
    path, _ = record(tmp_path)
    out = tmp_path / "track.csv"
    n = export_csv(read_log(path), KEY, out)
    rows = list(csv.reader(out.open()))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == n + 1 and n > 40
    states = {r[5] for r in rows[1:]}
    assert {"IDLE", "LOADED", "RUNNING"} <= states
    last = rows[-1]
    assert float(last[2]) > 0.3 and last[8] != "" and last[10] == "40"
    with pytest.raises(LogFormatError, match="cannot write"):
        export_csv(read_log(path), KEY, tmp_path / "missing" / "x.csv")


def test_list_logs_newest_first_and_explains_bad_files(tmp_path: Path) -> None:
    path, _ = record(tmp_path)
    newer = tmp_path / "session-20261215-080000.jsonl"
    newer.write_text(path.read_text())
    (tmp_path / "junk.jsonl").write_text("not json\n")
    (tmp_path / "notes.txt").write_text("ignored")
    infos, problems = list_logs(tmp_path)
    assert [i.name for i in infos] == ["session-20261215-080000", path.stem]
    assert infos[0].duration_s == pytest.approx(read_log(path).duration_s)
    assert infos[0].url == "socket://sim" and infos[0].size_bytes > 1000
    assert len(problems) == 1 and problems[0].startswith("junk.jsonl")
    assert list_logs(tmp_path / "nowhere") == ([], [])


def test_a_cut_last_line_is_dropped_and_flagged(tmp_path: Path) -> None:
    path, _ = record(tmp_path)
    text = path.read_text()
    cut = tmp_path / "cut.jsonl"
    cut.write_text(text + '{"t": 99.0, "rx": "a5')
    log = read_log(cut)
    assert log.truncated_tail and log.records == read_log(path).records


@pytest.mark.parametrize(("body", "match"), [
    ("", "empty file"),
    ('{"format": "other"}\n', "not a rover_tui-session/1 log"),
    ("[1, 2\n", "line 1: not JSON"),
    (json.dumps(header().to_json()) + '\n{"t": 1, "rx": "zz"}\n', "line 2: bad value"),
    (json.dumps(header().to_json()) + '\n{"t": 1, "what": 1}\n', "expected one of"),
    (json.dumps(header().to_json()) + '\n{"rx": "00"}\n', "line 2: expected an object"),
    (json.dumps(header().to_json()) + "\nnope\n{}\n", "line 2: not JSON"),
    (json.dumps({"format": LOG_FORMAT}) + "\n", "header lacks"),
])
def test_damaged_logs_name_the_line(tmp_path: Path, body: str, match: str) -> None:
    p = tmp_path / "bad.jsonl"
    p.write_text(body)
    with pytest.raises(LogFormatError, match=match):
        read_log(p)
    with pytest.raises(LogFormatError, match="cannot read"):
        read_log(tmp_path / "absent.jsonl")


def test_control_commands(tmp_path: Path) -> None:
    path, _ = record(tmp_path)
    player = LogPlayer(read_log(path), KEY)
    player.control("toggle", 0.0, 10.0)
    assert player.playing
    player.control("seek", 3.0, 10.0)
    assert player.position_s == pytest.approx(3.0)
    player.control("speed", 1.0, 10.0)
    player.control("speed", -1.0, 10.0)
    player.control("speed", -1.0, 10.0)
    assert player.speed == 0.5
    with pytest.raises(ValueError, match="unknown replay command"):
        player.control("rewind", 0.0, 10.0)
