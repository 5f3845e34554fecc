"""Multilateration: a position, its covariance and a consistency verdict from ranges.

This module owns the step from ranges to anchors (metres) to a position fix. It is pure
(arrays in, a frozen :class:`LocateResult` out) so the runner, the thesis-mode Kalman
filter, the simulator and the TUI's placement map share one solver.

Notation: N anchors a_i in R^d (d = 2 or 3), measured ranges r_i with 1-sigma s_i,
weights w_i = 1 / s_i^2, unknown position x, predicted range d_i(x) = |x - a_i|, residual
e_i = r_i - d_i(x). When ``sigmas`` is None every s_i is :data:`DEFAULT_SIGMA_M` = 23 mm,
the P410's LOS precision (thesis 2.6.1 item 1), so covariances and the chi-square test keep
their meaning.

Methods
-------
``lls``, linearised least squares (thesis 2.5.1, 2.5.2; Murphy and Hereman 1995).
    Subtracting the reference anchor k's sphere equation from the others removes |x|^2:

        2 (a_i - a_k)^T x = r_k^2 - r_i^2 + |a_i|^2 - |a_k|^2,   i != k        (A x = b)

    solved by least squares, x = P b. P is computed once per anchor set (``Locator``): from
    the normal equations P = (A^T A)^-1 A^T when cond(A^T A) <= :data:`LLS_COND_MAX`, and
    from a QR factorisation A = QR, P = R^-1 Q^T, otherwise (flag ``ill_conditioned``), as
    the thesis prescribes. The reference is anchor 0; with N = d + 1 the answer (the radical
    centre) does not depend on it. LLS treats the errors of b as equal and independent,
    which they are not (b_i's error is about 2 r_k dr_k - 2 r_i dr_i), so outside the
    anchors' hull it is ~25 % above the Cramer-Rao bound: use it as a start.
``ml``, weighted nonlinear least squares (the maximum-likelihood fix for Gaussian ranges).
    Minimises S(x) = sum_i w_i e_i(x)^2 by Gauss-Newton with Levenberg-Marquardt damping,
    started from ``lls``:

        J_i = (x - a_i)^T / d_i                      (Jacobian of d_i)
        (J^T W J + lam diag(J^T W J)) dx = J^T W e   (LM step; lam = 0 is Gauss-Newton)

    A step that increases S is refused and lam grows x10; an accepted one shrinks lam x10
    (to 0), so the iteration never ends worse than its ``lls`` start. It stops when an
    (almost) undamped step is below 1e-12 m (flag ``not_converged`` after
    :data:`ML_MAX_ITER` iterations). With exact ranges the convergence is quadratic; with
    noisy ones linear, at a rate ~ residual / distance, so 4-6 iterations from ``lls``.
``gc``, geometrically constrained LSE (thesis 2.5.3, its ref. 28; the ``Localization``
    package's LSE_GC that the thesis ran). Two steps:

    1. Range consistency repair: two ranges from anchors a distance D apart must satisfy
       |r_i - r_j| <= D <= r_i + r_j, or their circles cannot meet. A violated pair is
       corrected by the smallest weighted change that makes the circles touch, shared in
       proportion to the variances: r_i += g s_i^2 / (s_i^2 + s_j^2), r_j likewise, with
       the sign that closes the gap g. Sweeps repeat until every pair is consistent (flag
       ``ranges_corrected`` when anything changed): "the abnormal distance is turned to a
       more accurate distance".
    2. LSE constrained to the common area of the range discs, d_i(x) <= r_i for every i
       (a UWB range is biased long under NLOS, never short, so the true point lies inside
       every disc). Solved as penalised Gauss-Newton, weights w_i (1 + mu [d_i > r_i])
       for mu = 1e2, 1e5, 1e8 in turn. The thesis's solver raised "Disjoint" and gave no
       result when the discs had no common area; here the answer is the penalised
       compromise, flagged ``no_common_area`` (a violation above 1 um remains).

    With Gaussian LOS noise the constraint biases the fix wherever it is active (outside
    the anchors' triangle about half of the residuals would be negative and are pulled to
    zero): measured 1.02x the bound inside the triangle but 1.6x over the 6 x 6 m square
    (bench/localization.py). It pays off only when ranges are long-biased (NLOS).
``centroid``, the thesis's CCA (2.5.4; ``Localization``'s CCA), 2-D only: the centroid of
    the area common to every range annulus r_i +- 2 s_i. (The thesis's discs |x - a_i| <=
    r_i all have the true point on their rim, so their common area lies to one side of it:
    that is why its CCA was the worst of its three methods, 159 / 200 mm off. The annulus
    is the region consistent with the range, and it is centred on the truth.) The area is
    rasterised on a 41 x 41 grid around the ML fix, the window grown until the area does
    not touch its edge, then resampled on the area's bounding box; the centroid is the mean
    of the inside points. When there is no common area, the thesis takes "the area with
    the maximum overlap", the triangle of pairwise intersections: here the mean of, for
    every pair of circles, the intersection point (or the middle of the gap between
    circles that do not meet) that best agrees with the other ranges (flag
    ``no_common_area``). Measured (bench/localization.py): about as accurate as ``ml``
    with Gaussian noise, at ~8x the time; it is here as the thesis's reference method.
``robust``, for a biased anchor (NLOS, a wrong survey point). Fits ``ml`` on all anchors
    and runs the chi-square test; if it fails and N >= d + 2 it refits leaving each anchor
    out (each refit started from the all-anchor fix). The liar is identified when the best
    leave-one-out fit passes the test and no other does (or fits worse by more than
    :data:`ROBUST_MARGIN`, the 99.9 % point of chi-square with 1 dof): it is dropped
    (flag ``outlier_removed``; ``anchors_used`` lists the rest). When another subset also
    passes, the liar is not identified (common with 4 anchors in 2-D): the best subset's
    fix is still returned, as the likeliest hypothesis (the all-anchor fit has failed its
    test), but flagged ``suspect`` too. When no subset passes and anchors remain to spare,
    the best subset is kept and the search repeats (two liars among many); otherwise the
    all-anchor ``ml`` fix is returned flagged ``suspect``. With N = d + 1 a liar can be
    detected (``suspect``) but not located.
``auto``: ``robust`` when N >= d + 2 and the anchor geometry is well conditioned, else
    ``ml`` (with N = d + 1 a liar can be detected but not located; with a near-degenerate
    layout every leave-one-out subset is worse still). ``LocateResult.method`` names the
    method that produced the fix.

Consistency verdict, every method: chi2 = sum_i w_i e_i^2 over the anchors used, with
dof = n_used - d degrees of freedom. When dof > 0 and P(chi2_dof > chi2) < alpha
(:data:`CHI2_ALPHA` = 1 %), the flag ``suspect`` says a biased anchor or a too-small sigma
is suspected. The covariance is (J^T W J)^-1 at the solution (not scaled by chi2/dof: the
sigmas are taken as known, so a ``suspect`` fix keeps a covariance that is too small).

Bounds: the Cramer-Rao bound for unbiased estimators with Gaussian range errors is
``crlb`` = (H^T Sigma^-1 H)^-1, H_i = (x - a_i)^T / |x - a_i|; GDOP = sqrt(tr (H^T H)^-1)
(thesis 2.2.1: the equilateral layout minimises it). ``gdop_grid`` maps GDOP over a site;
with a vertical offset dz_i between an anchor and the rover's antenna the horizontal rows
are H_i = (x - a_i)^T / sqrt(|x - a_i|^2 + dz_i^2), so GDOP grows under an anchor.

Degenerate input raises :class:`GeometryError`: NaN, infinite or negative ranges (naming
the index), shape mismatches (expected vs got), fewer than d + 1 anchors (3 anchors in 3-D
leave two mirror solutions, one each side of their plane), or anchors that are exactly
collinear in 2-D or coplanar in 3-D (cond(A) > :data:`DEGENERATE_COND`). Near-degenerate
layouts solve but are flagged ``ill_conditioned`` and ``collinear`` / ``coplanar``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rover_tui.errors import GeometryError
from rover_tui.nav.ranging import horizontal_range
from rover_tui.nav.site import Site

__all__ = [
    "CHI2_ALPHA",
    "DEFAULT_SIGMA_M",
    "METHODS",
    "LocateResult",
    "Locator",
    "SiteLocator",
    "chi2_sf",
    "crlb",
    "crlb_rmse",
    "gdop",
    "gdop_grid",
    "locate",
    "locate_on_site",
]

METHODS: tuple[str, ...] = ("lls", "ml", "gc", "centroid", "robust", "auto")

DEFAULT_SIGMA_M = 0.023  # P410 LOS precision (thesis 2.6.1 item 1)
CHI2_ALPHA = 0.01  # false-alarm rate of the "suspect" test on honest ranges
LLS_COND_MAX = 1e6  # cond(A^T A) above which LLS uses QR (thesis 2.5.2)
DEGENERATE_COND = 1e10  # cond(A) above which the layout is collinear / coplanar
ML_TOL_M = 1e-12
ML_MAX_ITER = 50
GC_PENALTIES = (1e2, 1e5, 1e8)
GC_VIOLATION_M = 1e-6
CCA_K = 2.0  # annulus half-width in sigmas
CCA_GRID = 41
ROBUST_MARGIN = 10.83  # chi-square 1 dof, 99.9 %: how much better the best subset must fit

_FloatArray = NDArray[np.float64]
# A step whose cost is higher by less than this factor is accepted: near the minimum the
# cost cannot resolve steps below ~sqrt(eps * S / H) (~1e-9 m with noisy ranges), while the
# Gauss-Newton step, computed from the gradient, keeps converging.
_COST_ROUNDING = 1.0 + 1e-12


@dataclass(frozen=True, slots=True, eq=False)
class LocateResult:
    """A position fix. Arrays are read-only.

    ``residuals_m`` has one entry per anchor passed in (measured minus predicted range at
    ``position``), including anchors that ``robust`` dropped, so a liar's bias shows;
    ``chi2`` and ``dof`` count only ``anchors_used``. ``anchor_ids`` is set by
    ``locate_on_site``: the site ids of the rows, in order.

    Flags: ``suspect`` (chi-square test failed), ``outlier_removed`` (robust dropped an
    anchor), ``ill_conditioned`` (QR used, or the information matrix is singular: the
    covariance is then inf), ``collinear`` / ``coplanar`` (the layout is nearly so),
    ``not_converged`` (ml iteration limit), ``ranges_corrected`` and ``no_common_area``
    (gc, centroid), ``range_below_height`` (locate_on_site clamped a range).
    """

    position: _FloatArray
    covariance: _FloatArray
    residuals_m: _FloatArray
    gdop: float
    anchors_used: tuple[int, ...]
    flags: frozenset[str]
    method: str
    chi2: float
    iterations: int
    dof: int
    p_value: float
    anchor_ids: tuple[int, ...] = ()

    @property
    def suspect(self) -> bool:
        """The chi-square test failed: a biased anchor or a bad sigma is suspected."""
        return "suspect" in self.flags

    @property
    def used_anchor_ids(self) -> tuple[int, ...]:
        """Site ids of the anchors used (empty unless the result came from a site)."""
        return tuple(self.anchor_ids[i] for i in self.anchors_used) if self.anchor_ids else ()


# --------------------------------------------------------------------------- statistics


def chi2_sf(x: float, dof: int) -> float:
    """P(X > x) for X ~ chi-square with integer ``dof`` >= 1 (closed form, no scipy).

    Even k: exp(-x/2) sum_{j<k/2} (x/2)^j / j!. Odd k: erfc(sqrt(x/2)) +
    exp(-x/2) sum_{j=1}^{(k-1)/2} (x/2)^(j-1/2) / Gamma(j + 1/2).
    """
    if dof < 1:
        raise ValueError(f"dof must be >= 1; got {dof}")
    if x <= 0.0:
        return 1.0
    h = 0.5 * x
    if dof % 2 == 0:
        term = total = 1.0
        for j in range(1, dof // 2):
            term *= h / j
            total += term
        return min(1.0, math.exp(-h) * total)
    total = math.erfc(math.sqrt(h))
    term = math.sqrt(h) / math.gamma(1.5)  # h^(1/2) / Gamma(3/2)
    for j in range(1, (dof + 1) // 2):
        total += math.exp(-h) * term
        term *= h / (j + 0.5)
    return min(1.0, total)


# --------------------------------------------------------------------------- validation


def _as_anchors(anchors: ArrayLike) -> _FloatArray:
    a = np.array(anchors, dtype=np.float64)  # a copy: never alias the caller's array
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise GeometryError(f"anchors must be (N, 2) or (N, 3) metres; got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
    if bad.size:
        raise GeometryError(f"anchor {int(bad[0])} has a non-finite coordinate: {a[bad[0]]}")
    dims = a.shape[1]
    if a.shape[0] < dims + 1:
        if dims == 3 and a.shape[0] == 3:
            raise GeometryError(
                "3 anchors in 3-D leave two mirror solutions, one each side of the anchors'"
                " plane; add a 4th anchor off that plane, or solve in 2-D with known"
                " heights (locate_on_site)"
            )
        raise GeometryError(f"{dims}-D needs at least {dims + 1} anchors; got {a.shape[0]}")
    a.setflags(write=False)
    return a


def _check_ranges(ranges: ArrayLike, n: int, what: str = "ranges") -> _FloatArray:
    r = np.asarray(ranges, dtype=np.float64)
    if r.shape != (n,):
        raise GeometryError(f"{what} must have shape ({n},) to match the anchors; got {r.shape}")
    if not (np.isfinite(r).all() and (r >= 0.0).all()):
        i = int(np.flatnonzero(~(np.isfinite(r) & (r >= 0.0)))[0])
        raise GeometryError(f"{what}[{i}] = {r[i]} is not a finite, non-negative distance")
    return r


def _check_sigmas(sigmas: ArrayLike | None, n: int) -> _FloatArray:
    if sigmas is None:
        return np.full(n, DEFAULT_SIGMA_M)
    s = np.asarray(sigmas, dtype=np.float64)
    if s.ndim == 0:
        s = np.full(n, float(s))
    if s.shape != (n,):
        raise GeometryError(f"sigmas must have shape ({n},) to match the anchors; got {s.shape}")
    if not (np.isfinite(s).all() and (s > 0.0).all()):
        i = int(np.flatnonzero(~(np.isfinite(s) & (s > 0.0)))[0])
        raise GeometryError(f"sigmas[{i}] = {s[i]} is not a finite, positive sigma")
    return s


def _range_list(ranges: ArrayLike, n: int) -> list[float]:
    r = np.asarray(ranges, dtype=np.float64)
    if r.shape != (n,):
        raise GeometryError(f"ranges must have shape ({n},) to match the anchors; got {r.shape}")
    out: list[float] = r.tolist()
    for i, v in enumerate(out):
        if not 0.0 <= v < math.inf:  # False for NaN too
            raise GeometryError(f"ranges[{i}] = {v} is not a finite, non-negative distance")
    return out


def _sigma_list(sigmas: ArrayLike | None, n: int) -> list[float]:
    if sigmas is None:
        return [DEFAULT_SIGMA_M] * n
    out: list[float] = _check_sigmas(sigmas, n).tolist()
    return out


def _frozen(a: _FloatArray) -> _FloatArray:
    a.setflags(write=False)
    return a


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


# --------------------------------------------------------------------------- the solver


class Locator:
    """A solver for one fixed anchor set, with the LLS pseudo-inverse precomputed.

    ``Locator(anchors).locate(ranges, sigmas, method)`` is what :func:`locate` does; keep
    a Locator when the anchors do not change (the runner, the benchmark) to skip the
    setup (an SVD and a factorisation) on every fix.
    """

    def __init__(self, anchors: ArrayLike, *, alpha: float = CHI2_ALPHA) -> None:
        self.anchors: _FloatArray = _as_anchors(anchors)
        self.n, self.dims = self.anchors.shape
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"alpha must be in (0, 1); got {alpha}")
        self.alpha = alpha
        a = self.anchors
        # LLS rows for reference anchor 0: 2 (a_i - a_0)^T x = r_0^2 - r_i^2 + c_i.
        lls_a = 2.0 * (a[1:] - a[0])
        sq = np.einsum("ij,ij->i", a, a)
        s = np.linalg.svd(lls_a, compute_uv=False)
        self.condition = float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf
        kind = "collinear" if self.dims == 2 else "coplanar"
        if not self.condition <= DEGENERATE_COND:
            raise GeometryError(
                f"anchors are {kind} (cond(A) = {self.condition:.3g}): a position and its"
                " mirror image fit the ranges equally well"
                + ("; solve in 2-D with known heights (locate_on_site)" if self.dims == 3 else "")
            )
        flags: set[str] = set()
        if self.condition**2 > LLS_COND_MAX:
            # Normal equations square the condition number: use QR (thesis 2.5.2).
            q, rr = np.linalg.qr(lls_a)
            p = np.linalg.solve(rr, q.T)  # P = R^-1 Q^T
            flags |= {"ill_conditioned", kind}
        else:
            p = np.linalg.solve(lls_a.T @ lls_a, lls_a.T)  # P = (A^T A)^-1 A^T
        self.geometry_flags: frozenset[str] = frozenset(flags)
        self._p: list[list[float]] = p.tolist()
        self._c: list[float] = (sq[1:] - sq[0]).tolist()
        self._rows: list[tuple[float, ...]] = [tuple(row) for row in a.tolist()]
        self._pairs = [
            (i, j, float(np.linalg.norm(a[i] - a[j])))
            for i in range(self.n)
            for j in range(i + 1, self.n)
        ]
        scale = float(np.max(np.abs(a))) + 1.0
        self._tol_m = max(ML_TOL_M, 16.0 * float(np.finfo(np.float64).eps) * scale)
        self._subsets: dict[tuple[int, ...], Locator | None] = {}

    # ------------------------------------------------------------------ public

    def locate(
        self, ranges: ArrayLike, sigmas: ArrayLike | None = None, method: str = "auto"
    ) -> LocateResult:
        """Solve for the position; see the module docstring for the methods and flags."""
        r = _range_list(ranges, self.n)
        s = _sigma_list(sigmas, self.n)
        if method == "auto":
            well = self.n >= self.dims + 2 and not self.geometry_flags
            method = "robust" if well else "ml"
        if method == "lls":
            return self._finish(self._lls_point(r), r, s, "lls", 0, set())
        if method == "ml":
            x, it, ok = self._ml_point(r, s)
            return self._finish(x, r, s, "ml", it, set() if ok else {"not_converged"})
        if method == "gc":
            return self._gc(r, s)
        if method == "centroid":
            return self._centroid(r, s)
        if method == "robust":
            return self._robust(r, s)
        raise GeometryError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")

    # ------------------------------------------------------------------ pieces

    def _lls_point(self, r: Vec) -> Vec:
        r0 = r[0] * r[0]
        # b_i = r_0^2 - r_i^2 + |a_i|^2 - |a_0|^2;  x = P b
        b = [r0 - ri * ri + ci for ri, ci in zip(r[1:], self._c, strict=True)]
        return [sum([pk * bk for pk, bk in zip(prow, b, strict=True)]) for prow in self._p]

    def _ml_point(self, r: Vec, s: Vec, x0: Vec | None = None) -> tuple[Vec, int, bool]:
        start = self._lls_point(r) if x0 is None else x0
        w = [1.0 / (si * si) for si in s]
        return _gauss_newton(self._rows, r, w, start, self._tol_m)

    def _finish(
        self,
        x: Vec,
        r: Vec,
        s: Vec,
        method: str,
        iterations: int,
        flags: set[str],
        used: tuple[int, ...] | None = None,
    ) -> LocateResult:
        """Residuals, chi-square verdict, covariance and GDOP at the solution."""
        dims = self.dims
        used_t = tuple(range(self.n)) if used is None else used
        e_all, chi2, info, geo = _stats(self._rows, r, s, x, used)
        flags |= self.geometry_flags
        dof = len(used_t) - dims
        p_value = chi2_sf(chi2, dof) if dof > 0 else 1.0
        if dof > 0 and p_value < self.alpha:
            flags.add("suspect")
        cov_p = _inv_packed(info)
        if cov_p is None:
            cov_flat = [math.inf] * (dims * dims)
            flags.add("ill_conditioned")
        elif dims == 2:
            cov_flat = [cov_p[0], cov_p[1], cov_p[1], cov_p[2]]
        else:
            cov_flat = [v for row in _full(cov_p) for v in row]
        geo_p = _inv_packed(geo)
        # One read-only buffer, three views: a third of the cost of three arrays.
        buf = np.array(x + cov_flat + e_all)
        buf.setflags(write=False)
        end_cov = dims + dims * dims
        return LocateResult(
            position=buf[:dims],
            covariance=buf[dims:end_cov].reshape(dims, dims),
            residuals_m=buf[end_cov:],
            gdop=math.sqrt(_trace(geo_p)) if geo_p is not None else math.inf,
            anchors_used=used_t,
            flags=frozenset(flags),
            method=method,
            chi2=chi2,
            iterations=iterations,
            dof=dof,
            p_value=p_value,
        )

    def _gc(self, r: Vec, s: Vec) -> LocateResult:
        var = [si * si for si in s]
        rc, changed = _repair_ranges(self._pairs, r, var)
        flags = {"ranges_corrected"} if changed else set()
        x, total, ok = self._ml_point(rc, s)
        w = [1.0 / v for v in var]
        for mu in GC_PENALTIES:
            x, it, ok = _gauss_newton(self._rows, rc, w, x, self._tol_m, penalty=mu)
            total += it
        if not ok:
            flags.add("not_converged")
        worst = max(
            math.sqrt(sum((xk - ak) ** 2 for xk, ak in zip(x, row, strict=True))) - rci
            for row, rci in zip(self._rows, rc, strict=True)
        )
        if worst > GC_VIOLATION_M:
            flags.add("no_common_area")
        return self._finish(x, r, s, "gc", total, flags)

    def _centroid(self, r: Vec, s: Vec) -> LocateResult:
        if self.dims != 2:
            raise GeometryError("centroid (CCA) is 2-D only; use ml, gc or robust in 3-D")
        seed, it, _ = self._ml_point(r, s)
        ra, sa = np.array(r), np.array(s)
        inner = np.maximum(ra - CCA_K * sa, 0.0)
        outer = ra + CCA_K * sa
        spread = math.sqrt(max(1e-12, _max_variance(self._rows, seed, s)))
        found = _annulus_centroid(self.anchors, inner, outer, seed, spread, float(sa.max()))
        flags: set[str] = set()
        if found is None:
            point = _pairwise_centroid(self.anchors, ra, sa).tolist()
            flags.add("no_common_area")
        else:
            point = found
        return self._finish(point, r, s, "centroid", it, flags)

    def _subset(self, keep: tuple[int, ...]) -> Locator | None:
        if keep not in self._subsets:
            try:
                self._subsets[keep] = Locator(self.anchors[list(keep)], alpha=self.alpha)
            except GeometryError:
                self._subsets[keep] = None  # a degenerate subset is no candidate
        return self._subsets[keep]

    def _robust(self, r: Vec, s: Vec) -> LocateResult:
        x, it, ok = self._ml_point(r, s)
        full = self._finish(x, r, s, "robust", it, set() if ok else {"not_converged"})
        if not full.suspect or self.n < self.dims + 2:
            return full
        used = tuple(range(self.n))
        x_cur = x
        total_it = it
        while len(used) >= self.dims + 2:
            fits: list[tuple[float, bool, tuple[int, ...], Vec]] = []
            for k in used:
                keep = tuple(i for i in used if i != k)
                sub = self._subset(keep)
                if sub is None:
                    continue
                r_k = [r[i] for i in keep]
                s_k = [s[i] for i in keep]
                xs, its, _ = sub._ml_point(r_k, s_k, x_cur)
                total_it += its
                chi2 = _chi2_at(sub._rows, r_k, s_k, xs)
                passes = chi2_sf(chi2, len(keep) - self.dims) >= self.alpha
                fits.append((chi2, passes, keep, xs))
            if not fits:
                break
            fits.sort(key=lambda f: f[0])
            chi2_best, passes_best, keep, xs = fits[0]
            if passes_best:
                margin = fits[1][0] - chi2_best if len(fits) > 1 else math.inf
                clear = len(fits) == 1 or not fits[1][1] or margin >= ROBUST_MARGIN
                if clear:
                    return self._finish(xs, r, s, "robust", total_it, {"outlier_removed"}, keep)
                # Another subset fits nearly as well: the liar is not identified. The best
                # subset is still the likeliest hypothesis (the all-anchor fit has failed
                # its test), so return it, flagged.
                return self._finish(
                    xs, r, s, "robust", total_it, {"outlier_removed", "suspect"}, keep
                )
            if len(used) - 1 < self.dims + 2:
                break  # no anchor left to spare: report, do not guess
            # None passes: drop the worst offender and search again (two or more liars).
            used, x_cur = keep, xs
        # The liar could not be identified: the all-anchor fix, flagged suspect.
        return replace(full, iterations=total_it)


def _chi2_at(rows: list[tuple[float, ...]], r: Vec, s: Vec, x: Vec) -> float:
    total = 0.0
    for row, ri, si in zip(rows, r, s, strict=True):
        d = math.sqrt(sum((xk - ak) ** 2 for xk, ak in zip(x, row, strict=True)))
        total += ((ri - d) / si) ** 2
    return total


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


def locate(
    anchors: ArrayLike,
    ranges: ArrayLike,
    sigmas: ArrayLike | None = None,
    method: str = "auto",
) -> LocateResult:
    """Position from ranges to anchors (m): ``Locator(anchors).locate(ranges, sigmas, method)``.

    ``anchors`` (N, 2) or (N, 3) m, ``ranges`` (N,) m, ``sigmas`` (N,) m or None (all
    :data:`DEFAULT_SIGMA_M`), ``method`` one of :data:`METHODS`.
    """
    return Locator(anchors).locate(ranges, sigmas, method)


# --------------------------------------------------------------------------- bounds, maps


def _unit_rows(anchors: _FloatArray, x: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
    """H_i = (x - a_i) / d_i and d_i; a row is 0 where x sits on the anchor (no direction)."""
    diff = x - anchors
    d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    safe = np.where(d > 0.0, d, 1.0)
    return diff / safe[:, None] * (d > 0.0)[:, None], d


def _inverse_sym(h: _FloatArray) -> _FloatArray | None:
    """Inverse of a small SPD matrix, exactly symmetric; None when (numerically) singular."""
    packed = tuple(float(h[p, q]) for p in range(h.shape[0]) for q in range(p, h.shape[0]))
    inv = _inv_packed(packed, rel_tol=1e-12)
    return None if inv is None else np.array(_full(inv))


def _position(anchors: _FloatArray, position: ArrayLike) -> _FloatArray:
    x = np.asarray(position, dtype=np.float64)
    if x.shape != (anchors.shape[1],):
        raise GeometryError(
            f"position must have shape ({anchors.shape[1]},) to match the anchors; got {x.shape}"
        )
    if not np.isfinite(x).all():
        raise GeometryError(f"position {x} is not finite")
    return x


def _anchor_array(anchors: ArrayLike) -> _FloatArray:
    a = np.asarray(anchors, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or a.shape[0] < 1:
        raise GeometryError(f"anchors must be (N, 2) or (N, 3) metres; got shape {a.shape}")
    if not np.isfinite(a).all():
        raise GeometryError("anchors must be finite")
    return a


def crlb(anchors: ArrayLike, position: ArrayLike, sigma: ArrayLike) -> _FloatArray:
    """Cramer-Rao bound on the position covariance, (H^T Sigma^-1 H)^-1 (m^2).

    ``sigma`` scalar or per anchor (m). Raises :class:`GeometryError` when the anchors give
    no information along some direction at ``position``.
    """
    a = _anchor_array(anchors)
    x = _position(a, position)
    s = _check_sigmas(sigma, a.shape[0])
    unit, _ = _unit_rows(a, x)
    info = (unit.T / (s * s)) @ unit  # H^T Sigma^-1 H
    cov = _inverse_sym(info)
    if cov is None:
        raise GeometryError(f"no Cramer-Rao bound at {x}: the anchors leave a direction unseen")
    return cov


def crlb_rmse(anchors: ArrayLike, position: ArrayLike, sigma: ArrayLike) -> float:
    """sqrt(trace(CRLB)): the smallest RMS position error an unbiased solver can reach (m)."""
    return math.sqrt(float(np.trace(crlb(anchors, position, sigma))))


def gdop(anchors: ArrayLike, position: ArrayLike) -> float:
    """sqrt(trace((H^T H)^-1)); inf where the geometry is singular."""
    a = _anchor_array(anchors)
    x = _position(a, position)
    unit, _ = _unit_rows(a, x)
    geo = _inverse_sym(unit.T @ unit)
    return math.sqrt(float(np.trace(geo))) if geo is not None else math.inf


def gdop_grid(
    anchors: ArrayLike, xs: ArrayLike, ys: ArrayLike, dz_m: ArrayLike = 0.0
) -> _FloatArray:
    """Horizontal GDOP at every (xs[j], ys[i]): array (len(ys), len(xs)), inf if singular.

    ``anchors`` (N, 2) in plan view (or (N, 3), whose z is ignored: pass the offsets);
    ``dz_m`` scalar or (N,): each anchor's height above the rover's antenna
    (``Site.height_offsets_m()``). Rows H_i = (x - a_i) / sqrt(|x - a_i|^2 + dz_i^2), so
    GDOP = sqrt(tr (H^T H)^-1) with the 2 x 2 inverse in closed form.
    """
    a = _anchor_array(anchors)[:, :2]
    gx = np.asarray(xs, dtype=np.float64).ravel()
    gy = np.asarray(ys, dtype=np.float64).ravel()
    dz = np.broadcast_to(np.asarray(dz_m, dtype=np.float64), (a.shape[0],))
    px = gx[None, :, None] - a[None, None, :, 0]  # (1, nx, N)
    py = gy[:, None, None] - a[None, None, :, 1]  # (ny, 1, N)
    r2 = px * px + py * py + dz * dz
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_r2 = np.where(r2 > 0.0, 1.0 / r2, 0.0)
        sxx = np.sum(px * px * inv_r2, axis=-1)
        syy = np.sum(py * py * inv_r2, axis=-1)
        sxy = np.sum(px * py * inv_r2, axis=-1)
        det = sxx * syy - sxy * sxy
        trace = sxx + syy
        out = np.where(det > 1e-12 * trace * trace, np.sqrt(trace / det), np.inf)
    return np.asarray(out, dtype=np.float64)


# --------------------------------------------------------------------------- site level


class SiteLocator:
    """Fixes on a :class:`Site` from 3-D ranges keyed by anchor id (caches Locators).

    Each 3-D range r_i is projected on the rover's plane with the site's height offsets,
    h_i = sqrt(r_i^2 - dz_i^2), sigma_h = sigma r / h (``ranging.horizontal_range``),
    and the rover is solved in 2-D. A range shorter than its offset is clamped to 0 and
    the fix is flagged ``range_below_height``.
    """

    def __init__(self, site: Site, *, alpha: float = CHI2_ALPHA) -> None:
        self.site = site
        self.alpha = alpha
        self._xy = site.positions_m(2)
        self._dz = site.height_offsets_m()
        self._locators: dict[tuple[int, ...], Locator] = {}

    def locate(
        self,
        ranges_by_anchor_id: Mapping[int, float],
        sigmas_by_anchor_id: Mapping[int, float] | None = None,
        method: str = "auto",
    ) -> LocateResult:
        rows = sorted(self.site.index_of(aid) for aid in ranges_by_anchor_id)
        ids = tuple(self.site.anchors[i].id for i in rows)
        if len(rows) < 3:
            raise GeometryError(
                f"a 2-D fix needs ranges to at least 3 anchors; got {len(rows)}"
                f" ({', '.join(map(str, ids)) or 'none'})"
            )
        if sigmas_by_anchor_id is not None:
            for aid in sigmas_by_anchor_id:
                self.site.index_of(aid)
        h = np.empty(len(rows))
        sh = np.empty(len(rows))
        clamped = False
        for k, (row, aid) in enumerate(zip(rows, ids, strict=True)):
            r = float(ranges_by_anchor_id[aid])
            if not (math.isfinite(r) and r >= 0.0):
                raise GeometryError(f"range to anchor {aid} = {r} is not a finite, non-negative distance")
            s = DEFAULT_SIGMA_M if sigmas_by_anchor_id is None else float(
                sigmas_by_anchor_id.get(aid, DEFAULT_SIGMA_M)
            )
            if not (math.isfinite(s) and s > 0.0):
                raise GeometryError(f"sigma of anchor {aid} = {s} is not a finite, positive sigma")
            hr = horizontal_range(r, float(self._dz[row]), s)
            h[k], sh[k] = hr.range_m, hr.sigma_m
            clamped |= hr.clamped
        key = tuple(rows)
        loc = self._locators.get(key)
        if loc is None:
            loc = self._locators[key] = Locator(self._xy[list(rows)], alpha=self.alpha)
        res = loc.locate(h, sh, method)
        flags = res.flags | {"range_below_height"} if clamped else res.flags
        return LocateResult(
            position=res.position,
            covariance=res.covariance,
            residuals_m=res.residuals_m,
            gdop=res.gdop,
            anchors_used=res.anchors_used,
            flags=flags,
            method=res.method,
            chi2=res.chi2,
            iterations=res.iterations,
            dof=res.dof,
            p_value=res.p_value,
            anchor_ids=ids,
        )


def locate_on_site(
    site: Site,
    ranges_by_anchor_id: Mapping[int, float],
    sigmas_by_anchor_id: Mapping[int, float] | None = None,
    method: str = "auto",
) -> LocateResult:
    """2-D fix from 3-D ranges by anchor id (m); see :class:`SiteLocator`.

    Only the anchors present in ``ranges_by_anchor_id`` are used (at least 3); unknown
    ids raise ``UnknownAnchorError``; missing sigmas default to :data:`DEFAULT_SIGMA_M`.
    ``anchor_ids`` of the result names the rows of ``residuals_m``.
    """
    return SiteLocator(site).locate(ranges_by_anchor_id, sigmas_by_anchor_id, method)
