"""Replay of logs a person (or a newer runner) changed: bad fields are one clear error naming
file, line, kind and field; a log of several runs replays each; unknown kinds are noted."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from rover_tui.link.rcm import RangeInfo
from rover_tui.nav.types import OperatorCommand
from rover_tui.rover.cli import main
from rover_tui.rover.navigator import Navigator, NavSettings
from rover_tui.rover.replay import replay
from rover_tui.rover.runlog import RAW_FIELDS, LogError, RunLog, read_log
from tests.rover.helpers import run_mission

Record = dict[str, Any]


@pytest.fixture(scope="module")
def straight_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("log") / "straight.jsonl"
    _run, s = run_mission("straight-3m", log_path=path)
    assert s["status"] == "completed"
    return path


@pytest.fixture(scope="module")
def two_runs_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two missions logged to one file, as ``--log`` appends."""
    path = tmp_path_factory.mktemp("log") / "two.jsonl"
    for name in ("straight-3m", "square-1m"):
        _run, s = run_mission(name, log_path=path)
        assert s["status"] == "completed"
    return path


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _write(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


def _edited(log: Path, out: Path, kind: str, edit: Callable[[Record], None],
            nth: int = 100) -> tuple[Path, int]:
    """``log`` with its ``nth`` record of ``kind`` edited; the file and the line edited."""
    lines = _lines(log)
    numbers = [i for i, line in enumerate(lines) if json.loads(line)["k"] == kind]
    i = numbers[min(nth, len(numbers) - 1)]
    rec = json.loads(lines[i])
    edit(rec)
    lines[i] = json.dumps(rec, separators=(",", ":"))
    return _write(out, lines), i + 1


def _set(name: str, value: Any) -> Callable[[Record], None]:
    def edit(rec: Record) -> None:
        rec[name] = value
    return edit


def _drop(name: str) -> Callable[[Record], None]:
    def edit(rec: Record) -> None:
        del rec[name]
    return edit


@pytest.mark.parametrize("kind, edit, expect", [
    ("rng", _set("t", "abc"), "field 't' must be a number, got \"abc\""),
    ("rng", _drop("t"), "field 't' is missing"),
    ("rng", _drop("raw"), "field 'raw' is missing"),
    ("rng", _set("raw", [1, 2]), "field 'raw' has 2 values, expected 20"),
    ("rng", _set("raw", [*range(5), "6", *range(14)]),
     "field 'raw': prm_mm must be an integer, got \"6\""),
    ("rng", _set("rt", None), "field 'rt' must be a number, got null"),
    ("imu", _set("yaw", "north"), "field 'yaw' must be a number or null, got \"north\""),
    ("imu", _drop("yaw"), "field 'yaw' is missing"),
    ("imu", _set("pc", 1.5), "field 'pc' must be an integer or null, got 1.5"),
    ("imu", _set("t", True), "field 't' must be a number, got true"),
    ("tick", _drop("d"), "field 'd' is missing"),
    ("tick", _set("s", "RUNNING"), "field 's' must be an integer, got \"RUNNING\""),
    ("tick", _set("e", [0.0, 1.0]), "field 'e' must be null or a list of 8 numbers"),
    ("op", _set("cmd", "JUMP"), "field 'cmd' must be one of START, PAUSE, RESUME, ABORT"),
    ("op", _set("plan", "x"), "field 'plan' must be an integer or null, got \"x\""),
    ("plan", _set("data", "zz"), "field 'data' must be hexadecimal bytes, got \"zz\""),
    ("plan", _drop("id"), "field 'id' is missing"),
    ("truth", _drop("x"), "field 'x' is missing"),
])
def test_a_bad_field_is_an_error_naming_file_line_kind_and_field(
        straight_log: Path, tmp_path: Path, kind: str, edit: Callable[[Record], None],
        expect: str) -> None:
    bad, line = _edited(straight_log, tmp_path / "bad.jsonl", kind, edit)
    with pytest.raises(LogError) as err:
        replay(bad)
    assert str(err.value).startswith(f"{bad}, line {line}: {kind} record: {expect}"), err.value


def test_the_runner_prints_it_as_one_line_and_exits_2(straight_log: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    bad, line = _edited(straight_log, tmp_path / "bad.jsonl", "rng", _set("t", "abc"))
    assert main(["--replay", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == (f"rover-runner: error: {bad}, line {line}: rng record: field 't' must be "
                   'a number, got "abc"\n')


def test_a_null_yaw_is_the_nan_the_runner_was_given(straight_log: Path,
                                                     tmp_path: Path) -> None:
    """The log writes a NaN yaw (an IMU's NaN float) as null: a replay feeds NaN again. The
    run is re-recorded from the straight run's inputs with one yaw NaN mid-mission."""
    records = read_log(straight_log).records
    path = tmp_path / "nan-yaw.jsonl"
    log = RunLog(path)
    log.record("hdr", 0.0, **{k: v for k, v in records[0].items() if k not in ("k", "t")})
    nav = Navigator(NavSettings.from_json(records[0]["nav"]), log=log)
    imu = [i for i, r in enumerate(records) if r["k"] == "imu"]
    nan_at = imu[len(imu) // 2]
    for i, r in enumerate(records):
        if r["k"] == "imu":
            nav.on_imu(r["t"], math.nan if i == nan_at else r["yaw"], r["pc"])
        elif r["k"] == "rng":
            nav.on_range(r["t"], r["rt"], RangeInfo(**dict(zip(RAW_FIELDS, r["raw"],
                                                                strict=True))))
        elif r["k"] == "plan":
            nav.on_plan(r["t"], r["id"], bytes.fromhex(r["data"]))
        elif r["k"] == "op":
            nav.on_command(r["t"], OperatorCommand[r["cmd"]], r["plan"], source=r["src"])
        elif r["k"] == "tick":
            nav.tick(r["t"])
    log.close()
    assert '"yaw":null' in path.read_text()
    rep = replay(path)
    assert rep.exact and rep.imu_samples == len(imu), rep.as_dict()


# -- several runs in one log ----------------------------------------------------------------
def test_a_log_of_two_runs_replays_each_exactly(two_runs_log: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    lines = _lines(two_runs_log)
    second = next(i for i, line in enumerate(lines) if i and '"k":"hdr"' in line) + 1
    rep = replay(two_runs_log)
    assert rep.exact, rep.as_dict()
    assert [(r.first_line, r.last_line) for r in rep.runs] == [(1, second - 1),
                                                                (second, len(lines))]
    assert [r.final_state for r in rep.runs] == ["COMPLETED", "COMPLETED"]
    assert rep.ticks == sum(r.ticks for r in rep.runs) and rep.runs[1].ticks > 800
    assert rep.notes == [
        f"run 1 of 2 (lines 1-{second - 1}): {rep.runs[0].ticks} ticks, reproduced exactly",
        f"run 2 of 2 (lines {second}-{len(lines)}): {rep.runs[1].ticks} ticks, reproduced exactly",
    ]
    for run in rep.runs:  # each against its own ground truth
        assert run.replay_truth_rmse_m is not None and run.replay_truth_rmse_m < 0.03
    assert main(["--replay", str(two_runs_log)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == "estimates, wheel commands and states: reproduced exactly"
    assert out[2:4] == rep.notes  # a line per run, printed
    assert len(json.loads(out[-1])["runs"]) == 2


def test_a_mismatch_in_one_run_is_reported_for_that_run(two_runs_log: Path,
                                                        tmp_path: Path) -> None:
    lines = _lines(two_runs_log)
    second = next(i for i, line in enumerate(lines) if i and '"k":"hdr"' in line)
    hdr = json.loads(lines[second])
    hdr["nav"]["filter_params"] = [["gate_probability", 0.99]]
    lines[second] = json.dumps(hdr)
    rep = replay(_write(tmp_path / "changed.jsonl", lines))
    assert not rep.exact and rep.runs[0].exact and not rep.runs[1].exact
    assert rep.first_mismatch_line is not None and rep.first_mismatch_line > second
    assert rep.notes[0].endswith("reproduced exactly")
    assert rep.notes[1].startswith(f"run 2 of 2 (lines {second + 1}-{len(lines)}): ")
    assert f"MISMATCH: {rep.runs[1].estimate_mismatches} estimates" in rep.notes[1]
    assert main(["--replay", str(tmp_path / "changed.jsonl")]) == 1


def _shift_e(rec: Record) -> None:
    rec["e"][0] += 0.01


@pytest.mark.parametrize("edit, estimates, commands", [
    (_shift_e, 1, 0),           # 1 cm off in x: the digest alone still matched
    (_set("l", 55.5), 0, 1),    # a wheel duty edited
])
def test_logged_fields_that_disagree_with_the_digest_are_a_mismatch(
        straight_log: Path, tmp_path: Path, edit: Callable[[Record], None], estimates: int,
        commands: int, capsys: pytest.CaptureFixture[str]) -> None:
    """The digest proves the core's exact output; the rounded ``e``, ``l``, ``r`` that people,
    the TUI's replay and its CSV export read must be that output too."""
    path, line = _edited(straight_log, tmp_path / "e.jsonl", "tick", edit, nth=200)
    rep = replay(path)
    assert not rep.exact and rep.first_mismatch_line == line, rep.as_dict()
    assert (rep.estimate_mismatches, rep.command_mismatches) == (estimates, commands)
    assert main(["--replay", str(path)]) == 1
    assert "MISMATCH" in capsys.readouterr().out


def test_a_log_with_no_tick_says_there_was_nothing_to_compare(
        straight_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "hdr.jsonl", _lines(straight_log)[:1])
    assert main(["--replay", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == "no control tick in the log: nothing to reproduce or contradict"


def test_a_second_run_of_another_log_version_is_an_error_naming_its_line(
        two_runs_log: Path, tmp_path: Path) -> None:
    lines = _lines(two_runs_log)
    second = next(i for i, line in enumerate(lines) if i and '"k":"hdr"' in line)
    lines[second] = lines[second].replace('"v":1,', '"v":2,', 1)
    with pytest.raises(LogError, match=rf", line {second + 1}: log version 2, this replay "
                                       "reads 1"):
        replay(_write(tmp_path / "v2.jsonl", lines))


def test_a_duplicated_header_is_a_run_with_nothing_to_replay(straight_log: Path,
                                                             tmp_path: Path) -> None:
    lines = _lines(straight_log)
    rep = replay(_write(tmp_path / "dup.jsonl", [lines[0], *lines]))
    assert rep.exact and len(rep.runs) == 2 and rep.runs[0].ticks == 0
    assert rep.notes[0] == "run 1 of 2 (line 1): a header with nothing to replay"
    assert rep.runs[1].ticks == rep.ticks > 400
    # ... and a log that is only headers
    assert replay(_write(tmp_path / "hdrs.jsonl", [lines[0], lines[0]])).exact


def test_read_log_splits_runs_at_headers(tmp_path: Path) -> None:
    p = _write(tmp_path / "runs.jsonl", ['{"k":"hdr","t":0}', '{"k":"tick","t":1}',
                                         '{"k":"hdr","t":0}', '{"k":"hdr","t":0}'])
    assert read_log(p).runs() == [range(2), range(2, 3), range(3, 4)]
    assert read_log(_write(tmp_path / "none.jsonl", ['{"k":"tick","t":1}'])).runs() == [
        range(1)]
    with pytest.raises(LogError, match=r"line 2 is not a log record \(not an object with a "
                                       '"k" string'):
        read_log(_write(tmp_path / "k.jsonl", ['{"k":"hdr","t":0}', '{"k":5,"t":1}']))


# -- kinds this replay does not know ----------------------------------------------------------
def test_a_record_of_an_unknown_kind_is_skipped_and_noted(straight_log: Path,
                                                          tmp_path: Path) -> None:
    lines = _lines(straight_log)
    lines[2999] = '{"k":"zzz","t":1}'  # replaces an input: the result changes, and says why
    rep = replay(_write(tmp_path / "zzz.jsonl", lines))
    assert rep.notes == ["skipped 1 record of unknown kind 'zzz' (line 3000)"]
    # A newer runner's informational kind, added: skipped, noted, the replay still exact.
    lines = _lines(straight_log)
    for at in (10, 20, 30, 40, 50, 60):
        lines.insert(at, '{"k":"wifi","t":1.5,"rssi":-60}')
    rep = replay(_write(tmp_path / "wifi.jsonl", lines))
    assert rep.exact
    assert rep.notes == ["skipped 6 records of unknown kind 'wifi' (lines 11, 21, 31, 41, 51, ...)"]


def test_known_kinds_that_carry_no_input_are_not_noted(straight_log: Path,
                                                       tmp_path: Path) -> None:
    lines = _lines(straight_log)
    lines.insert(5, '{"k":"auth","t":0.1,"reason":"tag","seq":3,"type":16}')
    lines.insert(6, '{"k":"param","t":0.1,"name":"safety.link_lost_pause","value":1.0}')
    rep = replay(_write(tmp_path / "auth.jsonl", lines))
    assert rep.exact and rep.notes == []


@pytest.mark.parametrize("lost, expect", [
    ("yes", "field 'lost' must be true or false, got \"yes\""),
    (True, None)])
def test_a_device_record_is_an_input_with_checked_fields(
        straight_log: Path, tmp_path: Path, lost: Any, expect: str | None) -> None:
    lines = _lines(straight_log)
    i = next(k for k, line in enumerate(lines) if json.loads(line)["k"] == "tick") + 200
    t = json.loads(lines[i])["t"]
    dev = {"k": "dev", "t": t, "dev": "rcm", "lost": lost, "why": "no position: gone"}
    bad = _write(tmp_path / "dev.jsonl", [*lines[:i], json.dumps(dev), *lines[i:]])
    if expect is not None:
        with pytest.raises(LogError, match=f"line {i + 1}: dev record: {expect}"):
            replay(bad)
        return
    rep = replay(bad)  # the nav core now faults where the log's run did not: a mismatch
    edited = _lines(bad)
    next_tick = next(k for k in range(i + 1, len(edited)) if json.loads(edited[k])["k"] == "tick")
    assert not rep.exact and rep.final_state == "FAULT"
    assert rep.first_mismatch_line == next_tick + 1  # at the first tick after it


@pytest.mark.parametrize("edit, expect", [
    (lambda hdr: hdr.pop("nav"), "field 'nav' is missing"),
    (lambda hdr: hdr["nav"].__setitem__("site", "lab"), "a field has the wrong type"),
    (lambda hdr: hdr["nav"].__setitem__("filter_kind", "zzz"),
     "filter_kind 'zzz' is not one of ekf, thesis"),
    (lambda hdr: hdr["nav"].__setitem__("filter_engine", "gpu"),
     "filter_engine 'gpu' is not one of"),
])
def test_an_unusable_header_says_which_field(straight_log: Path, tmp_path: Path,
                                             edit: Callable[[Record], object],
                                             expect: str) -> None:
    lines = _lines(straight_log)
    hdr = json.loads(lines[0])
    edit(hdr)
    lines[0] = json.dumps(hdr)
    with pytest.raises(LogError, match=rf"line 1: the header's nav settings are unusable: "
                                       rf"{expect}"):
        replay(_write(tmp_path / "hdr.jsonl", lines))
