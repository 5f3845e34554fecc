"""The multilateration hot path: plain-float maths for damped Gauss-Newton and the verdict.

This module owns the arithmetic that runs on every fix: the cost, J^T W J and J^T W e at a
point (``_eval``), small packed symmetric matrices, the Levenberg-Marquardt iteration of
``ml`` and ``gc`` (``_gauss_newton``, unrolled for 2-D in ``_gauss_newton_2d``), the
residual / chi-square / information sums of the verdict (``_stats``), and ``gc``'s range
consistency repair. It is separate from ``Locator`` so the maths can be read (and
benchmarked) on its own; ``Locator`` binds these functions as module globals, so the split
adds no indirection on the hot path.
"""

from __future__ import annotations

import math

from rover_tui.nav.trilateration.common import _COST_ROUNDING, ML_MAX_ITER

# --------------------------------------------------------------------------- core maths
#
# The hot path (lls, ml, the chi-square verdict) is plain Python floats over lists: with
# 3-8 anchors a numpy call costs more than the arithmetic it does (~1 us each), and the
# rover's BeagleBone is 10-15x slower than a desktop. Small symmetric matrices are packed
# upper triangles: 2-D (h11, h12, h22), 3-D (h11, h12, h13, h22, h23, h33).

Vec = list[float]
Packed = tuple[float, ...]


def _eval(
    rows: list[tuple[float, ...]], r: Vec, w: Vec, x: Vec, penalty: float
) -> tuple[float, Packed, Vec]:
    """Cost S = sum w_i (1 + penalty [e_i < 0]) e_i^2, J^T W J (packed) and J^T W e at x."""
    cost = 0.0
    if len(x) == 2:
        x0, x1 = x
        h11 = h12 = h22 = g1 = g2 = 0.0
        for (a0, a1), ri, wi in zip(rows, r, w, strict=True):
            d0 = x0 - a0
            d1 = x1 - a1
            d = math.sqrt(d0 * d0 + d1 * d1)
            e = ri - d  # e_i = r_i - |x - a_i|
            if penalty and e < 0.0:
                wi *= 1.0 + penalty
            cost += wi * e * e
            if d > 0.0:
                j0 = d0 / d  # J_i = (x - a_i)^T / d_i
                j1 = d1 / d
                wj0 = wi * j0
                wj1 = wi * j1
                h11 += wj0 * j0
                h12 += wj0 * j1
                h22 += wj1 * j1
                g1 += wj0 * e
                g2 += wj1 * e
        return cost, (h11, h12, h22), [g1, g2]
    x0, x1, x2 = x
    h11 = h12 = h13 = h22 = h23 = h33 = g1 = g2 = g3 = 0.0
    for (a0, a1, a2), ri, wi in zip(rows, r, w, strict=True):
        d0 = x0 - a0
        d1 = x1 - a1
        d2 = x2 - a2
        d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        e = ri - d
        if penalty and e < 0.0:
            wi *= 1.0 + penalty
        cost += wi * e * e
        if d > 0.0:
            j0, j1, j2 = d0 / d, d1 / d, d2 / d
            wj0, wj1, wj2 = wi * j0, wi * j1, wi * j2
            h11 += wj0 * j0
            h12 += wj0 * j1
            h13 += wj0 * j2
            h22 += wj1 * j1
            h23 += wj1 * j2
            h33 += wj2 * j2
            g1 += wj0 * e
            g2 += wj1 * e
            g3 += wj2 * e
    return cost, (h11, h12, h13, h22, h23, h33), [g1, g2, g3]


def _inv_packed(h: Packed, rel_tol: float = 1e-14) -> Packed | None:
    """Inverse of a small SPD matrix (packed), by the adjugate; None when singular."""
    if len(h) == 3:
        a, b, c = h
        det = a * c - b * b
        if not det > rel_tol * a * c or not math.isfinite(det):
            return None
        return (c / det, -b / det, a / det)
    a, b, c, d, e, f = h  # [[a b c] [b d e] [c e f]]
    m11 = d * f - e * e
    m12 = c * e - b * f
    m13 = b * e - c * d
    det = a * m11 + b * m12 + c * m13
    if not det > rel_tol * a * d * f or not math.isfinite(det):
        return None
    return (
        m11 / det,
        m12 / det,
        m13 / det,
        (a * f - c * c) / det,
        (b * c - a * e) / det,
        (a * d - b * b) / det,
    )


