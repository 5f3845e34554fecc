"""rover-decode: JSON lines on stdout, the stats summary last on stderr, clean error exits."""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
from dataclasses import dataclass
from enum import Enum, IntEnum, IntFlag
from pathlib import Path
from typing import NamedTuple

import pytest

from rover_tui.link import decode_cli
from rover_tui.link.decode_cli import main, to_json
from rover_tui.link.framing import BadFrame
from rover_tui.link.xbee import (
    AtResponse,
    AtStatus,
    ModemStatus,
    ModemStatusCode,
    Rx16Packet,
    RxOptions,
    TxStatus,
    TxStatusCode,
    XbeeFrame,
    encode,
)

SCRIPT = Path(sys.executable).with_name("rover-decode")

XBEE_FRAMES: list[XbeeFrame] = [
    Rx16Packet(0x0001, -40, b"\x7e\x11\x41", RxOptions.ADDRESS_BROADCAST),
    TxStatus(1, TxStatusCode.NO_ACK),
    AtResponse(1, "ID", AtStatus.OK, b"\x33\x32"),
    ModemStatus(ModemStatusCode(0x42)),
]
XBEE_JSON = [
    {
        "type": "Rx16Packet",
        "src_addr16": 1,
        "rssi_dbm": -40,
        "data": "7e1141",
        "options": ["ADDRESS_BROADCAST"],
    },
    {"type": "TxStatus", "frame_id": 1, "status": "NO_ACK"},
    {"type": "AtResponse", "frame_id": 1, "command": "ID", "status": "OK", "value": "3332"},
    {"type": "ModemStatus", "status": "UNKNOWN_0x42"},
]
BAD = b"\x7e\x00\x03\x89\x01\x00\x00"  # checksum should be 75


def xbee_capture(escaped: bool = False) -> bytes:
    f = [encode(x, escaped) for x in XBEE_FRAMES]
    return b"\x00\x01" + f[0] + f[1] + BAD + f[2] + f[3] + b"\x7e\x00"  # ends mid-frame


@dataclass
class Run:
    status: int
    out: list[dict[str, object]]
    err_lines: list[str]

    @property
    def summary(self) -> dict[str, object]:
        result: dict[str, object] = json.loads(self.err_lines[-1])
        return result


def run(argv: list[str], stdin: bytes = b"") -> Run:
    out, err = io.StringIO(), io.StringIO()
    status = main(argv, stdin=io.BytesIO(stdin), stdout=out, stderr=err)
    return Run(
        status,
        [json.loads(line) for line in out.getvalue().splitlines()],
        err.getvalue().splitlines(),
    )


@pytest.fixture
def capture(tmp_path: Path) -> Path:
    path = tmp_path / "xbee.bin"
    path.write_bytes(xbee_capture())
    return path


# -- serialisation -----------------------------------------------------------------------


class Colour(IntEnum):
    RED = 1


class Mode(Enum):
    FAST = "fast"


class Bits(IntFlag):
    A = 0x01
    B = 0x04
    AB = 0x05  # an alias must not be listed on top of A and B


class Entry(NamedTuple):
    xdi: int
    rate_hz: int


@dataclass(frozen=True)
class Inner:
    raw: bytes
    colour: Colour


@dataclass(frozen=True)
class Outer:
    inner: Inner
    vec: tuple[float, float]
    entries: tuple[Entry, ...]
    flags: Bits
    mode: Mode
    maybe: int | None
    ok: bool
    nan: float


