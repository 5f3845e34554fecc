"""The P410 conversation: bring-up with retries and failure, round-robin ranging, time."""

from __future__ import annotations

import pytest

from rover_tui.link.rcm import (
    GetConfigConfirm,
    GetConfigRequest,
    RangeConfirm,
    RangeInfo,
    RangeRequest,
    RcmConfig,
    RcmDecoder,
    ReadyInfo,
    SetConfigConfirm,
    SetConfigRequest,
    encode,
)
from rover_tui.rover.rcm_session import RANGE_INFO_FRAME_BYTES, RcmSession, RcmState

ANCHORS = (101, 103, 106)


def sent(s: RcmSession) -> list[object]:
    return list(RcmDecoder().feed(s.take_output()))


def info(msg_id: int, anchor: int, status: int = 0, stopwatch_ms: int = 9) -> bytes:
    return encode(RangeInfo(msg_id, anchor, status, 0, stopwatch_ms, 4321, 4300, 4315, 25, 180,
                            30, 0, 0, 7, 8, 8, 310, 9120, 0, 1000))


def ranging_session(**kw: object) -> RcmSession:
    s = RcmSession(ANCHORS, 102, **kw)  # type: ignore[arg-type]
    s.start(0.0)
    (req,) = sent(s)
    assert isinstance(req, GetConfigRequest)
    s.feed(encode(GetConfigConfirm(req.msg_id, RcmConfig(102, pii=5), 100)), 0.01)
    assert s.state is RcmState.RANGING
    return s


def test_bring_up_sets_the_pii_and_antenna_when_they_differ() -> None:
    s = RcmSession(ANCHORS, 102, pii=5, antenna_mode=1)
    s.start(0.0)
    (get,) = sent(s)
    s.feed(encode(GetConfigConfirm(get.msg_id, RcmConfig(102, pii=7, tx_gain=40), 5)), 0.01)
    (setc,) = sent(s)
    assert isinstance(setc, SetConfigRequest)
    assert (setc.config.pii, setc.config.antenna_mode, setc.config.persist) == (5, 1, 0)
    assert setc.config.tx_gain == 40  # the rest of the radio's configuration is kept
    s.feed(encode(SetConfigConfirm(setc.msg_id, 0)), 0.02)
    (get2,) = sent(s)
    assert isinstance(get2, GetConfigRequest)
    s.feed(encode(GetConfigConfirm(get2.msg_id, RcmConfig(102, pii=5, antenna_mode=1), 6)),
           0.03)
    assert s.state is RcmState.RANGING
    assert [e.code for e in s.events] == ["READY"]
    (first,) = sent(s)
    assert isinstance(first, RangeRequest) and first.responder_id == 101


def test_wrong_node_id_fails_and_retries_later() -> None:
    s = RcmSession(ANCHORS, 102, retry_s=2.0)
    s.start(0.0)
    (get,) = sent(s)
    s.feed(encode(GetConfigConfirm(get.msg_id, RcmConfig(100), 5)), 0.01)
    assert s.state is RcmState.FAILED
    assert s.events[-1].code == "FAILED" and "node id 100" in s.events[-1].text
    s.poll(1.0)
    assert not sent(s)
    s.poll(2.02)
    assert s.state is RcmState.CONFIGURING and isinstance(sent(s)[0], GetConfigRequest)


def test_silent_radio_is_retried_then_failed_never_hung() -> None:
    s = RcmSession(ANCHORS, 102, reply_timeout_s=0.3, retries=2, retry_s=2.0)
    s.start(0.0)
    ids = [sent(s)[0].msg_id]  # type: ignore[attr-defined]
    for t in (0.3, 0.6):
        s.poll(t)
        ids.append(sent(s)[0].msg_id)  # type: ignore[attr-defined]
    assert len(set(ids)) == 3  # every retry is a new request
    s.poll(0.9)
    assert s.state is RcmState.FAILED and s.events[-1].error
    assert s.next_deadline_s() == pytest.approx(2.9)
    s.poll(2.9)
    assert s.state is RcmState.CONFIGURING


def test_round_robin_next_request_at_once_and_foreign_infos_ignored() -> None:
    s = ranging_session()
    order = []
    t = 0.01
    for _ in range(7):
        (req,) = sent(s)
        assert isinstance(req, RangeRequest)
        order.append(req.responder_id)
        s.feed(encode(RangeConfirm(req.msg_id, 0)), t + 0.002)
        assert not sent(s)
        assert s.feed(info(req.msg_id ^ 0x55, req.responder_id), t + 0.005) == []  # foreign
        t += 0.015
        (sample,) = s.feed(info(req.msg_id, req.responder_id), t)
        assert sample.info.responder_id == req.responder_id
    assert order == [101, 103, 106, 101, 103, 106, 101]
    assert s.stats.foreign_infos == 7 and s.stats.ranges == 7


