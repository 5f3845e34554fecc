"""Range quality policy: which P410 range to trust, how much, and the thesis's averaging.

This module owns the step between a decoded RANGE_INFO (``link.rcm``, protocols 1.4) and
a number the solver may use: a range in metres with a 1-sigma in metres, or a rejection
with a human-readable reason. It depends only on the *shape* of a reading
(:class:`RangeReading`, a Protocol), so the nav core stays free of the link layer.

What the radio reports (protocols 1.4, thesis 2.6.1)
----------------------------------------------------
* PRM, precision range: two-way time of flight, mm, with ``prm_err_mm`` a 1-sigma
  estimate "pulled from a look-up table indexed by features of the incident pulse such as
  channel rise and vPeak" (2.6.1 item 8).
* CRE, coarse range: from signal strength, recalibrated by PRM; "only valid in line of
  sight ... not saturated conditions" and not beyond 100 m; its error is ~10 % of the range
  at short distances (item 9).
* FRE, filtered range: the radio's own two-state (range, range rate) Kalman filter over
  PRM and valid CRE updates (item 10). The thesis used FRE, accepting only readings whose
  FRE error estimate was 0, and averaged 6 of them per anchor (items 1 and 10).
* ``range_status``: 0 success; 1 timeout, 2 / 4 requester / responder LED failure, 3
  channel busy, 5 / 7 requester / responder RX weak, 6 = 2|4, 9 co-channel interference,
  11 LOS/NLOS mismatch; 32 range out of bounds and 64 CRE-only update (no PRM) are bits
  that combine with 2 and 4. A CRE-only (64) or out-of-bounds (32) reading carries no
  usable PRM, so it is always a reject when the source is PRM.
* ``measurement_type``: bit 1 PRM, 2 CRE, 4 FRE valid. A source whose bit is clear is
  rejected ("PRM not valid").
* LED flags (requester and responder side, OR-ed here): 0x01 saturated, 0x02 scan window
  too short, 0x04 SNR too low, 0x08 LOS, 0x10 NLOS.
* ``noise``: on older firmware this field is the channel rise time; "a channel rise value
  more than 2 indicates a NLOS channel and a loss in range precision" (item 6). A policy
  only reads it as a rise time when ``channel_rise_max`` is set: on newer firmware the
  same field is the noise floor (hundreds of counts) and must not be read as a rise time.

The model
---------
A reading that passes the gates gives

    r = raw_mm / 1000 - (b_policy(anchor) + b_arg) / 1000                 [m]
    sigma = max(sigma_floor_mm, sigma_err_scale * err_mm) / 1000 * sqrt(prod f_k)  [m]

where ``err_mm`` is the chosen source's error estimate, b the per-anchor bias (a positive
bias means the anchor reads long, e.g. an antenna cable longer than calibrated: thesis
2.6.1 item 4), and f_k the variance factors of the flags whose action is ``inflate``
(NLOS, long channel rise, saturation, low SNR). The floor is the P410's LOS precision,
2.3 cm (2.6.1 item 1): an error estimate of 0 does not mean a perfect range.

Averaging (:class:`RangeAverager`, thesis 2.6.1 item 1): per anchor, the first N accepted
readings are averaged, r_avg = mean(r_k), sigma_avg = rms(sigma_k) / sqrt(N), and the buffer
restarts. sqrt(N) assumes independent readings; the P410 manual's "six readings improve
the accuracy by a factor of 2" (rather than sqrt(6) = 2.45) suggests some correlation, and
FRE readings are filtered, so correlated: treat the averaged sigma as optimistic by up to
~20 %.

Horizontal ranges: a 3-D range r with a vertical antenna offset dz gives the horizontal
range h = sqrt(r^2 - dz^2) (:func:`horizontal_range_m`). Its first-order sigma,
sigma_h = sigma * r / h, blows up under an anchor, so :func:`horizontal_range` bounds the
denominator below by sqrt(r * sigma / 2), which reproduces the spread of h, about
sqrt(2 |dz| sigma), when the rover is right under the anchor. When r < |dz| (noise, or a
wrong height) h is clamped to 0 and ``clamped`` is set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Literal, Protocol

__all__ = [
    "LED_LOS",
    "LED_NLOS",
    "LED_SATURATED",
    "LED_SCAN_WINDOW_SHORT",
    "LED_SNR_LOW",
    "POLICIES",
    "AveragedRange",
    "FlagAction",
    "HorizontalRange",
    "RangeAssessment",
    "RangeAverager",
    "RangePolicy",
    "RangeReading",
    "RangeSource",
    "assess",
    "horizontal_range",
    "horizontal_range_m",
    "status_text",
]

# LED flag bits (protocols 1.4, RangeNet API spec).
LED_SATURATED = 0x01
LED_SCAN_WINDOW_SHORT = 0x02
LED_SNR_LOW = 0x04
LED_LOS = 0x08
LED_NLOS = 0x10

# rangeStatus: the values that stand alone, and the combinable bits (protocols 1.4).
_STATUS_NAMES: dict[int, str] = {
    0: "ok",
    1: "timeout",
    2: "requester LED failure",
    3: "channel busy",
    4: "responder LED failure",
    5: "requester RX weak",
    6: "requester and responder LED failure",
    7: "responder RX weak",
    9: "co-channel interference",
    11: "LOS/NLOS mismatch",
}
STATUS_OUT_OF_BOUNDS = 32
STATUS_CRE_ONLY = 64
_COMBINABLE = (2, 4, STATUS_OUT_OF_BOUNDS, STATUS_CRE_ONLY)


def status_text(status: int) -> str:
    """Human text for a rangeStatus, e.g. 1 -> "timeout", 34 -> "requester LED failure +
    range out of bounds"."""
    if status in _STATUS_NAMES:
        return _STATUS_NAMES[status]
    parts: list[str] = []
    rest = status
    if rest & ~sum(_COMBINABLE) == 0:
        for bit, text in (
            (2, "requester LED failure"),
            (4, "responder LED failure"),
            (STATUS_OUT_OF_BOUNDS, "range out of bounds"),
            (STATUS_CRE_ONLY, "CRE-only update"),
        ):
            if rest & bit:
                parts.append(text)
        return " + ".join(parts)
    return "unknown status"