def test_to_json_rules() -> None:
    value = Outer(
        Inner(b"\x7e\x00", Colour.RED),
        (1.5, -2.0),
        (Entry(0x2030, 100),),
        Bits(0x85),
        Mode.FAST,
        None,
        True,
        math.nan,
    )
    assert to_json(value) == {
        "type": "Outer",
        "inner": {"type": "Inner", "raw": "7e00", "colour": "RED"},
        "vec": [1.5, -2.0],
        "entries": [{"type": "Entry", "xdi": 0x2030, "rate_hz": 100}],
        "flags": ["A", "B", "0x80"],
        "mode": "FAST",
        "maybe": None,
        "ok": True,
        "nan": None,
    }
    assert to_json(Bits(0)) == []
    assert to_json(math.inf) is None
    assert to_json({"k": (1, 2)}) == {"k": [1, 2]}
    assert to_json(bytearray(b"\x01")) == "01"
    assert to_json(BadFrame("truncated", 3, b"\x7e", "x")) == {
        "type": "BadFrame",
        "reason": "truncated",
        "offset": 3,
        "raw": "7e",
        "detail": "x",
    }


def test_to_json_numpy_values() -> None:
    np = pytest.importorskip("numpy")
    assert to_json(np.array([1.0, 2.5])) == [1.0, 2.5]
    assert to_json(np.float64(0.25)) == 0.25


# -- xbee through main(argv) -------------------------------------------------------------


def test_xbee_file_frames_bad_frames_and_summary(capture: Path) -> None:
    r = run(["--protocol", "xbee", str(capture)])
    assert r.status == 0
    frames = [o for o in r.out if o["type"] != "BadFrame"]
    assert frames == XBEE_JSON
    bad = [o for o in r.out if o["type"] == "BadFrame"]
    assert [(b["reason"], b["raw"]) for b in bad] == [
        ("bad_checksum", BAD.hex()),
        ("truncated", "7e00"),
    ]
    # Stream order: the bad frame sits between the 2nd and 3rd good ones.
    assert [o["type"] for o in r.out] == [
        "Rx16Packet",
        "TxStatus",
        "BadFrame",
        "AtResponse",
        "ModemStatus",
        "BadFrame",
    ]
    assert r.summary == {
        "frames": 4,
        "rejected": {"bad_checksum": 1, "truncated": 1},
        "bytes_skipped": 2 + len(BAD) + 2,
    }
    assert len(r.err_lines) == 1


@pytest.mark.parametrize("flag", [["--escaped"], ["--api-mode", "2"]])
def test_xbee_api_mode_2(tmp_path: Path, flag: list[str]) -> None:
    path = tmp_path / "ap2.bin"
    path.write_bytes(xbee_capture(escaped=True))
    r = run(["-p", "xbee", *flag, str(path)])
    assert [o for o in r.out if o["type"] != "BadFrame"] == XBEE_JSON
    assert r.summary["frames"] == 4
    # The same bytes read as AP=1 do not decode the escaped frame.
    plain = run(["-p", "xbee", "--api-mode", "1", str(path)])
    assert [o for o in plain.out if o["type"] != "BadFrame"] != XBEE_JSON


def test_bad_frames_can_go_to_stderr_or_nowhere(capture: Path) -> None:
    r = run(["-p", "xbee", "--bad-frames", "stderr", str(capture)])
    assert r.out == XBEE_JSON
    assert [json.loads(line)["type"] for line in r.err_lines[:-1]] == ["BadFrame", "BadFrame"]
    assert r.summary["rejected"] == {"bad_checksum": 1, "truncated": 1}
    quiet = run(["-p", "xbee", "--bad-frames", "none", str(capture)])
    assert quiet.out == XBEE_JSON and len(quiet.err_lines) == 1


def test_reading_one_byte_at_a_time_gives_the_same_output(capture: Path) -> None:
    assert run(["-p", "xbee", "--chunk-size", "1", str(capture)]) == run(
        ["-p", "xbee", str(capture)]
    )


def test_stdin(capture: Path) -> None:
    r = run(["-p", "xbee", "-"], stdin=capture.read_bytes())
    assert r.status == 0 and [o for o in r.out if o["type"] != "BadFrame"] == XBEE_JSON


