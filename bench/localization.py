"""Multilateration benchmark: accuracy against the Cramer-Rao bound, time per solve, and
what each method does with a biased anchor. Prints one table, then the bars as PASS/FAIL.

    .venv/bin/python bench/localization.py            # full run, ~20 s on one free core
    .venv/bin/python bench/localization.py --quick    # 10x fewer solves, ~2 s

Scenarios (sigma = 23 mm Gaussian per range, 2-D, a fresh position for every solve):

* default site (thesis anchors (-2300, 0), (2300, 0), (0, 3984) mm), positions uniform
  (a) inside the anchor triangle and (b) over the site boundary, the 6 x 6 m square;
* biased anchor, +300 mm on one range (which anchor cycles through the solves):
  5 anchors (sites/lab-5-anchors.yaml, positions over its boundary): RMSE against the
  bound of the 4 honest anchors; 4 anchors (the lab's four corners); 3 anchors (default
  site, square). For 3 and 4 anchors the liar cannot always be located, so what counts is
  whether a biased fix is flagged ``suspect``. "wrong" is a fix whose error lies outside
  its own 99.9 % error ellipse (Mahalanobis^2 > 13.8 with the reported covariance): a
  confident wrong answer unless flagged.

RMSE/CRLB is sqrt(mean |x_hat - x|^2) / sqrt(mean tr CRLB(x)) over the same positions.
Times are wall-clock per ``Locator.locate`` call (anchors precomputed), including input
checks and building the result; they are noisy on a shared machine.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rover_tui.nav.site import DEFAULT_SITE, Site, load_site
from rover_tui.nav.trilateration import LocateResult, Locator, crlb

SIGMA_M = 0.023
BIAS_M = 0.300
MAHAL_999 = 13.8155  # chi-square 2 dof, 99.9 %
ALL_METHODS = ("lls", "ml", "gc", "centroid", "robust", "auto")
LAB = Path(__file__).resolve().parents[1] / "sites" / "lab-5-anchors.yaml"

FloatArray = NDArray[np.float64]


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
        f" numpy {np.__version__}, {platform.system()} {platform.release()}"
    )


def in_triangle(p: FloatArray, tri: FloatArray) -> bool:
    def side(a: FloatArray, b: FloatArray) -> float:
        return float((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]))

    s = [side(tri[i], tri[(i + 1) % 3]) for i in range(3)]
    return all(v > 0 for v in s) or all(v < 0 for v in s)


def sample(rng: np.random.Generator, n: int, inside: Callable[[FloatArray], bool],
           lo: FloatArray, hi: FloatArray) -> FloatArray:
    out: list[FloatArray] = []
    while len(out) < n:
        p = rng.uniform(lo, hi)
        if inside(p):
            out.append(p)
    return np.array(out)


def site_box(site: Site) -> tuple[FloatArray, FloatArray]:
    b = np.array(site.boundary_m)
    return b.min(axis=0), b.max(axis=0)


@dataclass
class Row:
    scenario: str
    method: str
    rmse_mm: float
    ratio: float
    us: float
    suspect_pct: float
    note: str = ""


def noisy(d: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Ranges with Gaussian noise; a radio never reports a negative range (u32 mm)."""
    return np.maximum(d + rng.normal(0.0, SIGMA_M, d.shape), 0.0)


def solve_all(loc: Locator, ranges: FloatArray, method: str) -> tuple[list[LocateResult], float]:
    t0 = time.perf_counter()
    res = [loc.locate(r, None, method) for r in ranges]
    return res, (time.perf_counter() - t0) / len(ranges) * 1e6


def stats(res: list[LocateResult], truth: FloatArray, crlb_tr: FloatArray) -> tuple[float, float]:
    err2 = np.array([float(np.sum((r.position - t) ** 2)) for r, t in zip(res, truth)])
    rmse = math.sqrt(float(err2.mean()))
    return rmse, rmse / math.sqrt(float(crlb_tr.mean()))