class RangeReading(Protocol):
    """What a RANGE_INFO carries (``link.rcm.RangeInfo`` has these attributes).

    Units as on the wire: mm for ranges and error estimates; flags as raw bit fields.
    """

    @property
    def responder_id(self) -> int: ...
    @property
    def range_status(self) -> int: ...
    @property
    def prm_mm(self) -> int: ...
    @property
    def cre_mm(self) -> int: ...
    @property
    def fre_mm(self) -> int: ...
    @property
    def prm_err_mm(self) -> int: ...
    @property
    def cre_err_mm(self) -> int: ...
    @property
    def fre_err_mm(self) -> int: ...
    @property
    def measurement_type(self) -> int: ...
    @property
    def req_led_flags(self) -> int: ...
    @property
    def resp_led_flags(self) -> int: ...
    @property
    def noise(self) -> int: ...
    @property
    def vpeak(self) -> int: ...


class RangeSource(Enum):
    """Which of the three ranges in a RANGE_INFO to use; the value is its validity bit."""

    PRM = 1
    CRE = 2
    FRE = 4


Action = Literal["reject", "inflate", "ignore"]


@dataclass(frozen=True, slots=True)
class FlagAction:
    """What to do when a quality indication is present.

    ``inflate`` multiplies the range variance by ``variance_factor`` (sigma by its square
    root); ``ignore`` only reports the flag.
    """

    action: Action
    variance_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.action not in ("reject", "inflate", "ignore"):
            raise ValueError(f"action must be reject, inflate or ignore; got {self.action!r}")
        if not (math.isfinite(self.variance_factor) and self.variance_factor >= 1.0):
            raise ValueError(f"variance_factor must be >= 1; got {self.variance_factor}")
        if self.action == "inflate" and self.variance_factor == 1.0:
            raise ValueError("action 'inflate' needs a variance_factor > 1")


IGNORE = FlagAction("ignore")
REJECT = FlagAction("reject")


