"""Tracking benchmark: thesis mode vs our mode on the same simulated missions.

Prints one table, then the bars as PASS/FAIL (exit status 1 if any bar fails).

    .venv/bin/python bench/tracking.py            # 10 seeds (~30 s on one free core)
    .venv/bin/python bench/tracking.py --quick    # 3 seeds

Scenario (``rover_tui.nav.tracking_sim``, one per seed): the default site (thesis anchors
(-2300, 0), (2300, 0), (0, 3984) mm at 1.0 m, rover antenna 0.25 m), a 1 m square
driven at 7 cm/s with 90 deg left turns in place at 30 deg/s and 1 s pauses, after 2 s at
rest. Ranges round robin at 113 Hz (PII 5), sigma 23 mm, 3-D, 5 ms from measurement to
arrival; IMU yaw at 100 Hz, sigma 1 deg, a 4 deg offset to the site frame drifting
0.5 deg/min; the rover is placed with a seeded N(0, 2 deg) heading error against the
mission's start heading, which both modes are given.

* Thesis mode (``kf_thesis.ThesisPipeline``): per anchor the first 6 readings averaged,
  one LLS fix per 18 ranges, the thesis's CV Kalman filter (Q = 0.1 I per step,
  R = diag(16, 100) cm^2, P0 = diag(160000, 160000, 49, 49)). Its estimate is
  extrapolated to the evaluation time (``estimate(now)``), which is kinder than the
  thesis's own loop (it used the last posterior: the "held" row).
* Our mode (``ekf.RangeEkf``): every range, IMU yaw and wheel commands, initialised from
  the first 3 ranges' multilateration fix; estimate extrapolated to the evaluation time.

Errors are horizontal position errors against the truth every 50 ms from t = 2.5 s to the
end, in arrival order (an estimate at t uses only what has arrived by t). RMSE is over
the whole mission; "driving" is while the truth moves, "turning" while it turns in place,
"standing" the rest. Times are wall-clock per call (``time.perf_counter_ns``), on a shared
machine: they are noisy, medians are quoted.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import filterpy

from rover_tui.nav import tracking_sim as ts
from rover_tui.nav.ekf import RangeEkf
from rover_tui.nav.kf_thesis import ThesisPipeline
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.trilateration import locate_on_site

FloatArray = NDArray[np.float64]

EVAL_DT_S = 0.05
EVAL_START_S = 2.5
PLACEMENT_SIGMA_RAD = math.radians(2.0)
IMU_OFFSET_RAD = math.radians(4.0)
RANGE_HZ = 113.0
IMU_HZ = 100.0

BAR_RMSE_M = 0.010
BAR_RATIO = 2.0
BAR_UPDATE_US = 50.0
BAR_CPU_PCT = 1.0


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{cpu}, {os.cpu_count()} cores, load {load:.2f}; Python {platform.python_version()},"
        f" numpy {np.__version__}, filterpy {filterpy.__version__},"
        f" {platform.system()} {platform.release()}"
    )


@dataclass(frozen=True)
class SeedResult:
    seed: int
    thesis_rmse_m: float
    thesis_held_rmse_m: float
    thesis_fix_rmse_m: float  # the averaged LLS fixes alone, at their own times
    ours_rmse_m: float
    ours_driving_m: float
    ours_turning_m: float
    ours_standing_m: float
    thesis_driving_m: float
    thesis_turning_m: float
    thesis_standing_m: float
    ours_max_m: float
    thesis_max_m: float
    fix_interval_s: float
    fix_age_s: float
    ours_update_ns: FloatArray
    thesis_update_ns: FloatArray
    thesis_per_range_ns: FloatArray
    imu_ns: FloatArray
    gated: int
    delta_err_deg: float
    ours_cpu_s: float  # thread CPU time of a replay pass through our filter (all inputs)
    thesis_cpu_s: float  # the same for the thesis chain (ranges)
    duration_s: float
    n_ranges: int


def rms(a: FloatArray) -> float:
    return math.sqrt(float(np.mean(np.square(a)))) if len(a) else float("nan")


def run_seed(seed: int) -> SeedResult:
    rng = np.random.default_rng(1000 + seed)
    placement = float(rng.normal(0.0, PLACEMENT_SIGMA_RAD))
    params = ts.ScenarioParams(start_heading_rad=placement, imu_yaw_offset_rad=IMU_OFFSET_RAD)
    sc = ts.simulate(DEFAULT_SITE, ts.square_mission(side_m=1.0), params, seed=seed)
    mission_heading = 0.0  # what the mission says; the rover is `placement` off it

    thesis = ThesisPipeline(DEFAULT_SITE)
    ekf = RangeEkf(DEFAULT_SITE)
    first: dict[int, float] = {}
    eval_t = np.arange(EVAL_START_S, sc.duration_s, EVAL_DT_S)
    k = 0
    err_t: list[float] = []
    err_th: list[float] = []
    err_held: list[float] = []
    err_ours: list[float] = []
    fix_err: list[float] = []
    fix_t: list[float] = []
    fix_age: list[float] = []
    ours_ns: list[int] = []
    thesis_ns: list[int] = []
    thesis_range_ns: list[int] = []
    imu_ns: list[int] = []
    gated = 0
    first_fix = (0.0, 0.0, 0.0)
    clock = time.perf_counter_ns

    def evaluate_until(t_s: float) -> None:
        nonlocal k
        while k < len(eval_t) and eval_t[k] <= t_s:
            te = float(eval_t[k])
            k += 1
            if not ekf.initialized or thesis.tracker.t_s is None:
                continue
            x, y, _ = sc.truth.pose_at(te)
            e_th = thesis.estimate(te)
            e_held = thesis.tracker.estimate_held()
            e_ours = ekf.estimate(te)
            err_t.append(te)
            err_th.append(math.hypot(e_th.x_m - float(x), e_th.y_m - float(y)))
            err_held.append(math.hypot(e_held.x_m - float(x), e_held.y_m - float(y)))
            err_ours.append(math.hypot(e_ours.x_m - float(x), e_ours.y_m - float(y)))

    for ev in ts.events(sc):
        evaluate_until(ev.arrival_s)
        if ev.kind is ts.EventKind.WHEELS:
            ekf.set_wheels(ev.t_s, ev.wheels)
        elif ev.kind is ts.EventKind.IMU:
            t0 = clock()
            ekf.add_imu_yaw(ev.t_s, ev.value)
            imu_ns.append(clock() - t0)
        else:
            # Thesis mode: no timestamps, a reading is used when it arrives.
            n_fix = thesis.tracker.fixes
            t0 = clock()
            fix = thesis.add_range(ev.arrival_s, ev.anchor_id, ev.value)
            thesis_range_ns.append(clock() - t0)
            if fix is not None and thesis.tracker.fixes > n_fix:
                x, y, _ = sc.truth.pose_at(fix.t_s)
                fix_err.append(
                    math.hypot(float(fix.fix.position[0] - x), float(fix.fix.position[1] - y))
                )
                fix_t.append(fix.t_s)
                fix_age.append(fix.age_s)
            # Our mode.
            if not ekf.initialized:
                first[ev.anchor_id] = ev.value
                if len(first) == len(DEFAULT_SITE.anchors):
                    f = locate_on_site(DEFAULT_SITE, first)
                    first_fix = (ev.t_s, float(f.position[0]), float(f.position[1]))
                    ekf.initialize_from_fix(ev.t_s, f, heading_rad=mission_heading)
                continue
            t0 = clock()
            v = ekf.update_range(ev.t_s, ev.anchor_id, ev.value)
            ours_ns.append(clock() - t0)
            gated += not v.accepted
    evaluate_until(math.inf)

    # The thesis filter's own step (predict + update), timed apart from the averaging.
    thesis_ns = time_thesis_filter(fix_t)
    ours_cpu_s, thesis_cpu_s = cpu_pass(sc, ekf_init=first_fix)

    t = np.array(err_t)
    speed = np.abs(sc.truth.speed_at(t))
    rate = np.abs(sc.truth.yaw_rate_at(t))
    driving = speed > 1e-3
    turning = ~driving & (rate > math.radians(1.0))
    standing = ~driving & ~turning
    th, ours, held = np.array(err_th), np.array(err_ours), np.array(err_held)
    true_offset = float(sc.imu.true_offset_rad[-1])
    return SeedResult(
        seed=seed,
        thesis_rmse_m=rms(th),
        thesis_held_rmse_m=rms(held),
        thesis_fix_rmse_m=rms(np.array(fix_err)),
        ours_rmse_m=rms(ours),
        ours_driving_m=rms(ours[driving]),
        ours_turning_m=rms(ours[turning]),
        ours_standing_m=rms(ours[standing]),
        thesis_driving_m=rms(th[driving]),
        thesis_turning_m=rms(th[turning]),
        thesis_standing_m=rms(th[standing]),
        ours_max_m=float(ours.max()),
        thesis_max_m=float(th.max()),
        fix_interval_s=float(np.median(np.diff(fix_t))),
        fix_age_s=float(np.median(fix_age)),
        ours_update_ns=np.array(ours_ns, dtype=np.float64),
        thesis_update_ns=np.array(thesis_ns, dtype=np.float64),
        thesis_per_range_ns=np.array(thesis_range_ns, dtype=np.float64),
        imu_ns=np.array(imu_ns, dtype=np.float64),
        gated=gated,
        delta_err_deg=math.degrees(math.remainder(float(ekf.x[3]) - true_offset, math.tau)),
        ours_cpu_s=ours_cpu_s,
        thesis_cpu_s=thesis_cpu_s,
        duration_s=sc.duration_s,
        n_ranges=len(sc.ranges.t_s),
    )


def cpu_pass(sc: ts.Scenario, ekf_init: tuple[float, float, float]) -> tuple[float, float]:
    """Thread CPU time (s) of feeding every input of ``sc`` to each mode, nothing else.

    Thread time excludes the time other processes take the core from us, so on a shared
    machine this is the honest "% of a core" (caches shared with others still slow it).
    """
    evs = ts.events(sc)
    t_init, x0, y0 = ekf_init
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.set_wheels(0.0, sc.wheels[0][1])
    ekf.initialize(t_init, x0, y0, heading_rad=0.0)
    range_kind, imu_kind = ts.EventKind.RANGE, ts.EventKind.IMU
    t0 = time.thread_time_ns()
    for ev in evs:
        if ev.kind is range_kind:
            if ev.t_s > t_init:
                ekf.update_range(ev.t_s, ev.anchor_id, ev.value)
        elif ev.kind is imu_kind:
            ekf.add_imu_yaw(ev.t_s, ev.value)
        else:
            ekf.set_wheels(ev.t_s, ev.wheels)
    ours = (time.thread_time_ns() - t0) * 1e-9
    thesis = ThesisPipeline(DEFAULT_SITE)
    t0 = time.thread_time_ns()
    for ev in evs:
        if ev.kind is range_kind:
            thesis.add_range(ev.arrival_s, ev.anchor_id, ev.value)
    return ours, (time.thread_time_ns() - t0) * 1e-9


def time_thesis_filter(fix_t: list[float]) -> list[int]:
    """ThesisTracker.update_fix (predict + update) at the run's fix times, timed per call."""
    from rover_tui.nav.kf_thesis import ThesisTracker

    tracker = ThesisTracker()
    out = []
    clock = time.perf_counter_ns
    for t in fix_t:
        t0 = clock()
        tracker.update_fix(t, 0.1, 1.2)
        out.append(clock() - t0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds instead of 10")
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds")
    args = ap.parse_args()
    n = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    cmd = " ".join([Path(sys.executable).name, *sys.argv])
    print(f"$ {cmd}")
    print(f"machine: {machine()}")
    wall = time.perf_counter()
    results = [run_seed(s) for s in range(n)]
    wall = time.perf_counter() - wall

    def med(vals: list[float]) -> float:
        return float(np.median(vals))

    def cm(v: float) -> str:
        return f"{v * 100:.2f}"

    th = [r.thesis_rmse_m for r in results]
    ours = [r.ours_rmse_m for r in results]
    ratios = [r.thesis_rmse_m / r.ours_rmse_m for r in results]
    ours_us = np.concatenate([r.ours_update_ns for r in results]) / 1000.0
    th_us = np.concatenate([r.thesis_update_ns for r in results]) / 1000.0
    th_range_us = np.concatenate([r.thesis_per_range_ns for r in results]) / 1000.0
    imu_us = np.concatenate([r.imu_ns for r in results]) / 1000.0
    mission_s = sum(r.duration_s for r in results)
    cpu_pct = 100.0 * sum(r.ours_cpu_s for r in results) / mission_s
    cpu_th = 100.0 * sum(r.thesis_cpu_s for r in results) / mission_s
    cpu_us_per_range = 1e6 * sum(r.ours_cpu_s for r in results) / sum(r.n_ranges for r in results)

    rows: list[tuple[str, str, str]] = [
        (f"position RMSE, median of {n} seeds (cm)", cm(med(th)), cm(med(ours))),
        ("position RMSE, worst seed (cm)", cm(max(th)), cm(max(ours))),
        (
            "ratio thesis / ours: median, worst seed",
            "",
            f"{med(ratios):.1f}x, {min(ratios):.1f}x",
        ),
        (
            "RMSE driving / turning / standing (cm, median)",
            " / ".join(
                cm(med([getattr(r, f"thesis_{k}_m") for r in results]))
                for k in ("driving", "turning", "standing")
            ),
            " / ".join(
                cm(med([getattr(r, f"ours_{k}_m") for r in results]))
                for k in ("driving", "turning", "standing")
            ),
        ),
        (
            "max error, worst seed (cm)",
            cm(max(r.thesis_max_m for r in results)),
            cm(max(r.ours_max_m for r in results)),
        ),
        (
            "thesis as its loop used it: last posterior, held (cm)",
            cm(med([r.thesis_held_rmse_m for r in results])),
            "",
        ),
        (
            "thesis averaged LLS fixes alone, no KF (cm)",
            cm(med([r.thesis_fix_rmse_m for r in results])),
            "",
        ),
        (
            "update interval / data age when used (s)",
            (
                f"{med([r.fix_interval_s for r in results]):.3f} / "
                f"{med([r.fix_age_s for r in results]):.3f}"
            ),
            f"{1 / RANGE_HZ:.4f} / 0.005",
        ),
        (
            "us per filter update, predict+update, wall: median (p90)",
            f"{np.median(th_us):.1f} ({np.percentile(th_us, 90):.1f})",
            f"{np.median(ours_us):.1f} ({np.percentile(ours_us, 90):.1f})",
        ),
        (
            "us per range, whole chain, wall: median (mean)",
            f"{np.median(th_range_us):.1f} ({np.mean(th_range_us):.1f})",
            f"{np.median(ours_us):.1f} ({np.mean(ours_us):.1f})",
        ),
        (
            "CPU us per range incl. IMU and wheels, thread time",
            f"{1e6 * sum(r.thesis_cpu_s for r in results) / sum(r.n_ranges for r in results):.1f}",
            f"{cpu_us_per_range:.1f}",
        ),
        ("us per IMU sample (buffered only): median", "-", f"{np.median(imu_us):.2f}"),
        (
            "filter CPU at 113 Hz ranges + 100 Hz IMU (% of a core)",
            f"{cpu_th:.2f}",
            f"{cpu_pct:.2f}",
        ),
        (
            "ranges gated (median per run) / yaw offset error (deg, worst)",
            "-",
            (
                f"{med([float(r.gated) for r in results]):.0f} / "
                f"{max(abs(r.delta_err_deg) for r in results):.2f}"
            ),
        ),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows + [("", "thesis mode", "")])
    w2 = max(len(r[2]) for r in rows + [("", "", "our mode")])
    print()
    print(f"{'':{w0}}  {'thesis mode':>{w1}}  {'our mode':>{w2}}")
    for name, a, b in rows:
        print(f"{name:{w0}}  {a:>{w1}}  {b:>{w2}}")
    print()
    print(f"{n} seeds in {wall:.1f} s wall; times are noisy on a shared 2-core machine.")
    per_seed = ", ".join(f"{r.seed}: {cm(r.thesis_rmse_m)}/{cm(r.ours_rmse_m)}" for r in results)
    print(f"per seed RMSE (cm) thesis/ours: {per_seed}")
    print()
    bars = [
        (
            f"our mode RMSE <= {BAR_RMSE_M * 100:.1f} cm (worst seed {cm(max(ours))})",
            max(ours) <= BAR_RMSE_M,
        ),
        (
            f"our mode >= {BAR_RATIO:.0f}x better than thesis mode (worst seed {min(ratios):.1f}x)",
            min(ratios) >= BAR_RATIO,
        ),
        (
            f"one filter update <= {BAR_UPDATE_US:.0f} us (median {np.median(ours_us):.1f} us)",
            float(np.median(ours_us)) <= BAR_UPDATE_US,
        ),
        (
            f"runner filter load <= {BAR_CPU_PCT:.0f} % of a core ({cpu_pct:.2f} %)",
            cpu_pct <= BAR_CPU_PCT,
        ),
    ]
    for text, ok in bars:
        print(f"{'PASS' if ok else 'FAIL'}  {text}")
    return 0 if all(ok for _, ok in bars) else 1


if __name__ == "__main__":
    raise SystemExit(main())
