from __future__ import annotations

import math
from dataclasses import dataclass, replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.nav.ranging import (
    LED_LOS,
    LED_NLOS,
    LED_SATURATED,
    LED_SCAN_WINDOW_SHORT,
    LED_SNR_LOW,
    POLICIES,
    AveragedRange,
    FlagAction,
    RangeAssessment,
    RangeAverager,
    RangePolicy,
    RangeReading,
    RangeSource,
    assess,
    horizontal_range,
    horizontal_range_m,
    status_text,
)


@dataclass(frozen=True, slots=True)
class Reading:
    """The fields of link.rcm.RangeInfo that the policy reads (not imported on purpose)."""

    responder_id: int = 101
    range_status: int = 0
    prm_mm: int = 3000
    cre_mm: int = 3100
    fre_mm: int = 3010
    prm_err_mm: int = 20
    cre_err_mm: int = 300
    fre_err_mm: int = 0
    measurement_type: int = 1 | 2 | 4
    req_led_flags: int = LED_LOS
    resp_led_flags: int = LED_LOS
    noise: int = 400
    vpeak: int = 9000


def _as_reading(r: Reading) -> RangeReading:
    return r  # mypy checks that the dataclass satisfies the Protocol


PRM = RangePolicy(name="t", source=RangeSource.PRM, max_err_mm=100.0)


# ---------------------------------------------------------------- assess


def test_accepted_prm_range_and_sigma() -> None:
    a = assess(_as_reading(Reading()), PRM)
    assert a == RangeAssessment(101, True, 3.0, 0.023, "ok", frozenset({"los"}))


def test_sigma_from_error_estimate_above_the_floor() -> None:
    a = assess(Reading(prm_err_mm=40), PRM)
    assert a.sigma_m == pytest.approx(0.040)
    scaled = replace(PRM, sigma_err_scale=2.0)
    assert assess(Reading(prm_err_mm=40), scaled).sigma_m == pytest.approx(0.080)
    fixed = replace(PRM, sigma_err_scale=0.0, sigma_floor_mm=30.0)
    assert assess(Reading(prm_err_mm=40), fixed).sigma_m == pytest.approx(0.030)


@pytest.mark.parametrize(
    ("status", "reason"),
    [
        (1, "status 1 timeout"),
        (3, "status 3 channel busy"),
        (6, "status 6 requester and responder LED failure"),
        (9, "status 9 co-channel interference"),
        (34, "status 34 requester LED failure + range out of bounds"),
        (64, "status 64 CRE-only update"),
        (8, "status 8 unknown status"),
    ],
)
def test_status_rejects(status: int, reason: str) -> None:
    a = assess(Reading(range_status=status, measurement_type=0 if status == 1 else 7), PRM)
    assert not a.accepted
    assert a.reason == reason


def test_timeout_gives_nan_range() -> None:
    a = assess(Reading(range_status=1, measurement_type=0), PRM)
    assert math.isnan(a.range_m) and math.isnan(a.sigma_m)


def test_cre_only_and_out_of_bounds_are_rejects_for_prm_even_if_accepted() -> None:
    lax = replace(PRM, accept_statuses=frozenset({0, 32, 64}))
    a = assess(Reading(range_status=64, measurement_type=2 | 4), lax)
    assert a.reason == "status 64 CRE-only update: no PRM"
    assert "cre_only" in a.flags
    a = assess(Reading(range_status=32), lax)
    assert a.reason == "status 32 range out of bounds: no PRM"
    # The same reading is fine for a CRE policy that accepts CRE-only updates.
    cre = replace(lax, source=RangeSource.CRE, max_err_mm=None)
    assert assess(Reading(range_status=64, measurement_type=2 | 4, req_led_flags=0,
                          resp_led_flags=0), cre).accepted


def test_invalid_source_bit_rejects() -> None:
    a = assess(Reading(measurement_type=2 | 4), PRM)
    assert a.reason == "PRM not valid (measurement type 0x06)"
    assert math.isnan(a.range_m)