@dataclass(frozen=True, slots=True)
class RangePolicy:
    """How to turn a RANGE_INFO into a range and sigma, or reject it (see module doc)."""

    name: str
    source: RangeSource
    # Reject when the chosen source's error estimate exceeds this (mm); None = no gate.
    # The thesis accepted only error estimates equal to 0 (2.6.1 items 8 and 10).
    max_err_mm: float | None = None
    accept_statuses: frozenset[int] = frozenset({0})
    nlos: FlagAction = field(default_factory=lambda: FlagAction("inflate", 4.0))
    # Channel rise time above this (older firmware's ``noise`` field) means NLOS (thesis:
    # > 2); None = the firmware reports noise there, do not read it as a rise time.
    channel_rise_max: float | None = None
    long_rise: FlagAction = field(default_factory=lambda: FlagAction("inflate", 4.0))
    saturation: FlagAction = REJECT
    # Sources the saturation action applies to. CRE is signal-strength based and invalid
    # when saturated (2.6.1 item 9); PRM is time of flight, so saturation is only flagged.
    saturation_sources: frozenset[RangeSource] = frozenset({RangeSource.CRE})
    snr_low: FlagAction = IGNORE
    sigma_floor_mm: float = 23.0
    sigma_err_scale: float = 1.0  # sigma = max(floor, scale * err); 0 = always the floor
    # Per-anchor range bias (measured - true), mm, subtracted from every range.
    anchor_bias_mm: tuple[tuple[int, float], ...] = ()
    averaging_n: int = 0  # 0 = use each reading; N = average the first N accepted ones

    def __post_init__(self) -> None:
        if not isinstance(self.source, RangeSource):
            raise TypeError(f"source must be a RangeSource; got {self.source!r}")
        if self.max_err_mm is not None and not self.max_err_mm >= 0:
            raise ValueError(f"max_err_mm must be >= 0 or None; got {self.max_err_mm}")
        if not (math.isfinite(self.sigma_floor_mm) and self.sigma_floor_mm > 0):
            raise ValueError(f"sigma_floor_mm must be > 0; got {self.sigma_floor_mm}")
        if not (math.isfinite(self.sigma_err_scale) and self.sigma_err_scale >= 0):
            raise ValueError(f"sigma_err_scale must be >= 0; got {self.sigma_err_scale}")
        if self.averaging_n < 0:
            raise ValueError(f"averaging_n must be >= 0; got {self.averaging_n}")
        if self.channel_rise_max is not None and not self.channel_rise_max > 0:
            raise ValueError(f"channel_rise_max must be > 0 or None; got {self.channel_rise_max}")
        ids = [a for a, _ in self.anchor_bias_mm]
        if len(set(ids)) != len(ids):
            raise ValueError(f"anchor_bias_mm lists an anchor twice: {ids}")

    def bias_for_mm(self, anchor_id: int) -> float:
        """This policy's bias correction for an anchor (0 when it has none)."""
        for aid, bias in self.anchor_bias_mm:
            if aid == anchor_id:
                return bias
        return 0.0

    def with_biases(self, biases_mm: Mapping[int, float]) -> RangePolicy:
        """A copy with the per-anchor bias table replaced (e.g. from a site survey)."""
        return replace(self, anchor_bias_mm=tuple(sorted(biases_mm.items())))


POLICIES: dict[str, RangePolicy] = {
    # Thesis 2.6.1: FRE, accept only readings whose FRE error estimate is 0, average the
    # first 6 per anchor. NLOS and saturation were not used as gates in the thesis; the
    # zero-error gate already drops most degraded readings (the thesis notes that "most
    # measurements are being rejected" in a saturated room). sigma = the 23 mm floor.
    "thesis": RangePolicy(
        name="thesis",
        source=RangeSource.FRE,
        max_err_mm=0.0,
        nlos=IGNORE,
        saturation=IGNORE,
        sigma_err_scale=0.0,
        averaging_n=6,
    ),
    # Ours, for the range-level EKF and per-fix use: PRM, every reading used on its own.
    # PRM, not FRE, because the EKF does its own filtering: FRE is already filtered on a
    # constant-velocity model we do not control, so its errors are correlated in time and
    # would be counted twice, and it lags in turns. Gate at 150 mm (6.5 sigma of the
    # datasheet precision: a PRM error estimate that large means a degraded pulse). NLOS
    # is rejected: an NLOS range is biased *positive* by the detour (tens of cm), and a
    # bias is not noise, so inflating its variance still drags the estimate. Measured in
    # the simulator (square-1m, a 300 mm NLOS episode on one anchor): inflating x4 gave a
    # 10.7 cm stop error and a 13 deg turn error, rejecting < 1 cm, because the EKF rides
    # out a missing anchor on the other ranges, the IMU and its motion model. Low SNR is
    # inflated (x2 variance). Saturation rejects CRE only.
    "default": RangePolicy(
        name="default",
        source=RangeSource.PRM,
        max_err_mm=150.0,
        nlos=REJECT,
        saturation=REJECT,
        snr_low=FlagAction("inflate", 2.0),
    ),
    # Conservative: PRM, reject anything the radio doubts (NLOS, low SNR, error > 60 mm).
    # For surveys and calibration, where fewer but clean ranges are wanted.
    "strict": RangePolicy(
        name="strict",
        source=RangeSource.PRM,
        max_err_mm=60.0,
        nlos=REJECT,
        snr_low=REJECT,
        saturation=REJECT,
        saturation_sources=frozenset({RangeSource.CRE, RangeSource.FRE}),
    ),
    # Older firmware whose ``noise`` field is the channel rise time: the thesis's rule
    # "rise > 2 indicates NLOS" applied as an inflation, otherwise as "default".
    "legacy-firmware": RangePolicy(
        name="legacy-firmware",
        source=RangeSource.PRM,
        max_err_mm=150.0,
        channel_rise_max=2.0,
        long_rise=FlagAction("inflate", 4.0),
        snr_low=FlagAction("inflate", 2.0),
    ),
}