def _mul_packed(h: Packed, g: Vec) -> Vec:
    if len(h) == 3:
        return [h[0] * g[0] + h[1] * g[1], h[1] * g[0] + h[2] * g[1]]
    return [
        h[0] * g[0] + h[1] * g[1] + h[2] * g[2],
        h[1] * g[0] + h[3] * g[1] + h[4] * g[2],
        h[2] * g[0] + h[4] * g[1] + h[5] * g[2],
    ]


def _damped(h: Packed, lam: float) -> Packed:
    """J^T W J + lam diag(J^T W J)  (Levenberg-Marquardt, Marquardt's scaling)."""
    if lam == 0.0:
        return h
    f = 1.0 + lam
    if len(h) == 3:
        return (h[0] * f, h[1], h[2] * f)
    return (h[0] * f, h[1], h[2], h[3] * f, h[4], h[5] * f)


def _full(h: Packed) -> list[list[float]]:
    if len(h) == 3:
        return [[h[0], h[1]], [h[1], h[2]]]
    return [[h[0], h[1], h[2]], [h[1], h[3], h[4]], [h[2], h[4], h[5]]]


def _trace(h: Packed) -> float:
    return h[0] + h[2] if len(h) == 3 else h[0] + h[3] + h[5]


def _gauss_newton(
    rows: list[tuple[float, ...]],
    r: Vec,
    w: Vec,
    x0: Vec,
    tol_m: float,
    max_iter: int = ML_MAX_ITER,
    penalty: float = 0.0,
) -> tuple[Vec, int, bool]:
    """Minimise sum w_i (1 + penalty [d_i > r_i]) (r_i - d_i)^2: damped Gauss-Newton.

    Returns (x, iterations, converged). ``penalty`` = 0 is plain weighted NLS (``ml``).
    """
    if len(x0) == 2:
        return _gauss_newton_2d(rows, r, w, x0[0], x0[1], tol_m, max_iter, penalty)
    x = list(x0)
    cost, h, g = _eval(rows, r, w, x, penalty)
    lam = 0.0
    for it in range(1, max_iter + 1):
        while True:
            inv = _inv_packed(_damped(h, lam))
            if inv is not None:
                dx = _mul_packed(inv, g)  # (J^T W J + lam D) dx = J^T W e
                step = math.sqrt(sum(v * v for v in dx))
                xn = [a + b for a, b in zip(x, dx, strict=True)]
                cost_n, h_n, g_n = _eval(rows, r, w, xn, penalty)
                if cost_n <= cost * _COST_ROUNDING or step < tol_m:
                    break  # accept
            lam = max(lam * 10.0, 1e-6)  # singular or uphill: damp harder
            if lam > 1e12:
                return x, it, False
        x, cost, h, g = xn, cost_n, h_n, g_n
        # Converged only on an (almost) undamped step: a heavily damped step is short
        # because of lam, not because x is at the minimum.
        done = step < tol_m and lam < 1e-3
        lam = lam * 0.1 if lam > 1e-9 else 0.0
        if done:
            return x, it, True
    return x, max_iter, False