def test_error_estimate_gate_reason() -> None:
    a = assess(Reading(prm_err_mm=240), PRM)
    assert not a.accepted
    assert a.reason == "error estimate 240 mm > 100 mm"
    assert a.range_m == pytest.approx(3.0)  # informational
    assert assess(Reading(prm_err_mm=100), PRM).accepted  # the gate is inclusive


def test_nlos_inflate_and_reject() -> None:
    nlos = Reading(resp_led_flags=LED_NLOS)
    inflate = replace(PRM, nlos=FlagAction("inflate", 4.0))
    a = assess(nlos, inflate)
    assert a.accepted and "nlos" in a.flags
    assert a.sigma_m == pytest.approx(0.046)  # variance x4 = sigma x2
    rej = assess(nlos, replace(PRM, nlos=FlagAction("reject")))
    assert (rej.accepted, rej.reason) == (False, "NLOS flag")
    ign = assess(nlos, replace(PRM, nlos=FlagAction("ignore")))
    assert ign.accepted and ign.sigma_m == pytest.approx(0.023) and "nlos" in ign.flags


def test_requester_side_flags_count_too() -> None:
    a = assess(Reading(req_led_flags=LED_NLOS | LED_SNR_LOW, resp_led_flags=0), PRM)
    assert {"nlos", "snr_low"} <= a.flags


def test_saturation_rejects_cre_only_by_default() -> None:
    sat = Reading(resp_led_flags=LED_SATURATED)
    cre = replace(PRM, source=RangeSource.CRE, max_err_mm=None)
    a = assess(sat, cre)
    assert (a.accepted, a.reason) == (False, "saturated (CRE)")
    p = assess(sat, PRM)
    assert p.accepted and "saturated" in p.flags  # PRM: time of flight, only flagged
    fre_too = replace(PRM, saturation_sources=frozenset({RangeSource.PRM}))
    assert not assess(sat, fre_too).accepted


def test_long_channel_rise_only_when_the_firmware_reports_it() -> None:
    r = Reading(noise=3)
    assert "long_rise" not in assess(r, PRM).flags  # noise field, not a rise time
    legacy = replace(PRM, channel_rise_max=2.0, long_rise=FlagAction("reject"))
    a = assess(r, legacy)
    assert (a.accepted, a.reason) == (False, "channel rise 3 > 2.0")
    assert assess(Reading(noise=2), legacy).accepted
    inflated = assess(r, POLICIES["legacy-firmware"])
    assert inflated.accepted and inflated.sigma_m == pytest.approx(0.046)


def test_inflations_multiply() -> None:
    pol = replace(PRM, nlos=FlagAction("inflate", 4.0), snr_low=FlagAction("inflate", 2.25))
    a = assess(Reading(resp_led_flags=LED_NLOS | LED_SNR_LOW), pol)
    assert a.sigma_m == pytest.approx(0.023 * 2.0 * 1.5)


def test_all_flags_reported() -> None:
    leds = LED_SATURATED | LED_SCAN_WINDOW_SHORT | LED_SNR_LOW | LED_LOS | LED_NLOS
    a = assess(Reading(req_led_flags=leds), replace(PRM, nlos=FlagAction("ignore")))
    assert a.flags == {"saturated", "scan_window_short", "snr_low", "los", "nlos"}


def test_bias_correction_policy_and_argument_add() -> None:
    pol = PRM.with_biases({101: 50.0, 103: -20.0})
    assert pol.bias_for_mm(101) == 50.0 and pol.bias_for_mm(999) == 0.0
    assert assess(Reading(), pol).range_m == pytest.approx(2.950)
    assert assess(Reading(), pol, anchor_bias_mm=10.0).range_m == pytest.approx(2.940)
    assert assess(Reading(responder_id=103), pol).range_m == pytest.approx(3.020)
    neg = assess(Reading(prm_mm=30), pol)
    assert not neg.accepted and neg.reason == "negative range -20 mm after bias 50 mm"


def test_thesis_policy_fre_zero_error_only() -> None:
    pol = POLICIES["thesis"]
    assert pol.source is RangeSource.FRE and pol.averaging_n == 6
    a = assess(Reading(), pol)
    assert a.accepted and a.range_m == pytest.approx(3.010)
    b = assess(Reading(fre_err_mm=1), pol)
    assert b.reason == "error estimate 1 mm > 0 mm"
    # NLOS and saturation are not gates in the thesis: its zero-error rule does the work.
    assert assess(Reading(resp_led_flags=LED_NLOS | LED_SATURATED), pol).accepted