@dataclass(frozen=True, slots=True)
class RangeAssessment:
    """One reading judged by a policy.

    ``range_m``/``sigma_m`` of a rejected reading are informational: NaN when the radio
    gave no such range (timeout, invalid source), otherwise what it would have been.
    """

    anchor_id: int
    accepted: bool
    range_m: float
    sigma_m: float
    reason: str  # "ok" or why it was rejected
    flags: frozenset[str]  # every quality indication seen: nlos, saturated, snr_low, ...


_SOURCE_FIELDS = {
    RangeSource.PRM: ("prm_mm", "prm_err_mm"),
    RangeSource.CRE: ("cre_mm", "cre_err_mm"),
    RangeSource.FRE: ("fre_mm", "fre_err_mm"),
}

_NAN = float("nan")
_NO_FLAGS: frozenset[str] = frozenset()


def _reject(anchor_id: int, flags: set[str], reason: str, range_m: float = _NAN,
            sigma_m: float = _NAN) -> RangeAssessment:
    return RangeAssessment(anchor_id, False, range_m, sigma_m, reason, frozenset(flags))


_ACTION_FLAGS = frozenset({"nlos", "long_rise", "snr_low", "saturated"})  # flags with a rule


def assess(
    reading: RangeReading, policy: RangePolicy, anchor_bias_mm: float = 0.0
) -> RangeAssessment:
    """Judge one reading: accepted with range and sigma (m), or rejected with a reason.

    ``anchor_bias_mm`` is added to the policy's own bias for this anchor (both are
    subtracted from the range). Checks run in this order and the first failure is the
    reason: status, source validity, error-estimate gate, then the flag actions.
    """
    anchor_id = reading.responder_id
    flags: set[str] = set()
    leds = reading.req_led_flags | reading.resp_led_flags
    if leds & LED_SATURATED:
        flags.add("saturated")
    if leds & LED_SCAN_WINDOW_SHORT:
        flags.add("scan_window_short")
    if leds & LED_SNR_LOW:
        flags.add("snr_low")
    if leds & LED_LOS:
        flags.add("los")
    if leds & LED_NLOS:
        flags.add("nlos")
    if policy.channel_rise_max is not None and reading.noise > policy.channel_rise_max:
        flags.add("long_rise")
    status = reading.range_status
    if status & STATUS_CRE_ONLY:
        flags.add("cre_only")
    if status & STATUS_OUT_OF_BOUNDS:
        flags.add("out_of_bounds")

    if status not in policy.accept_statuses:
        return _reject(anchor_id, flags, f"status {status} {status_text(status)}")
    src = policy.source
    if src is RangeSource.PRM and status & (STATUS_CRE_ONLY | STATUS_OUT_OF_BOUNDS):
        return _reject(anchor_id, flags, f"status {status} {status_text(status)}: no PRM")
    if not reading.measurement_type & src.value:
        return _reject(anchor_id, flags, f"{src.name} not valid "
                       f"(measurement type 0x{reading.measurement_type:02x})")

    range_field, err_field = _SOURCE_FIELDS[src]
    raw_mm = float(getattr(reading, range_field))
    err_mm = float(getattr(reading, err_field))
    bias_mm = policy.bias_for_mm(anchor_id) + anchor_bias_mm
    range_m = (raw_mm - bias_mm) / 1000.0
    variance_factor = 1.0
    sigma_m = max(policy.sigma_floor_mm, policy.sigma_err_scale * err_mm) / 1000.0

    if policy.max_err_mm is not None and err_mm > policy.max_err_mm:
        return _reject(anchor_id, flags, f"error estimate {err_mm:.0f} mm > "
                       f"{policy.max_err_mm:.0f} mm", range_m, sigma_m)
    if not flags.isdisjoint(_ACTION_FLAGS):  # most readings carry none of them
        checks: list[tuple[str, FlagAction, str]] = [
            ("nlos", policy.nlos, "NLOS flag"),
            ("long_rise", policy.long_rise,
             f"channel rise {reading.noise} > {policy.channel_rise_max}"),
            ("snr_low", policy.snr_low, "SNR low flag"),
        ]
        if src in policy.saturation_sources:
            checks.insert(1, ("saturated", policy.saturation, f"saturated ({src.name})"))
        for flag, rule, text in checks:
            if flag not in flags:
                continue
            if rule.action == "reject":
                return _reject(anchor_id, flags, text, range_m, sigma_m)
            if rule.action == "inflate":
                variance_factor *= rule.variance_factor
    if range_m < 0.0:
        # A bias larger than the range: a calibration error, not a measurement.
        return _reject(anchor_id, flags, f"negative range {range_m * 1000:.0f} mm after "
                       f"bias {bias_mm:.0f} mm")
    if variance_factor != 1.0:
        sigma_m *= math.sqrt(variance_factor)
    return RangeAssessment(anchor_id, True, range_m, sigma_m, "ok",
                           frozenset(flags) if flags else _NO_FLAGS)