def test_large_file_in_chunks(tmp_path: Path) -> None:
    frame = encode(Rx16Packet(2, -50, bytes(range(60))))
    path = tmp_path / "big.bin"
    path.write_bytes(frame * 20_000)  # 1.4 MB, many reads
    r = run(["-p", "xbee", "--bad-frames", "none", str(path)])
    assert len(r.out) == 20_000
    assert r.summary == {"frames": 20_000, "rejected": {}, "bytes_skipped": 0}


def test_empty_input() -> None:
    r = run(["-p", "xbee", "-"])
    assert r.status == 0 and r.out == []
    assert r.summary == {"frames": 0, "rejected": {}, "bytes_skipped": 0}


# -- errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "status", "message"),
    [
        (
            ["-p", "xbee", "/nonexistent/capture.bin"],
            1,
            "rover-decode: cannot read '/nonexistent/capture.bin': No such file or directory",
        ),
        (["-p", "bogus", "x.bin"], 2, "invalid choice: 'bogus'"),
        (["x.bin"], 2, "the following arguments are required: --protocol"),
        (["-p", "rcm", "--escaped", "x.bin"], 2, "apply to --protocol xbee only"),
        (["-p", "xbee", "--chunk-size", "0", "x.bin"], 2, "--chunk-size must be >= 1"),
        (["-p", "xbee", "--escaped", "--api-mode", "1", "x.bin"], 2, "not allowed with"),
    ],
)
def test_error_exits_are_one_line(argv: list[str], status: int, message: str) -> None:
    r = run(argv)
    assert r.status == status
    assert r.out == []
    assert len(r.err_lines) == 1 and message in r.err_lines[0]
    assert r.err_lines[0].startswith("rover-decode: ")


def test_a_directory_is_an_unreadable_file(tmp_path: Path) -> None:
    r = run(["-p", "xbee", str(tmp_path)])
    assert r.status == 1 and "cannot read" in r.err_lines[0] and len(r.err_lines) == 1


def test_missing_decoder_module_is_a_clean_error_and_does_not_block_xbee(
    monkeypatch: pytest.MonkeyPatch, capture: Path
) -> None:
    monkeypatch.setitem(sys.modules, "rover_tui.link.rcm", None)  # import now fails
    r = run(["-p", "rcm", str(capture)])
    assert r.status == 1
    assert r.err_lines == [r.err_lines[0]] and "protocol 'rcm' is not available" in r.err_lines[0]
    assert run(["-p", "xbee", str(capture)]).status == 0


