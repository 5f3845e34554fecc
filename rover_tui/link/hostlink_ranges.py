"""Host-link range reports: ``AnchorRange`` and ``RangeBatch``, rover -> host (§4.3.2).

This module owns the per-anchor range report: the P410's measurement fields, saturated to
the wire limits, and the filter's verdict on each. It is apart from ``hostlink_telemetry``
because it is a separate stream with its own rate (``link.ranges_hz``) and a layout that
follows the radio's datasheet, not the estimator; neither depends on the other. Import the
public names from ``hostlink``, which re-exports them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import ClassVar, Final

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink_enums import MsgType, RangeVerdict
from rover_tui.link.hostlink_wire import (
    I16_NONE,
    MAX_RANGES_PER_FRAME,
    U16_NONE,
    PayloadInvalid,
    Reader,
    Writer,
    check_int,
    saturate,
)

__all__ = ["AnchorRange", "RangeBatch"]


# §4.3.2 AnchorRange, 33 bytes: anchor_id u32, age_ms u16, range_status u8,
# measurement_type u8, prm/cre/fre and their errors u16 x 6, requester/responder LED flags,
# noise, vpeak u16 x 4, predicted_mm u16, innovation_mm i16, verdict u8.
_ANCHOR_RANGE_STRUCT = struct.Struct(">IHBB6H4HHhB")
_VERDICTS: Final = {int(v): v for v in RangeVerdict}

_RANGE_MM_MAX: Final = 0xFFFF
_PREDICTED_MAX: Final = 0xFFFE  # 0xFFFF means "no prediction"
_INNOVATION_MAX: Final = 0x7FFF  # -0x8000 means "no innovation"


@dataclass(frozen=True, slots=True)
class AnchorRange:
    """One anchor's range and the filter's view of it (33 bytes, §4.3.2).

    Measurement fields (ranges, errors, age, innovation) saturate at the wire limit:
    ranges at 65535 mm, predicted at 65534 mm, innovation at +-32767 mm, age at 65535 ms.
    ``noise`` and ``vpeak`` are the P410's raw units (protocols.md §1.4)."""

    anchor_id: int  # u32, P410 responder id
    age_ms: int  # u16, RangeBatch.rover_time_ms minus the measurement's rover time
    range_status: int  # u8, P410 rangeStatus
    measurement_type: int  # u8, P410 bits: 1 PRM, 2 CRE, 4 FRE valid
    prm_mm: int
    cre_mm: int
    fre_mm: int
    prm_err_mm: int
    cre_err_mm: int
    fre_err_mm: int
    requester_led_flags: int  # u16
    responder_led_flags: int  # u16
    noise: int  # u16
    vpeak: int  # u16
    predicted_mm: int | None  # the filter's predicted range, None if not evaluated
    innovation_mm: int | None  # measured minus predicted
    verdict: RangeVerdict

    def _wire_bytes(self) -> bytes | None:
        """The 33 bytes when every field is a plain in-range value (the same conversions
        and saturations as ``_pack``), else None."""
        ints = (self.anchor_id, self.age_ms, self.range_status, self.measurement_type,
                self.prm_mm, self.cre_mm, self.fre_mm, self.prm_err_mm, self.cre_err_mm,
                self.fre_err_mm, self.requester_led_flags, self.responder_led_flags,
                self.noise, self.vpeak)
        for v in ints:
            if type(v) is not int:
                return None
        (aid, age, status, mtype, prm, cre, fre, prm_e, cre_e, fre_e, req, resp, noise,
         vpeak) = ints
        if not (0 <= aid <= 0xFFFF_FFFF and 0 <= status <= 0xFF and 0 <= mtype <= 0xFF
                and 0 <= req <= 0xFFFF and 0 <= resp <= 0xFFFF and 0 <= noise <= 0xFFFF
                and 0 <= vpeak <= 0xFFFF and type(self.verdict) is RangeVerdict):
            return None
        pred, inn = self.predicted_mm, self.innovation_mm
        if pred is None:
            pred = U16_NONE
        elif type(pred) is int:
            pred = saturate(pred, 0, _PREDICTED_MAX)
        else:
            return None
        if inn is None:
            inn = I16_NONE
        elif type(inn) is int:
            inn = saturate(inn, -_INNOVATION_MAX, _INNOVATION_MAX)
        else:
            return None
        m = _RANGE_MM_MAX
        return _ANCHOR_RANGE_STRUCT.pack(
            aid, saturate(age, 0, 0xFFFF), status, mtype, saturate(prm, 0, m),
            saturate(cre, 0, m), saturate(fre, 0, m), saturate(prm_e, 0, m),
            saturate(cre_e, 0, m), saturate(fre_e, 0, m), req, resp, noise, vpeak, pred, inn,
            int(self.verdict))

    def _pack(self, w: Writer) -> None:
        w.u32("anchor_id", self.anchor_id)
        for name in ("age_ms",):
            w.u16(name, saturate(check_int("AnchorRange", name, getattr(self, name)), 0, 0xFFFF))
        w.u8("range_status", self.range_status)
        w.u8("measurement_type", self.measurement_type)
        for name in ("prm_mm", "cre_mm", "fre_mm", "prm_err_mm", "cre_err_mm", "fre_err_mm"):
            w.u16(name, saturate(check_int("AnchorRange", name, getattr(self, name)), 0,
                             _RANGE_MM_MAX))
        w.u16("requester_led_flags", self.requester_led_flags)
        w.u16("responder_led_flags", self.responder_led_flags)
        w.u16("noise", self.noise)
        w.u16("vpeak", self.vpeak)
        if self.predicted_mm is None:
            w.u16("predicted_mm", U16_NONE)
        else:
            p = check_int("AnchorRange", "predicted_mm", self.predicted_mm)
            w.u16("predicted_mm", saturate(p, 0, _PREDICTED_MAX))
        if self.innovation_mm is None:
            w.i16("innovation_mm", I16_NONE)
        else:
            v = check_int("AnchorRange", "innovation_mm", self.innovation_mm)
            w.i16("innovation_mm", saturate(v, -_INNOVATION_MAX, _INNOVATION_MAX))
        w.enum("verdict", self.verdict, RangeVerdict)

    @classmethod
    def _unpack(cls, r: Reader) -> AnchorRange:
        v = r.peek_struct(_ANCHOR_RANGE_STRUCT)
        verdict = None if v is None else _VERDICTS.get(v[16])
        if v is not None and verdict is not None:
            r.skip(_ANCHOR_RANGE_STRUCT.size)
            (aid, age, status, mtype, prm, cre, fre, prm_e, cre_e, fre_e, req, resp, noise,
             vpeak, pred, innov, _) = v
        else:  # short or bad: field by field, so the error names the field
            aid = r.u32("anchor_id")
            age = r.u16("age_ms")
            status, mtype = r.u8("range_status"), r.u8("measurement_type")
            prm, cre, fre = r.u16("prm_mm"), r.u16("cre_mm"), r.u16("fre_mm")
            prm_e, cre_e, fre_e = r.u16("prm_err_mm"), r.u16("cre_err_mm"), r.u16("fre_err_mm")
            req, resp = r.u16("requester_led_flags"), r.u16("responder_led_flags")
            noise, vpeak = r.u16("noise"), r.u16("vpeak")
            pred = r.u16("predicted_mm")
            innov = r.i16("innovation_mm")
            verdict = r.enum("verdict", RangeVerdict)
        return cls(
            anchor_id=aid, age_ms=age, range_status=status, measurement_type=mtype,
            prm_mm=prm, cre_mm=cre, fre_mm=fre,
            prm_err_mm=prm_e, cre_err_mm=cre_e, fre_err_mm=fre_e,
            requester_led_flags=req, responder_led_flags=resp, noise=noise, vpeak=vpeak,
            predicted_mm=None if pred == U16_NONE else pred,
            innovation_mm=None if innov == I16_NONE else innov,
            verdict=verdict,
        )