def test_default_policy() -> None:
    pol = POLICIES["default"]
    assert pol.source is RangeSource.PRM and pol.averaging_n == 0
    a = assess(Reading(resp_led_flags=LED_NLOS), pol)
    assert not a.accepted and "nlos" in a.flags
    low_snr = assess(Reading(resp_led_flags=LED_SNR_LOW), pol)
    assert low_snr.accepted and low_snr.sigma_m == pytest.approx(0.023 * 2**0.5)
    assert not assess(Reading(prm_err_mm=200), pol).accepted


def test_strict_policy_rejects_doubtful_readings() -> None:
    pol = POLICIES["strict"]
    assert not assess(Reading(resp_led_flags=LED_NLOS), pol).accepted
    assert not assess(Reading(resp_led_flags=LED_SNR_LOW), pol).accepted
    assert assess(Reading(), pol).accepted


def test_policy_names_match_keys() -> None:
    assert {"thesis", "default"} <= set(POLICIES)
    assert all(p.name == k for k, p in POLICIES.items())


@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_err_mm": -1.0},
        {"sigma_floor_mm": 0.0},
        {"sigma_err_scale": -1.0},
        {"averaging_n": -1},
        {"channel_rise_max": 0.0},
        {"anchor_bias_mm": ((1, 2.0), (1, 3.0))},
    ],
)
def test_policy_validation(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        replace(PRM, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="RangeSource"):
        replace(PRM, source=1)  # type: ignore[arg-type]


def test_flag_action_validation() -> None:
    with pytest.raises(ValueError):
        FlagAction("inflate")  # needs a factor > 1
    with pytest.raises(ValueError):
        FlagAction("drop")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        FlagAction("inflate", 0.5)


def test_status_text() -> None:
    assert status_text(0) == "ok"
    assert status_text(2 | 4 | 64) == (
        "requester LED failure + responder LED failure + CRE-only update"
    )
    assert status_text(128) == "unknown status"


u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)


@given(
    st.builds(
        Reading,
        responder_id=u32,
        range_status=st.integers(0, 255),
        prm_mm=u32,
        cre_mm=u32,
        fre_mm=u32,
        prm_err_mm=u16,
        cre_err_mm=u16,
        fre_err_mm=u16,
        measurement_type=st.integers(0, 255),
        req_led_flags=u16,
        resp_led_flags=u16,
        noise=u16,
        vpeak=u16,
    ),
    st.sampled_from(sorted(POLICIES)),
)
def test_assess_never_raises_and_accepts_only_sane_ranges(r: Reading, name: str) -> None:
    pol = POLICIES[name]
    a = assess(r, pol)
    assert a.anchor_id == r.responder_id
    assert isinstance(a.reason, str) and a.reason
    if a.accepted:
        assert a.reason == "ok"
        assert math.isfinite(a.range_m) and a.range_m >= 0.0
        assert a.sigma_m >= pol.sigma_floor_mm / 1000.0
        assert r.range_status in pol.accept_statuses


# ---------------------------------------------------------------- averaging


def ok(anchor: int, range_m: float, sigma_m: float = 0.023) -> RangeAssessment:
    return RangeAssessment(anchor, True, range_m, sigma_m, "ok", frozenset())


def test_averager_emits_after_n_accepted_readings_per_anchor() -> None:
    avg = RangeAverager(POLICIES["thesis"])
    out = []
    for k in range(6):
        assert avg.pending(101) == k
        out.append(avg.add(ok(101, 3.0 + 0.001 * k)))
        out.append(avg.add(ok(103, 2.0)))
    assert out[:-2] == [None] * 10
    first = out[-2]
    assert isinstance(first, AveragedRange)
    assert first.anchor_id == 101 and first.n == 6
    assert first.range_m == pytest.approx(3.0025)
    assert first.sigma_m == pytest.approx(0.023 / math.sqrt(6))
    last = out[-1]
    assert last is not None and (last.anchor_id, last.range_m, last.n) == (103, 2.0, 6)
    assert last.sigma_m == pytest.approx(0.023 / math.sqrt(6))
    assert avg.pending(101) == 0  # a new batch starts