def test_decoders_are_imported_lazily(capture: Path) -> None:
    code = (
        "import sys\n"
        "from rover_tui.link import decode_cli\n"
        f"decode_cli.main(['-p', 'xbee', '--bad-frames', 'none', {str(capture)!r}])\n"
        "print([m for m in ('rover_tui.link.rcm', 'rover_tui.link.xbus',"
        " 'rover_tui.link.hostlink') if m in sys.modules])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert done.stdout.splitlines()[-1] == "[]"


# -- the installed script ----------------------------------------------------------------


def test_installed_script(capture: Path) -> None:
    assert SCRIPT.exists(), "run .venv/bin/pip install -e . to create the console script"
    done = subprocess.run(
        [str(SCRIPT), "--protocol", "xbee", str(capture)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    assert [o for o in lines if o["type"] != "BadFrame"] == XBEE_JSON
    assert json.loads(done.stderr.splitlines()[-1])["frames"] == 4
    failed = subprocess.run(
        [str(SCRIPT), "-p", "xbee", str(capture) + ".missing"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert failed.returncode == 1
    assert "Traceback" not in failed.stderr and len(failed.stderr.splitlines()) == 1


def test_installed_script_reads_a_pipe(capture: Path) -> None:
    done = subprocess.run(
        [str(SCRIPT), "-p", "xbee", "--bad-frames", "none", "-"],
        input=capture.read_bytes(),
        capture_output=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0
    assert [json.loads(line) for line in done.stdout.splitlines()] == XBEE_JSON


# -- the other protocols -----------------------------------------------------------------


def test_rcm_range_info(tmp_path: Path) -> None:
    rcm = pytest.importorskip("rover_tui.link.rcm")
    msg = rcm.RangeInfo(
        msg_id=7,
        responder_id=101,
        range_status=0,
        antenna_mode=0,
        stopwatch_ms=3,
        prm_mm=2345,
        cre_mm=2400,
        fre_mm=2350,
        prm_err_mm=23,
        cre_err_mm=200,
        fre_err_mm=20,
        frv_mm_s=-12,
        frv_err_mm_s=5,
        measurement_type=1,
        req_led_flags=0,
        resp_led_flags=0,
        noise=100,
        vpeak=5000,
        coarse_tof_bins=-3,
        timestamp_ms=123456,
    )
    path = tmp_path / "rcm.bin"
    path.write_bytes(b"\x00" + rcm.encode(msg) + rcm.encode(msg)[:-1])
    r = run(["-p", "rcm", str(path)])
    assert r.status == 0
    assert r.out[0]["type"] == "RangeInfo"
    assert (r.out[0]["prm_mm"], r.out[0]["frv_mm_s"], r.out[0]["coarse_tof_bins"]) == (
        2345,
        -12,
        -3,
    )
    assert r.out[-1]["type"] == "BadFrame" and r.out[-1]["reason"] == "truncated"
    assert r.summary["frames"] == 1 and r.summary["rejected"] == {"truncated": 1}


def test_xbus_mtdata2(tmp_path: Path) -> None:
    xbus = pytest.importorskip("rover_tui.link.xbus")
    msgs = [
        xbus.MtData2(packet_counter=n, euler_deg=(0.5, -1.5, 90.0), free_acc_m_s2=(0.25, -0.5, 0.0))
        for n in (1, 2)
    ]
    path = tmp_path / "xbus.bin"
    path.write_bytes(b"".join(xbus.encode(m) for m in msgs))
    r = run(["-p", "xbus", str(path)])
    assert [o["packet_counter"] for o in r.out] == [1, 2]
    first = r.out[0]
    assert first["type"] == "MtData2"
    assert first["euler_deg"] == [0.5, -1.5, 90.0]
    assert first["free_acc_m_s2"] == [0.25, -0.5, 0.0]
    assert first["quaternion"] is None
    assert first["frame"] == "ENU"
    assert r.summary == {"frames": 2, "rejected": {}, "bytes_skipped": 0}


def test_link_frames(tmp_path: Path) -> None:
    hostlink = pytest.importorskip("rover_tui.link.hostlink")
    from rover_tui.nav.types import RunState

    msg = hostlink.HostHeartbeat(host_id=3, state=RunState.RUNNING, plan_id=0x1234, uptime_ms=5000)
    path = tmp_path / "link.bin"
    raw = hostlink.encode(msg, seq=41)
    path.write_bytes(b"\xff" + raw + raw[:5])
    r = run(["-p", "link", str(path)])
    assert r.status == 0
    frame = r.out[0]
    assert frame["type"] == "LinkFrame" and frame["seq"] == 41 and frame["offset"] == 1
    inner = frame["msg"]
    assert isinstance(inner, dict)
    assert (inner["type"], inner["state"], inner["plan_id"]) == ("HostHeartbeat", "RUNNING", 0x1234)
    assert frame["raw"] == raw.hex()
    assert r.out[1]["type"] == "BadFrame" and r.out[1]["reason"] == "truncated"
    assert r.summary["frames"] == 1


def test_every_protocol_has_an_importable_decoder() -> None:
    for name in decode_cli.PROTOCOLS:
        decoder = decode_cli.make_decoder(name)
        assert list(decoder.feed(b"")) == [] and list(decoder.flush()) == []
        assert decoder.stats.as_dict() == {"frames": 0, "rejected": {}, "bytes_skipped": 0}
