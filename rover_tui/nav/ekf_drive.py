"""What the range EKF's motion model is fed: drive modes, command segments, IMU yaw means.

``RangeEkf`` (``ekf``) buffers wheel commands and IMU yaw samples and consumes them at the
next predict. These pure functions turn those buffers into what one prediction needs: the
drive state after a wheel command changes (mode, speed target, the PWM -> speed gain it
learns), the split of an interval at command changes, the mean IMU yaw direction over an
interval, whether the speed target or a zero-velocity update applies, and the heading
bootstrap's track while the yaw offset is unknown. They hold no state and do no matrix
algebra (that is ``ekf_steps`` / ``ekf_steps_float``); the filter keeps the buffers, and
its ``_propagate`` and ``estimate`` are the only callers. The models are described in the
docstring of ``rover_tui.nav.ekf``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rover_tui.nav.ekf_steps_float import Sym4, Vec4, bootstrap_yaw_offset
from rover_tui.nav.ekf_types import (
    GAIN_LEARN_MIN_S,
    IV,
    IX,
    IY,
    RANDOM_WALK,
    EkfParams,
    FloatArray,
    MotionMode,
    SpeedTarget,
    mean_pct,
    motion_mode,
)
from rover_tui.nav.types import STOP, WheelCommand

STOPPED_TARGET = SpeedTarget(0.0, 0.0)  # relax to standstill


@dataclass(frozen=True, slots=True)
class Drive:
    """What the motion model remembers about the wheels (replaced, never mutated)."""

    command: WheelCommand = STOP
    mode: MotionMode = MotionMode.STOPPED
    since_s: float = 0.0  # when the current mode / speed target began
    target: SpeedTarget = STOPPED_TARGET
    gain_m_s_per_pct: float | None = None  # learnt PWM -> speed
    pct_at_target: float = 0.0


@dataclass(frozen=True, slots=True)
class Bootstrap:
    """Track of one DRIVING segment while delta is unknown."""

    x_m: float
    y_m: float
    sum_cos: float = 0.0
    sum_sin: float = 0.0
    n: int = 0


def switch_drive(
    drive: Drive,
    wheels: WheelCommand,
    t_s: float,
    x: Sequence[float] | FloatArray,
    params: EkfParams,
) -> Drive:
    """The drive state after the command changes to ``wheels`` at ``t_s``."""
    p = params
    mode = motion_mode(wheels)
    pct = mean_pct(wheels)
    gain = drive.gain_m_s_per_pct
    # Leaving (or re-targeting) a settled driving segment: learn m/s per % of PWM.
    if (
        drive.mode is MotionMode.DRIVING
        and drive.pct_at_target != 0.0
        and (t_s - drive.since_s >= GAIN_LEARN_MIN_S)
    ):
        learnt = float(x[IV]) / drive.pct_at_target
        if learnt > 0.0:
            gain = learnt
    # (Drive(...) spelled out rather than dataclasses.replace: this runs at every
    # wheel command change, i.e. every control tick while driving.)
    if mode is not MotionMode.DRIVING:
        if mode is drive.mode:
            return Drive(wheels, mode, drive.since_s, drive.target, gain, drive.pct_at_target)
        return Drive(wheels, mode, t_s, STOPPED_TARGET, gain, 0.0)
    if drive.mode is MotionMode.DRIVING and abs(pct - drive.pct_at_target) <= (
        p.speed_change_fraction * abs(drive.pct_at_target)
    ):
        # a steering tweak, not a new speed
        return Drive(wheels, drive.mode, drive.since_s, drive.target,
                     drive.gain_m_s_per_pct, drive.pct_at_target)
    if gain is None:
        vt = math.copysign(p.nominal_speed_m_s, pct)
        var = p.nominal_speed_std_m_s**2
    else:
        vt = gain * pct
        var = p.learned_speed_std_m_s**2
    return Drive(wheels, mode, t_s, SpeedTarget(vt, var), gain, pct)


def drive_segments(
    wheels_buf: Sequence[tuple[float, WheelCommand]],
    t_from: float,
    t_to: float,
    drive: Drive,
    x: Sequence[float] | FloatArray,
    params: EkfParams,
) -> tuple[list[tuple[float, float, Drive]], Drive]:
    """Split (t_from, t_to] at buffered command changes: [(start, end, drive)], final drive."""
    if not wheels_buf or wheels_buf[0][0] > t_to:
        return [(t_from, t_to, drive)], drive  # the common case: no change in between
    out: list[tuple[float, float, Drive]] = []
    t0 = t_from
    for t_change, cmd in wheels_buf:
        if t_change > t_to:
            break
        if t_change > t0:
            out.append((t0, t_change, drive))
            t0 = t_change
        drive = switch_drive(drive, cmd, t_change, x, params)
    if t_to > t0:
        out.append((t0, t_to, drive))
    return out, drive


def imu_direction(
    imu: Sequence[tuple[float, float]],
    yaw_ref_t: float,
    t_from: float,
    t_to: float,
    ref: float | None,
    extra: tuple[float, float] | None = None,
) -> tuple[tuple[float, float, int], float | None]:
    """Mean of the IMU yaw unit vectors over (t_from, t_to], counting the reference sample
    ``ref`` (the last one at or before t_from) and ``extra``, a sample (t_s, yaw) counted when
    newer than the last in ``imu`` (``yaw_ref_t``, the reference's time, when ``imu`` is empty);
    returns ((c, s, n), the last sample)."""
    c = s = 0.0
    n = 0
    if ref is not None:
        c, s, n = math.cos(ref), math.sin(ref), 1
    for t_smp, yaw in imu:
        if t_smp > t_to:
            break
        if t_smp > t_from:
            c += math.cos(yaw)
            s += math.sin(yaw)
            n += 1
            ref = yaw
    if (
        extra is not None
        and t_from < extra[0] <= t_to
        and extra[0] > (imu[-1][0] if imu else yaw_ref_t)
    ):
        c += math.cos(extra[1])
        s += math.sin(extra[1])
        n += 1
        ref = extra[1]
    if n == 0:
        return (1.0, 0.0, 0), None
    return (c / n, s / n, n), ref


def active_target(drive: Drive, t_s: float, params: EkfParams) -> SpeedTarget:
    if drive.mode is MotionMode.DRIVING and t_s - drive.since_s > params.transition_s:
        return RANDOM_WALK
    return drive.target


def zupt_due(drive: Drive, t_s: float, params: EkfParams) -> bool:
    return (
        drive.mode is not MotionMode.DRIVING
        and t_s - drive.since_s >= params.zupt_settle_s
    )


def bootstrap_step(
    boot: Bootstrap | None,
    drive: Drive,
    x: Vec4,
    P: Sym4,
    dir_imu: tuple[float, float, int],
    params: EkfParams,
) -> tuple[Bootstrap | None, tuple[float, float] | None]:
    """While delta is unknown: set it from one straight DRIVING segment's track.

    Returns (the track to keep, ``(delta_rad, var_rad2)`` once delta is set, else None).
    """
    p = params
    c, s, n = dir_imu
    if drive.mode is not MotionMode.DRIVING:
        return None, None
    if boot is None:
        return Bootstrap(x[IX], x[IY]), None
    b = boot
    b = Bootstrap(b.x_m, b.y_m, b.sum_cos + c * n, b.sum_sin + s * n, b.n + n)
    dx, dy = x[IX] - b.x_m, x[IY] - b.y_m
    dist = math.hypot(dx, dy)
    if dist < p.bootstrap_distance_m or b.n == 0:
        return b, None
    delta = bootstrap_yaw_offset(dx, dy, b.sum_cos, b.sum_sin)
    sigma = max(p.min_bootstrap_std_rad, math.sqrt(2.0 * (P[0] + P[4])) / dist)
    return None, (delta, sigma * sigma)