def test_failed_confirm_backs_off_and_lost_reply_times_out() -> None:
    s = ranging_session(busy_backoff_s=0.005, request_timeout_s=0.1)
    (req,) = sent(s)
    s.feed(encode(RangeConfirm(req.msg_id, 1)), 0.012)  # radio busy: no INFO will follow
    assert not sent(s) and s.next_deadline_s() == pytest.approx(0.017)
    s.poll(0.017)
    (req2,) = sent(s)
    assert req2.responder_id == 103 and s.stats.failed_confirms == 1
    s.feed(encode(RangeConfirm(req2.msg_id, 0)), 0.02)
    s.poll(0.1)  # the INFO never comes
    assert not sent(s)
    s.poll(0.118)
    (req3,) = sent(s)
    assert req3.responder_id == 106 and s.stats.lost_replies == 1
    assert s.feed(info(req2.msg_id, 103), 0.2) == []  # the late INFO is not taken


def test_measurement_time_is_the_conversation_not_the_parse_time() -> None:
    s = ranging_session()
    (req,) = sent(s)
    t_sent = 0.01
    byte_s = 10 / 115200
    # read 30 ms late (a busy loop): the time still comes from the request and stopwatch
    (sample,) = s.feed(info(req.msg_id, req.responder_id, stopwatch_ms=9), 0.05)
    assert sample.t_s == pytest.approx(t_sent + 18 * byte_s + 0.009)
    assert sample.t_read_s == 0.05
    # bounded by the INFO's own transfer when read earlier than that could be
    (req,) = sent(s)
    (early,) = s.feed(info(req.msg_id, req.responder_id, stopwatch_ms=40), 0.06)
    assert early.t_s == pytest.approx(0.06 - RANGE_INFO_FRAME_BYTES * byte_s)


def test_ready_info_restarts_bring_up_and_port_loss_is_reported() -> None:
    s = ranging_session()
    sent(s)
    s.feed(encode(ReadyInfo(0)), 1.0)
    assert s.state is RcmState.CONFIGURING and s.events[-1].code == "BOOT"
    assert isinstance(sent(s)[0], GetConfigRequest)
    s.port_lost(2.0, "unplugged")
    assert s.state is RcmState.OFFLINE and s.events[-1].code == "LOST"
    assert s.next_deadline_s() is None and s.quiet_until_s() == 0.0


def test_tick_schedule_sends_one_request_per_tick() -> None:
    s = ranging_session(schedule="tick")
    assert not sent(s)  # ready, but the first request waits for a tick
    assert s.next_deadline_s() is None
    s.tick(0.02)
    (req,) = sent(s)
    assert isinstance(req, RangeRequest) and req.responder_id == 101
    s.feed(encode(RangeConfirm(req.msg_id, 0)), 0.03)
    (sample,) = s.feed(info(req.msg_id, 101), 0.035)
    assert sample.info.responder_id == 101
    assert not sent(s)  # no request on the reply...
    assert s.next_deadline_s() is None
    s.tick(0.04)
    (req2,) = sent(s)  # ...but at the next tick
    assert req2.responder_id == 103
    s.tick(0.06)  # still pending: nothing more
    assert not sent(s)
    assert s.quiet_until_s() > 0.04  # the loop may still use it; tick loops ignore it


def test_tick_schedule_lost_reply_and_busy_radio() -> None:
    s = ranging_session(schedule="tick", request_timeout_s=0.1, busy_backoff_s=0.005)
    s.tick(0.02)
    (req,) = sent(s)
    deadline = s.next_deadline_s()
    assert deadline == pytest.approx(0.12)
    s.poll(deadline)  # given up at its deadline exactly (a loop woken then must see it)
    assert s.stats.lost_replies == 1 and not sent(s) and s.next_deadline_s() is None
    s.tick(0.14)
    (req2,) = sent(s)
    s.feed(encode(RangeConfirm(req2.msg_id, 1)), 0.142)  # busy: no INFO will follow
    s.tick(0.143)  # within the back-off
    assert not sent(s)
    s.tick(0.16)
    (req3,) = sent(s)
    assert [r.responder_id for r in (req, req2, req3)] == [101, 103, 106]


def test_ranging_msg_ids_repeat_with_their_anchor_so_requests_are_cached() -> None:
    s = ranging_session()
    seen: dict[int, int] = {}
    t = 0.02
    for _ in range(2200):
        (req,) = sent(s)
        assert seen.setdefault(req.msg_id, req.responder_id) == req.responder_id
        t += 0.015
        s.feed(info(req.msg_id, req.responder_id), t)
    assert len(seen) == len(s._request_cache) <= 1024


def test_unknown_schedule_is_refused() -> None:
    with pytest.raises(ValueError, match="schedule"):
        RcmSession(ANCHORS, 102, schedule="sometimes")