def _gauss_newton_2d(
    rows: list[tuple[float, ...]],
    r: Vec,
    w: Vec,
    x: float,
    y: float,
    tol_m: float,
    max_iter: int,
    penalty: float,
) -> tuple[Vec, int, bool]:
    """The same iteration as :func:`_gauss_newton`, unrolled for 2-D (the rover's hot path)."""
    cost, (h11, h12, h22), (g1, g2) = _eval(rows, r, w, [x, y], penalty)
    lam = 0.0
    for it in range(1, max_iter + 1):
        while True:
            f = 1.0 + lam
            a = h11 * f  # J^T W J + lam diag(J^T W J)
            c = h22 * f
            det = a * c - h12 * h12
            if det > 1e-14 * a * c:
                sx = (c * g1 - h12 * g2) / det  # Cramer's rule
                sy = (a * g2 - h12 * g1) / det
                step = math.sqrt(sx * sx + sy * sy)
                xn = x + sx
                yn = y + sy
                cost_n, hn, gn = _eval(rows, r, w, [xn, yn], penalty)
                if cost_n <= cost * _COST_ROUNDING or step < tol_m:
                    break  # accept
            lam = max(lam * 10.0, 1e-6)  # singular or uphill: damp harder
            if lam > 1e12:
                return [x, y], it, False
        x, y, cost = xn, yn, cost_n
        h11, h12, h22 = hn
        g1, g2 = gn
        done = step < tol_m and lam < 1e-3  # as in _gauss_newton
        lam = lam * 0.1 if lam > 1e-9 else 0.0
        if done:
            return [x, y], it, True
    return [x, y], max_iter, False


def _stats(
    rows: list[tuple[float, ...]], r: Vec, s: Vec, x: Vec, used: tuple[int, ...] | None
) -> tuple[Vec, float, Packed, Packed]:
    """At x: every residual e_i, and over the used anchors chi2 = sum w_i e_i^2,
    J^T W J and H^T H (packed; H = J, the unit line-of-sight rows)."""
    e_all: Vec = []
    chi2 = 0.0
    if len(x) == 2:
        x0, x1 = x
        i11 = i12 = i22 = g11 = g12 = g22 = 0.0
        for i, ((a0, a1), ri, si) in enumerate(zip(rows, r, s, strict=True)):
            d0 = x0 - a0
            d1 = x1 - a1
            d = math.sqrt(d0 * d0 + d1 * d1)
            e = ri - d  # e_i = r_i - |x - a_i|
            e_all.append(e)
            if used is not None and i not in used:
                continue
            wi = 1.0 / (si * si)
            chi2 += wi * e * e
            if d > 0.0:
                u0 = d0 / d
                u1 = d1 / d
                uu00, uu01, uu11 = u0 * u0, u0 * u1, u1 * u1
                i11 += wi * uu00
                i12 += wi * uu01
                i22 += wi * uu11
                g11 += uu00
                g12 += uu01
                g22 += uu11
        return e_all, chi2, (i11, i12, i22), (g11, g12, g22)
    info = [0.0] * 6
    geo = [0.0] * 6
    for i, (row, ri, si) in enumerate(zip(rows, r, s, strict=True)):
        diff = [xk - ak for xk, ak in zip(x, row, strict=True)]
        d = math.sqrt(sum(v * v for v in diff))
        e = ri - d
        e_all.append(e)
        if used is not None and i not in used:
            continue
        wi = 1.0 / (si * si)
        chi2 += wi * e * e
        if d > 0.0:
            u = [v / d for v in diff]
            k = 0
            for p in range(3):
                for q in range(p, 3):
                    uu = u[p] * u[q]
                    info[k] += wi * uu
                    geo[k] += uu
                    k += 1
    return e_all, chi2, tuple(info), tuple(geo)


def _repair_ranges(
    pairs: list[tuple[int, int, float]], r: Vec, var: Vec, max_sweeps: int = 20
) -> tuple[Vec, bool]:
    """Make every pair of range circles meet: |r_i - r_j| <= D_ij <= r_i + r_j (gc step 1)."""
    r = list(r)
    changed = False
    for _ in range(max_sweeps):
        swept = False
        for i, j, big_d in pairs:
            share_i = var[i] / (var[i] + var[j])  # minimum-variance split of the correction
            tol = 1e-12 * max(1.0, big_d)
            gap = big_d - (r[i] + r[j])  # circles apart: both too short
            if gap > tol:
                r[i] += gap * share_i
                r[j] += gap * (1.0 - share_i)
                swept = True
                continue
            excess = abs(r[i] - r[j]) - big_d  # one circle inside the other
            if excess > tol:
                sign = 1.0 if r[i] > r[j] else -1.0  # shrink the long one, grow the short
                r[i] -= sign * excess * share_i
                r[j] += sign * excess * (1.0 - share_i)
                swept = True
        if not swept:
            break
        changed = True
    return r, changed
