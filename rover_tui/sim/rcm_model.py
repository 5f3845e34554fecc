"""What a P410 measures in one conversation: PRM, CRE, FRE, their errors, flags and signal.

Kept apart from ``rcm_device`` (the protocol state machine) so the physics can be read and
tested on its own. Inputs are the true 3-D antenna distance and the time; outputs are the
integer fields of a RANGE_INFO (protocols §1.4).

Model (thesis 2.6.1; "plausible" where the thesis gives no number)
------------------------------------------------------------------
* PRM = true + anchor bias + NLOS bias + N(0, sigma), sigma = ``range_sigma_mm`` (23 mm,
  item 1) or the episode's ``sigma_mm`` under NLOS. PRM error estimate = sigma * (1 +
  0.1 N), never 0 (a look-up by pulse features, item 8).
* LED flags, both sides alike: LOS 0x08, or NLOS 0x10 during an episode; saturated 0x01
  when LOS and closer than 4.9 m ("saturation occurs even at the lowest transmit gain ...
  within 16 feet", item 9); SNR too low 0x04 below 12 dB.
* CRE (signal strength recalibrated by PRM, item 9): mean = PRM's mean (x 1.3 under NLOS,
  the attenuated pulse reads long), sigma = 10 % of the range growing to 30 % at 100 m,
  doubled when saturated; its error estimate is that fraction of the range.
* FRE: an alpha-beta filter (range, range rate) per responder over the PRMs, like the
  radio's own two-state Kalman filter (item 10). Its error estimate is the RMS of recent
  innovations in excess of what the PRM error explains: 0 when the filter is consistent,
  which is about half the conversations in clean LOS and fewer when saturated (the thesis
  accepted only FRE error 0 and saw "most measurements being rejected" in a saturated
  room). FRV is the filter's rate; its error the alpha-beta rate noise.
* vPeak ~ 28000 / range_m (0x3825 = 14373 at 2.035 m in the thesis capture) x 0.4 dB per
  TX gain step below 63, -8 dB under NLOS; noise ~ 250 counts; SNR = 20 log10(vPeak/noise).
* coarseTOFInBins: PRM x 12752 / 2035 (the thesis capture's ratio; the bin size is not
  documented).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from rover_tui.nav.site import Site
from rover_tui.sim.config import PII_MAX_RANGE_M, NlosEpisode, SimConfig
from rover_tui.sim.noise import NoiseBank

LED_SATURATED = 0x01
LED_SNR_LOW = 0x04
LED_LOS = 0x08
LED_NLOS = 0x10
SATURATION_RANGE_M = 4.9  # thesis 2.6.1 item 9 (16 ft)
SNR_LOW_DB = 12.0
VPEAK_AT_1M = 28000.0
NOISE_COUNTS = 250.0
NLOS_ATTENUATION_DB = 8.0
NLOS_CRE_FACTOR = 1.3
GAIN_DB_PER_STEP = 0.4
TOF_BINS_PER_MM = 12752 / 2035  # thesis RANGE_INFO capture (0x31D0 bins at 2035 mm)
_SNR_LOW_RATIO = 10.0 ** (SNR_LOW_DB / 20.0)

# Alpha-beta FRE filter (per update) and its innovation-variance smoothing.
FRE_ALPHA = 0.3
FRE_BETA = 0.05
FRE_LAMBDA = 0.25
FRE_RESET_S = 2.0  # a gap longer than this restarts the filter
FRE_CONSISTENT = 1.15  # innovation RMS / PRM error of a consistent filter
FRE_SATURATED = 0.9  # saturated pulses: the margin shrinks, fewer zeros
# Rate noise of an alpha-beta filter per unit measurement noise, times 1/dt.
FRE_RATE_GAIN = math.sqrt(2 * FRE_BETA**2 / (FRE_ALPHA * (4 - 2 * FRE_ALPHA - FRE_BETA)))


class Reading(NamedTuple):
    """The measured fields of a successful RANGE_INFO (protocols §1.4 units)."""

    prm_mm: int
    cre_mm: int
    fre_mm: int
    prm_err_mm: int
    cre_err_mm: int
    fre_err_mm: int
    frv_mm_s: int
    frv_err_mm_s: int
    led_flags: int
    noise: int
    vpeak: int
    coarse_tof_bins: int


@dataclass(slots=True)
class _Fre:
    r_mm: float
    v_mm_s: float
    t_s: float
    var_mm2: float
    updates: int


_U16_MAX = 0xFFFF
_U32_MAX = 0xFFFF_FFFF
_new_tuple = tuple.__new__  # NamedTuple construction without its Python-level __new__


def _u16(v: float) -> int:
    return 0 if v < 0 else 0xFFFF if v > 0xFFFF else round(v)


def _u32(v: float) -> int:
    return 0 if v < 0 else 0xFFFF_FFFF if v > 0xFFFF_FFFF else round(v)


def _i16(v: float) -> int:
    return -0x8000 if v < -0x8000 else 0x7FFF if v > 0x7FFF else round(v)


class RangeModel:
    """Measurements of one requester radio against the site's anchors."""

    def __init__(self, config: SimConfig, site: Site, bank: NoiseBank) -> None:
        self._config = config
        self._anchors = {a.id: (a.x_m, a.y_m, a.z_m) for a in site.anchors}
        self._antenna_h_m = site.rover_antenna_height_m
        self._episodes: dict[int, tuple[NlosEpisode, ...]] = {}
        for e in config.nlos:
            self._episodes[e.anchor] = self._episodes.get(e.anchor, ()) + (e,)
        self._prm = bank.stream("rcm.prm")
        self._err = bank.stream("rcm.error_estimates")
        self._cre = bank.stream("rcm.cre")
        self._signal = bank.stream("rcm.signal")
        self._drop = bank.stream("rcm.dropout")
        self._fre: dict[int, _Fre] = {}
        self._sigma_mm = config.range_sigma_mm
        self._bias = dict(config.range_bias_mm)
        self._attenuation: dict[tuple[int, bool], float] = {}  # (tx gain, LOS) -> vPeak factor

    def reset(self) -> None:
        """Power loss: the on-board filters start again."""
        self._fre.clear()

    def true_range_m(self, anchor_id: int, x_m: float, y_m: float) -> float:
        """3-D distance between antenna phase centres (thesis 2.6.1 item 4)."""
        ax, ay, az = self._anchors[anchor_id]
        dz = az - self._antenna_h_m
        return math.sqrt((ax - x_m) ** 2 + (ay - y_m) ** 2 + dz * dz)

    def nlos_at(self, anchor_id: int, t_s: float) -> NlosEpisode | None:
        for e in self._episodes.get(anchor_id, ()):
            if e.from_s <= t_s < e.to_s:
                return e
        return None

    def in_reach(self, range_m: float, pii: int) -> bool:
        return range_m <= PII_MAX_RANGE_M[pii]

    def dropped(self) -> bool:
        """Draw whether this conversation gets no response (``range_dropout``)."""
        p = self._config.range_dropout
        return p > 0.0 and self._drop.uniform() < p

    def measure_from(self, anchor_id: int, x_m: float, y_m: float, t_s: float, pii: int,
                     tx_gain: int) -> Reading | None:
        """``measure`` for the rover antenna at (x, y); None when beyond the PII's reach."""
        ax, ay, az = self._anchors[anchor_id]
        dz = az - self._antenna_h_m
        range_m = math.sqrt((ax - x_m) ** 2 + (ay - y_m) ** 2 + dz * dz)  # true_range_m
        if not range_m <= PII_MAX_RANGE_M[pii]:  # not in_reach
            return None
        return self.measure(anchor_id, range_m, t_s, tx_gain)

    def measure(self, anchor_id: int, range_m: float, t_s: float, tx_gain: int) -> Reading:
        """The fields of a successful conversation at ``t_s`` with true range ``range_m``."""
        # Hot (once per range): the clamps of _u16 / _u32 are written inline; the values
        # and the order of the draws are those of the model in the module docstring.
        ep = self.nlos_at(anchor_id, t_s) if anchor_id in self._episodes else None
        r_mm = range_m * 1000.0
        if ep is None:
            sigma, extra = self._sigma_mm, 0.0
        else:
            sigma, extra = ep.sigma_mm, ep.bias_mm
        mean_mm = r_mm + self._bias.get(anchor_id, 0.0) + extra
        normal_err = self._err.normal
        v = mean_mm + sigma * self._prm.normal()
        prm = 0 if v < 0 else _U32_MAX if v > _U32_MAX else round(v)
        v = sigma * (1.0 + 0.1 * normal_err())
        prm_err = 1 if v < 1.5 else _U16_MAX if v > _U16_MAX else round(v)  # max(1, _u16(v))
        # Signal: vPeak falls as 1/r; TX gain and NLOS attenuate it.
        att = self._attenuation.get((tx_gain, ep is None))
        if att is None:
            att_db = (63 - tx_gain) * GAIN_DB_PER_STEP + (NLOS_ATTENUATION_DB if ep else 0.0)
            att = self._attenuation[(tx_gain, ep is None)] = 10.0 ** (-att_db / 20.0)
        vpeak = VPEAK_AT_1M / max(0.3, range_m) * att
        signal = self._signal.normal
        vpeak *= 1.0 + 0.05 * signal()
        noise = NOISE_COUNTS + 8.0 * signal()
        vpeak_i = 1 if vpeak < 1.5 else _U16_MAX if vpeak > _U16_MAX else round(vpeak)
        noise_i = 1 if noise < 1.5 else _U16_MAX if noise > _U16_MAX else round(noise)
        saturated = ep is None and range_m < SATURATION_RANGE_M
        led = LED_NLOS if ep else LED_LOS
        if saturated:
            led |= LED_SATURATED
        if vpeak_i < noise_i * _SNR_LOW_RATIO:  # 20 log10(vpeak / noise) < SNR_LOW_DB
            led |= LED_SNR_LOW
        # CRE: coarse, recalibrated by PRM.
        frac = 0.1 + 0.2 * (range_m / 100.0 if range_m < 100.0 else 1.0)
        cre_sigma = frac * r_mm * (2.0 if saturated else 1.0)
        cre_mean = mean_mm * (NLOS_CRE_FACTOR if ep else 1.0)
        v = cre_mean + cre_sigma * self._cre.normal()
        cre = 0 if v < 0 else _U32_MAX if v > _U32_MAX else round(v)
        v = frac * r_mm * (1.0 + 0.1 * normal_err())
        cre_err = 1 if v < 1.5 else _U16_MAX if v > _U16_MAX else round(v)
        fre, fre_err, frv, frv_err = self._filter(anchor_id, prm, prm_err, t_s, saturated)
        tof = round(prm * TOF_BINS_PER_MM)
        return _new_tuple(Reading, (prm, cre, fre, prm_err, cre_err, fre_err, frv, frv_err, led,
                                    noise_i, vpeak_i, min(tof, 2147483647)))

    def _filter(self, anchor_id: int, prm: int, prm_err: int, t_s: float,
                saturated: bool) -> tuple[int, int, int, int]:
        f = self._fre.get(anchor_id)
        if f is None or t_s - f.t_s > FRE_RESET_S or t_s <= f.t_s:
            self._fre[anchor_id] = _Fre(float(prm), 0.0, t_s, float(prm_err) ** 2 * 4.0, 1)
            return prm, _u16(2.0 * prm_err), 0, 500
        dt = t_s - f.t_s
        predicted = f.r_mm + f.v_mm_s * dt
        innov = prm - predicted
        f.r_mm = r = predicted + FRE_ALPHA * innov
        f.v_mm_s = v = f.v_mm_s + FRE_BETA * innov / dt
        f.var_mm2 = var = f.var_mm2 + FRE_LAMBDA * (innov * innov - f.var_mm2)
        f.t_s = t_s
        f.updates = updates = f.updates + 1
        rms = math.sqrt(var)
        margin = FRE_CONSISTENT * (FRE_SATURATED if saturated else 1.0)
        # the clamps of _u16 / _u32 / _i16, inline (once per range)
        e = max(0.0, rms - margin * prm_err) if updates >= 4 else rms
        fre_err = 0 if e < 0 else _U16_MAX if e > _U16_MAX else round(e)
        e = FRE_RATE_GAIN * rms / dt
        frv_err = 0 if e < 0 else _U16_MAX if e > _U16_MAX else round(e)
        fre = 0 if r < 0 else _U32_MAX if r > _U32_MAX else round(r)
        frv = -0x8000 if v < -0x8000 else 0x7FFF if v > 0x7FFF else round(v)
        return fre, fre_err, frv, frv_err
