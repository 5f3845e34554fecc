"""The thesis's CCA (2.5.4): the centroid of the area common to every range annulus, 2-D.

This module owns the geometry behind ``Locator(..., method="centroid")``: the area where
every |x - a_i| lies in r_i +- ``CCA_K`` s_i is rasterised on a ``CCA_GRID`` square grid
around the ML fix, the window grown until the area no longer touches its edge and then
resampled on the area's bounding box (``_annulus_centroid``). When there is no common area
the thesis takes "the area with the maximum overlap": here the mean over circle pairs of
the intersection point that best agrees with the other ranges (``_pairwise_centroid``).
It is numpy over a grid, off the ``ml`` hot path, so it lives apart from the solver core.
"""

from __future__ import annotations

import math

import numpy as np

from rover_tui.nav.trilateration.common import CCA_GRID, CCA_K, _FloatArray
from rover_tui.nav.trilateration.core import Vec, _eval, _inv_packed


def _max_variance(rows: list[tuple[float, ...]], x: Vec, s: Vec) -> float:
    """Largest eigenvalue of (J^T W J)^-1 at x (2-D): the fix's long semi-axis squared."""
    w = [1.0 / (si * si) for si in s]
    _, h, _ = _eval(rows, [0.0] * len(rows), w, x, 0.0)
    inv = _inv_packed(h)
    if inv is None:
        return 1.0
    a, b, c = inv
    return 0.5 * (a + c) + math.sqrt(0.25 * (a - c) ** 2 + b * b)


def _annulus_centroid(
    anchors: _FloatArray,
    inner: _FloatArray,
    outer: _FloatArray,
    seed: Vec,
    spread_m: float,
    sigma_max_m: float,
) -> Vec | None:
    """Centroid of the area inside every annulus inner_i <= |x - a_i| <= outer_i (CCA).

    None when no grid point lies in every annulus (no common area).
    """
    lin = np.linspace(-1.0, 1.0, CCA_GRID)
    inner2, outer2 = inner * inner, outer * outer
    ax, ay = anchors[:, 0], anchors[:, 1]

    def inside(cx: float, cy: float, hx: float, hy: float) -> _FloatArray:
        px = (cx + hx * lin)[None, :, None] - ax  # (1, G, N)
        py = (cy + hy * lin)[:, None, None] - ay  # (G, 1, N)
        d2 = px * px + py * py
        mask = ((d2 >= inner2) & (d2 <= outer2)).all(axis=-1)  # (G, G)
        iy, ix = np.nonzero(mask)
        return np.stack([cx + hx * lin[ix], cy + hy * lin[iy]], axis=1)

    cx, cy = seed
    half = 3.0 * CCA_K * spread_m + sigma_max_m  # the area is ~ +-CCA_K sigma of the fix
    hx = hy = half
    pts = inside(cx, cy, hx, hy)
    for _ in range(8):
        if len(pts) == 0:
            hx *= 0.25  # smaller than a grid cell, or none at all: look closer
            hy *= 0.25
            if hx < 1e-4:
                return None
        else:
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            edge = 1e-9 * max(1.0, half)
            if not (
                lo[0] <= cx - hx + edge
                or hi[0] >= cx + hx - edge
                or lo[1] <= cy - hy + edge
                or hi[1] >= cy + hy - edge
            ):
                break  # the whole area is inside the window
            hx *= 2.0  # the area reaches the window's edge: widen
            hy *= 2.0
        pts = inside(cx, cy, hx, hy)
    if len(pts) == 0:
        return None
    # Resample on the area's bounding box, one cell of margin, for a finer centroid.
    cell_x, cell_y = 2.0 * hx / (CCA_GRID - 1), 2.0 * hy / (CCA_GRID - 1)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    fine = inside(
        float(lo[0] + hi[0]) / 2.0,
        float(lo[1] + hi[1]) / 2.0,
        float(hi[0] - lo[0]) / 2.0 + cell_x,
        float(hi[1] - lo[1]) / 2.0 + cell_y,
    )
    best = fine if len(fine) >= len(pts) else pts
    out: Vec = best.mean(axis=0).tolist()
    return out


def _pairwise_centroid(anchors: _FloatArray, r: _FloatArray, s: _FloatArray) -> _FloatArray:
    """Mean over circle pairs of their best intersection point (CCA with no common area)."""
    n = len(r)
    points: list[_FloatArray] = []
    for i in range(n):
        for j in range(i + 1, n):
            ai, aj = anchors[i], anchors[j]
            dv = aj - ai
            big_d = math.hypot(float(dv[0]), float(dv[1]))
            if big_d == 0.0:
                continue
            ex = dv / big_d
            ey = np.array([-ex[1], ex[0]])
            # Along the line of centres: r_i^2 - r_j^2 = 2 D t - D^2 (the radical line).
            t = (r[i] ** 2 - r[j] ** 2 + big_d**2) / (2.0 * big_d)
            h2 = r[i] ** 2 - t * t
            if h2 < 0.0:
                # The circles do not meet: the middle of the gap between their rims on the
                # line of centres (apart: between them; nested: beside the smaller one).
                if r[i] + r[j] <= big_d:
                    t = (r[i] + big_d - r[j]) / 2.0
                elif r[i] > r[j]:
                    t = (r[i] + big_d + r[j]) / 2.0
                else:
                    t = (-r[i] + big_d - r[j]) / 2.0
                points.append(ai + t * ex)
                continue
            h = math.sqrt(h2)
            others = [k for k in range(n) if k not in (i, j)]

            def misfit(p: _FloatArray, others: list[int] = others) -> float:
                return float(
                    sum(((np.linalg.norm(p - anchors[k]) - r[k]) / s[k]) ** 2 for k in others)
                )

            points.append(min((ai + t * ex + h * ey, ai + t * ex - h * ey), key=misfit))
    return np.asarray(np.mean(points, axis=0), dtype=np.float64)