@dataclass(frozen=True, slots=True)
class AveragedRange:
    """The mean of ``n`` accepted readings of one anchor; sigma already divided by sqrt(n)."""

    anchor_id: int
    range_m: float
    sigma_m: float
    n: int


class RangeAverager:
    """Per anchor, average the first N accepted readings (thesis 2.6.1 item 1).

    ``add`` returns an :class:`AveragedRange` when an anchor's N-th accepted reading
    arrives, then that anchor starts a new batch; rejected readings are ignored. With
    ``policy.averaging_n == 0`` every accepted reading passes straight through (n = 1).
    """

    def __init__(self, policy: RangePolicy) -> None:
        self.policy = policy
        self._n = max(1, policy.averaging_n)
        self._ranges: dict[int, list[float]] = {}
        self._variances: dict[int, list[float]] = {}

    def add(self, assessment: RangeAssessment) -> AveragedRange | None:
        if not assessment.accepted:
            return None
        aid = assessment.anchor_id
        rs = self._ranges.setdefault(aid, [])
        vs = self._variances.setdefault(aid, [])
        rs.append(assessment.range_m)
        vs.append(assessment.sigma_m**2)
        if len(rs) < self._n:
            return None
        n = len(rs)
        mean_m = math.fsum(rs) / n  # r_avg = (1/n) sum r_k
        sigma_m = math.sqrt(math.fsum(vs) / n) / math.sqrt(n)  # rms(sigma_k) / sqrt(n)
        del self._ranges[aid], self._variances[aid]
        return AveragedRange(aid, mean_m, sigma_m, n)

    def pending(self, anchor_id: int) -> int:
        """Accepted readings of this anchor waiting for the batch to fill."""
        return len(self._ranges.get(anchor_id, ()))

    def reset(self, anchor_id: int | None = None) -> None:
        """Drop pending readings (of one anchor, or all): e.g. after the rover moved."""
        if anchor_id is None:
            self._ranges.clear()
            self._variances.clear()
        else:
            self._ranges.pop(anchor_id, None)
            self._variances.pop(anchor_id, None)


@dataclass(frozen=True, slots=True)
class HorizontalRange:
    """A 3-D range projected on the rover's plane; ``clamped`` when r < |dz| gave 0."""

    range_m: float
    sigma_m: float
    clamped: bool


def horizontal_range_m(range_m: float, dz_m: float) -> float:
    """h = sqrt(r^2 - dz^2); 0.0 when r < |dz| (see :func:`horizontal_range` for the flag)."""
    h2 = range_m * range_m - dz_m * dz_m
    return math.sqrt(h2) if h2 > 0.0 else 0.0


def horizontal_range(range_m: float, dz_m: float, sigma_m: float) -> HorizontalRange:
    """Horizontal range and its sigma from a 3-D range r +- sigma and a vertical offset dz.

        h = sqrt(r^2 - dz^2)                                   (clamped to 0 if r < |dz|)
        sigma_h = sigma * r / max(h, sqrt(r * sigma / 2))      (dh/dr = r / h, bounded)
    """
    if not (math.isfinite(range_m) and range_m >= 0.0):
        raise ValueError(f"range_m must be finite and >= 0; got {range_m}")
    if not (math.isfinite(sigma_m) and sigma_m > 0.0):
        raise ValueError(f"sigma_m must be finite and > 0; got {sigma_m}")
    clamped = range_m < abs(dz_m)
    h = horizontal_range_m(range_m, dz_m)
    floor = math.sqrt(max(range_m, sigma_m) * sigma_m / 2.0)
    sigma_h = sigma_m * max(range_m, sigma_m) / max(h, floor)
    return HorizontalRange(h, sigma_h, clamped)