@dataclass(frozen=True, slots=True)
class RangeBatch:
    """Rover -> host: up to ``MAX_RANGES_PER_FRAME`` anchor ranges (§4.3.2)."""

    TYPE: ClassVar[MsgType] = MsgType.RANGES
    rover_time_ms: int  # u32
    ranges: tuple[AnchorRange, ...]

    def _pack(self, w: Writer) -> None:
        w.u32("rover_time_ms", self.rover_time_ms)
        if not 1 <= len(self.ranges) <= MAX_RANGES_PER_FRAME:
            raise LinkProtocolError(
                f"RangeBatch.ranges: {len(self.ranges)} entries, expected 1..{MAX_RANGES_PER_FRAME}"
            )
        w.u8("count", len(self.ranges))
        fast = [e._wire_bytes() if type(e) is AnchorRange else None for e in self.ranges]
        if None not in fast:
            w.raw(b"".join(fast))  # type: ignore[arg-type]  # no None in the list
            return
        for entry in self.ranges:
            if not isinstance(entry, AnchorRange):
                raise LinkProtocolError(f"RangeBatch.ranges: {entry!r} is not an AnchorRange")
            entry._pack(w)

    @classmethod
    def _unpack(cls, r: Reader) -> RangeBatch:
        t = r.u32("rover_time_ms")
        n = r.u8("count")
        if not 1 <= n <= MAX_RANGES_PER_FRAME:
            raise PayloadInvalid("bad_payload", f"RangeBatch.count: {n}")
        return cls(t, tuple(AnchorRange._unpack(r) for _ in range(n)))
