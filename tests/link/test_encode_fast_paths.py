"""The encoders' fast paths, which the simulator's speed rests on, against the checked paths.

``rcm.encode`` / ``rcm.encode_payload`` and ``xbus.encode`` of an MTData2 first try a
precompiled path (one ``struct.pack`` per message or layout) and fall back to the checked
walk, which names the first bad field. Whatever the input, valid or not, the result must be
the walk's: the same bytes, or a LinkProtocolError with the same message. Hypothesis feeds
both good values and the usual mistakes (out of range, bool, float, numpy scalars, None,
wrong lengths, foreign layouts).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_tui.errors import LinkProtocolError
from rover_tui.link import rcm, xbus
from rover_tui.link.rcm.codec import _encode_payload_checked
from rover_tui.link.xbus.mtdata2 import _encode_mtdata2, _encode_mtdata2_checked


def _outcome(f: Any, *args: Any) -> tuple[str, Any]:
    try:
        return ("bytes", f(*args))
    except LinkProtocolError as exc:
        return ("error", str(exc))


# --- RCM -----------------------------------------------------------------------------------

_INT_LIKE = st.one_of(
    st.integers(0, 255),
    st.integers(0, 0xFFFF_FFFF),
    st.integers(-(2**33), 2**33),
    st.booleans(),
    st.sampled_from(list(rcm.ConfirmStatus) + list(rcm.AntennaMode) + list(rcm.LedFlags)),
    st.floats(allow_nan=False, width=32),
    st.integers(0, 300).map(np.int64),
    st.none(),
)
_RCM_CLASSES = [
    rcm.RangeInfo, rcm.RangeConfirm, rcm.ChannelizedRangeConfirm, rcm.SetConfigConfirm,
    rcm.SendDataConfirm, rcm.SetResponseDataConfirm, rcm.InvalidMessageConfirm, rcm.ReadyInfo,
    rcm.GetConfigRequest, rcm.GetStatusInfoRequest, rcm.RangeRequest,
    rcm.ChannelizedRangeRequest, rcm.SendDataRequest, rcm.SetResponseDataRequest, rcm.DataInfo,
]  # fmt: skip


@st.composite
def rcm_messages(draw: st.DrawFn) -> Any:
    cls = draw(st.sampled_from(_RCM_CLASSES))
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name == "data":
            values[f.name] = draw(st.one_of(st.binary(max_size=8), st.just(bytes(1001)),
                                            st.just(bytearray(b"ab")), st.just("text")))
        elif f.name == "antenna_mode" and draw(st.booleans()):
            values[f.name] = draw(st.sampled_from([0, 1, 2, 3, 0xFF, 4, 0x80]))
        elif f.name == "code_channel" and draw(st.booleans()):
            values[f.name] = draw(st.integers(0, 12))
        else:
            values[f.name] = draw(_INT_LIKE)
    return cls(**values)


@settings(max_examples=400)
@given(rcm_messages())
def test_rcm_fast_path_matches_the_checked_path(msg: Any) -> None:
    expected = _outcome(_encode_payload_checked, msg)
    assert _outcome(rcm.encode_payload, msg) == expected
    got = _outcome(rcm.encode, msg)
    if expected[0] == "bytes":
        payload = expected[1]
        crc = rcm.crc16(payload)
        frame = b"\xa5\xa5" + len(payload).to_bytes(2, "big") + payload + crc.to_bytes(2, "big")
        assert got == ("bytes", frame)
    else:
        assert got == expected


# --- Xbus MTData2 ----------------------------------------------------------------------------

_XDIS = [0x1020, 0x1060, 0x2030, 0x2034, 0x2038, 0x2033, 0x2010, 0x2014, 0x4030, 0x4020, 0x4010,
         0x8020, 0x8030, 0xC020, 0xE010, 0xE020, 0x0810, 0x2031, 0x7010, 0x1010, 0x2020]
_FLOAT = st.one_of(st.floats(-1e3, 1e3), st.just(1e39), st.integers(-5, 5), st.booleans(),
                   st.floats(-10, 10).map(np.float64), st.just("x"), st.none())


def _vector(n: int) -> st.SearchStrategy[Any]:
    return st.one_of(
        st.tuples(*[_FLOAT] * n),
        st.lists(_FLOAT, min_size=n - 1, max_size=n + 1),
        st.lists(st.floats(-1, 1), min_size=n, max_size=n).map(np.array),
        _FLOAT,
    )


_FIELDS: dict[str, st.SearchStrategy[Any]] = {
    "temperature_c": _FLOAT,
    "packet_counter": st.one_of(st.integers(-2, 70000), st.booleans(), st.floats(0, 9)),
    "sample_time_fine": st.integers(-1, 2**33),
    "quaternion": _vector(4),
    "euler_deg": _vector(3),
    "delta_v_m_s": _vector(3),
    "acc_m_s2": _vector(3),
    "free_acc_m_s2": _vector(3),
    "rate_of_turn_rad_s": _vector(3),
    "delta_q": _vector(4),
    "mag_au": _vector(3),
    "status_byte": st.integers(-1, 300),
    "status_word": st.integers(-1, 2**33),
}


@st.composite
def mtdata2_messages(draw: st.DrawFn) -> xbus.MtData2:
    names = draw(st.lists(st.sampled_from(sorted(_FIELDS)), unique=True, max_size=6))
    values = {name: draw(_FIELDS[name]) for name in names}
    layout = draw(st.one_of(
        st.none(),
        st.lists(st.sampled_from(_XDIS), max_size=7).map(tuple),
        st.lists(st.sampled_from(_XDIS), max_size=5).map(list),
        st.just((4128.0, 0x1060)),
        st.just((0x1020, [1])),
    ))  # fmt: skip
    unknown = draw(st.sampled_from([(), ((0x7010, b"\x01\x02"),), []]))
    frame = draw(st.sampled_from(list(xbus.CoordinateFrame) + [0, 3]))
    precision = draw(st.sampled_from(list(xbus.Precision) + [0, 7]))
    bid = draw(st.sampled_from([0xFF, 0, 1, 256, -1, True, 255.0]))
    return xbus.MtData2(**values, layout=layout, unknown_items=unknown,  # type: ignore[arg-type]
                        frame=frame, precision=precision, bid=bid)


def _xbus_frame(msg: xbus.MtData2, data: bytes) -> tuple[str, Any]:
    bid = msg.bid
    if isinstance(bid, bool) or not isinstance(bid, int) or not 0 <= bid <= 255:
        return ("error", f"MtData2.bid: expected an int in 0..255, got {bid!r}")
    n = len(data)
    if n > 2048:
        return ("error", f"MtData2: {n} data bytes > 2048")
    head = bytes((bid, 0x36, n)) if n <= 254 else bytes((bid, 0x36, 0xFF, n >> 8, n & 0xFF))
    return ("bytes", b"\xfa" + head + data + bytes((-(sum(head) + sum(data)) & 0xFF,)))


@settings(max_examples=600)
@given(mtdata2_messages())
def test_mtdata2_fast_path_matches_the_checked_path(msg: xbus.MtData2) -> None:
    try:
        expected = _outcome(_encode_mtdata2_checked, msg)
    except TypeError:  # the checked walk's own limits (e.g. float precision bits): not ours
        return
    assert _outcome(_encode_mtdata2, msg) == expected
    got = _outcome(xbus.encode, msg)
    assert got == (_xbus_frame(msg, expected[1]) if expected[0] == "bytes" else expected)


def test_a_layout_equal_to_a_planned_one_but_not_of_ints_takes_the_checked_path() -> None:
    good = xbus.MtData2(packet_counter=1, sample_time_fine=2, layout=(0x1020, 0x1060))
    xbus.encode(good)  # plans (0x1020, 0x1060)
    odd = dataclasses.replace(good, layout=(4128.0, 0x1060))  # equal, but 4128.0 is no XDI
    assert _outcome(xbus.encode, odd) == _outcome(_encode_mtdata2_checked, odd)
    assert _outcome(xbus.encode, odd)[0] == "error"


@settings(max_examples=600)
@given(mtdata2_messages())
def test_the_packer_frames_exactly_what_encode_does(msg: xbus.MtData2) -> None:
    # the simulated MTi packs its stream by name with an MtData2Packer: the same bytes as
    # encode(MtData2(**values, layout=...)), or the same error naming the same field
    if type(msg.layout) is not tuple or msg.unknown_items:
        return  # a packer is for one layout of known items
    values = {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)
              if f.name not in ("frame", "precision", "layout", "unknown_items", "bid")
              and getattr(msg, f.name) is not None}
    packer = xbus.MtData2Packer(msg.layout)
    for bid in (msg.bid, xbus.BID_MASTER):
        want = _outcome(xbus.encode, xbus.MtData2(**values, layout=msg.layout, bid=bid))
        assert _outcome(packer.frame, values, bid) == want
        assert _outcome(packer.frame, values, bid) == want  # a second frame: the same


def test_the_packer_names_a_missing_field() -> None:
    packer = xbus.MtData2Packer((0x1020, 0x2030))
    assert packer.frame({"packet_counter": 5, "euler_deg": (1.0, 2.0, 3.0)}) == xbus.encode(
        xbus.MtData2(packet_counter=5, euler_deg=(1.0, 2.0, 3.0), layout=(0x1020, 0x2030)))
    with pytest.raises(LinkProtocolError, match="euler_deg is None"):
        packer.frame({"packet_counter": 5})