def mahalanobis2(res: LocateResult, truth: FloatArray) -> float:
    e = res.position - truth
    return float(e @ np.linalg.solve(res.covariance, e))


def honest_scenario(name: str, anchors: FloatArray, truth: FloatArray,
                    rng: np.random.Generator, methods: tuple[str, ...]) -> list[Row]:
    loc = Locator(anchors)
    d = np.linalg.norm(truth[:, None, :] - anchors[None, :, :], axis=2)
    ranges = noisy(d, rng)
    tr = np.array([np.trace(crlb(anchors, p, SIGMA_M)) for p in truth])
    rows = []
    for m in methods:
        res, us = solve_all(loc, ranges, m)
        rmse, ratio = stats(res, truth, tr)
        sus = 100.0 * float(np.mean([r.suspect for r in res]))
        rows.append(Row(name, m, rmse * 1000, ratio, us, sus))
    return rows


def biased_scenario(name: str, anchors: FloatArray, truth: FloatArray,
                    rng: np.random.Generator, methods: tuple[str, ...]
                    ) -> tuple[list[Row], dict[str, dict[str, float]]]:
    n = len(anchors)
    loc = Locator(anchors)
    liar = np.arange(len(truth)) % n
    d = np.linalg.norm(truth[:, None, :] - anchors[None, :, :], axis=2)
    ranges = noisy(d, rng)
    ranges[np.arange(len(truth)), liar] += BIAS_M
    # The bound of the honest anchors: what a solver that knew the liar could reach. Two
    # honest anchors (of 3) give no redundancy, so there the all-anchor bound is used.
    tr = np.array([
        np.trace(crlb(np.delete(anchors, k, axis=0) if n >= 4 else anchors, p, SIGMA_M))
        for p, k in zip(truth, liar)
    ])
    rows, extra = [], {}
    for m in methods:
        res, us = solve_all(loc, ranges, m)
        rmse, ratio = stats(res, truth, tr)
        sus = np.array([r.suspect for r in res])
        wrong = np.array([mahalanobis2(r, t) > MAHAL_999 for r, t in zip(res, truth)])
        removed = np.array(["outlier_removed" in r.flags for r in res])
        right = np.array([
            "outlier_removed" in r.flags and int(k) not in r.anchors_used
            for r, k in zip(res, liar)
        ])
        caught = float(np.mean(sus[wrong])) if wrong.any() else 1.0
        info = {
            "suspect": float(sus.mean()),
            "wrong": float(wrong.mean()),
            "wrong_unflagged": float(np.mean(wrong & ~sus)),
            "wrong_caught": caught,
            "removed": float(removed.mean()),
            "removed_right": float(right.mean()),
        }
        extra[m] = info
        if n >= 5 or m == "robust" and removed.any():
            note = f"liar dropped {100 * info['removed_right']:.1f} %"
            if info["removed"] > info["removed_right"]:
                note += f", wrong one {100 * (info['removed'] - info['removed_right']):.1f} %"
        else:
            note = ""
        note += (", " if note else "") + (
            f"wrong {100 * info['wrong']:.1f} %, of them flagged {100 * caught:.1f} %"
        )
        rows.append(Row(name, m, rmse * 1000, ratio, us, 100.0 * info["suspect"], note))
    return rows, extra


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="10x fewer solves (1000 per row)")
    args = ap.parse_args(argv)
    n = 1000 if args.quick else 10000
    rng = np.random.default_rng(0)
    anchors3 = DEFAULT_SITE.positions_m(2)
    lab = load_site(LAB)
    anchors5 = lab.positions_m(2)
    anchors4 = anchors5[:4]  # the four corners

    lo, hi = site_box(DEFAULT_SITE)
    tri_pts = sample(rng, n, lambda p: in_triangle(p, anchors3), anchors3.min(0), anchors3.max(0))
    sq_pts = sample(rng, n, lambda p: DEFAULT_SITE.contains(float(p[0]), float(p[1])), lo, hi)
    llo, lhi = site_box(lab)
    lab_pts = sample(rng, n, lambda p: lab.contains(float(p[0]), float(p[1])), llo, lhi)

    t_start = time.perf_counter()
    rows: list[Row] = []
    rows += honest_scenario("(a) triangle, 3 anchors", anchors3, tri_pts, rng, ALL_METHODS)
    rows += honest_scenario("(b) 6x6 m square, 3 anchors", anchors3, sq_pts, rng, ALL_METHODS)
    rows += honest_scenario("(c0) lab, 5 anchors, honest", anchors5, lab_pts, rng,
                            ("ml", "robust"))
    r5, _ = biased_scenario("(c) lab, 5 anchors, one +300 mm", anchors5, lab_pts, rng,
                             ("ml", "robust", "auto"))
    rows += r5
    rows += honest_scenario("(d0) lab corners, 4 anchors, honest", anchors4, lab_pts, rng,
                            ("ml", "robust"))
    r4, x4 = biased_scenario("(d) lab corners, 4 anchors, one +300 mm", anchors4, lab_pts,
                             rng, ("ml", "robust"))
    rows += r4
    r3, x3 = biased_scenario("(e) 6x6 m square, 3 anchors, one +300 mm", anchors3, sq_pts,
                             rng, ("ml", "robust"))
    rows += r3
    elapsed = time.perf_counter() - t_start

    print(f"Multilateration benchmark: sigma = {SIGMA_M * 1000:.0f} mm, {n} solves per row,"
          f" seed 0{' (--quick)' if args.quick else ''}")
    print(f"Machine: {machine()}")
    print("Times are noisy: other engineers share this machine's 2 cores.")
    head = (f"{'scenario':<42} {'method':<9} {'RMSE mm':>8} {'RMSE/CRLB':>9} {'us/solve':>9}"
            f" {'suspect %':>9}  notes")
    print(head)
    print("-" * (len(head) + 40))
    last = ""
    for row in rows:
        label = row.scenario if row.scenario != last else ""
        last = row.scenario
        print(f"{label:<42} {row.method:<9} {row.rmse_mm:8.1f} {row.ratio:9.3f} {row.us:9.1f}"
              f" {row.suspect_pct:9.1f}  {row.note}")
    print("-" * (len(head) + 40))
    print("(c), (d): RMSE/CRLB against the bound of the honest anchors only; (e) against the"
          " all-anchor bound (two honest anchors have no redundancy).")

    def ratio(scn: str, m: str) -> float:
        return next(r.ratio for r in rows if r.scenario.startswith(scn) and r.method == m)

    ml_a, rob_c = ratio("(a)", "ml"), ratio("(c)", "robust")
    bars = [
        (f"ml within 5 % of the CRLB inside the triangle: {ml_a:.3f} <= 1.05", ml_a <= 1.05),
        (
            f"robust, 5 anchors, one +300 mm: {rob_c:.3f} <= 1.5 x the 4 honest anchors' CRLB",
            rob_c <= 1.5,
        ),
    ]
    for label, extra in (("4 anchors", x4), ("3 anchors", x3)):
        info = extra["robust"]
        text = (
            f"{label} with a liar: {100 * info['wrong_caught']:.1f} % of the wrong fixes"
            f" flagged suspect (>= 90 %); suspect in {100 * info['suspect']:.1f} % of all"
            f" solves; wrong and unflagged {100 * info['wrong_unflagged']:.1f} %"
        )
        bars.append((text, info["wrong_caught"] >= 0.90))
    for label, ok in bars:
        print(f"{'PASS' if ok else 'FAIL'}  {label}")
    print(f"({elapsed:.1f} s)")
    return 0 if all(ok for _, ok in bars) else 1


if __name__ == "__main__":
    raise SystemExit(main())