def test_averager_ignores_rejects_and_uses_rms_sigma() -> None:
    avg = RangeAverager(replace(PRM, averaging_n=2))
    rejected = RangeAssessment(101, False, 9.0, 0.02, "NLOS flag", frozenset({"nlos"}))
    assert avg.add(rejected) is None
    assert avg.pending(101) == 0
    assert avg.add(ok(101, 1.0, 0.03)) is None
    out = avg.add(ok(101, 2.0, 0.04))
    assert out is not None
    assert out.range_m == pytest.approx(1.5)
    assert out.sigma_m == pytest.approx(math.sqrt((0.03**2 + 0.04**2) / 2) / math.sqrt(2))


def test_averager_pass_through_without_averaging() -> None:
    avg = RangeAverager(POLICIES["default"])
    assert avg.add(ok(5, 1.25)) == AveragedRange(5, 1.25, 0.023, 1)


def test_averager_reset() -> None:
    avg = RangeAverager(POLICIES["thesis"])
    for _ in range(3):
        avg.add(ok(1, 1.0))
        avg.add(ok(2, 1.0))
    avg.reset(1)
    assert (avg.pending(1), avg.pending(2)) == (0, 3)
    avg.reset()
    assert avg.pending(2) == 0


def test_assess_then_average_end_to_end() -> None:
    pol = POLICIES["thesis"]
    avg = RangeAverager(pol)
    readings = [Reading(fre_mm=3000 + k, fre_err_mm=k % 2) for k in range(12)]
    outs = [avg.add(assess(r, pol)) for r in readings]
    done = [o for o in outs if o is not None]
    assert len(done) == 1  # six of the twelve have a zero error estimate
    assert done[0].range_m == pytest.approx((6 * 3000 + 0 + 2 + 4 + 6 + 8 + 10) / 6 / 1000)


# ---------------------------------------------------------------- horizontal ranges


def test_horizontal_range() -> None:
    assert horizontal_range_m(5.0, 3.0) == pytest.approx(4.0)
    assert horizontal_range_m(5.0, -3.0) == pytest.approx(4.0)
    assert horizontal_range_m(2.0, 3.0) == 0.0  # r < |dz|: clamped
    h = horizontal_range(5.0, 3.0, 0.02)
    assert h == horizontal_range(5.0, -3.0, 0.02)
    assert h.range_m == pytest.approx(4.0) and not h.clamped
    assert h.sigma_m == pytest.approx(0.02 * 5.0 / 4.0)  # dh/dr = r / h
    c = horizontal_range(0.70, 0.75, 0.023)
    assert c.clamped and c.range_m == 0.0
    assert c.sigma_m == pytest.approx(math.sqrt(2 * 0.70 * 0.023), rel=1e-6)  # bounded
    assert not horizontal_range(0.75, 0.75, 0.023).clamped
    with pytest.raises(ValueError):
        horizontal_range(-1.0, 0.0, 0.02)
    with pytest.raises(ValueError):
        horizontal_range(1.0, 0.0, 0.0)


@given(st.floats(0.0, 100.0), st.floats(-5.0, 5.0), st.floats(0.001, 1.0))
def test_horizontal_range_properties(r: float, dz: float, sigma: float) -> None:
    h = horizontal_range(r, dz, sigma)
    assert 0.0 <= h.range_m <= r
    assert h.clamped == (r < abs(dz))
    assert math.isfinite(h.sigma_m) and h.sigma_m >= sigma * 0.999
    if not h.clamped:
        assert h.range_m**2 + dz**2 == pytest.approx(r * r, abs=1e-9)


def test_the_rcm_codec_range_info_has_every_protocol_attribute() -> None:
    rcm = pytest.importorskip("rover_tui.link.rcm")
    from dataclasses import fields

    wanted = {name for name in dir(RangeReading) if not name.startswith("_")}
    have = {f.name for f in fields(rcm.RangeInfo)}
    assert wanted and wanted <= have, sorted(wanted - have)
