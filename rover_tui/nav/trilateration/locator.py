"""The multilateration solver: ``Locator`` (one anchor set, setup precomputed) and ``locate``.

This module owns the methods of the package docstring on a fixed anchor set: ``lls``
(linearised least squares with the pseudo-inverse P precomputed, QR when ill-conditioned,
thesis 2.5.1-2.5.2), ``ml`` (damped Gauss-Newton from ``lls``), ``gc`` (range repair then
LSE constrained to the common area of the discs, thesis 2.5.3), ``centroid`` (the thesis's
CCA, 2.5.4, computed in ``trilateration.cca``), ``robust`` (leave-one-out search for a
biased anchor) and ``auto``; and ``_finish``, which gives every fix its residuals,
chi-square verdict, covariance and GDOP. Degenerate layouts raise ``GeometryError`` here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from rover_tui.errors import GeometryError
from rover_tui.nav.trilateration.cca import (
    _annulus_centroid,
    _max_variance,
    _pairwise_centroid,
)
from rover_tui.nav.trilateration.common import (
    CCA_K,
    CHI2_ALPHA,
    DEGENERATE_COND,
    GC_PENALTIES,
    GC_VIOLATION_M,
    LLS_COND_MAX,
    METHODS,
    ML_TOL_M,
    ROBUST_MARGIN,
    LocateResult,
    _as_anchors,
    _FloatArray,
    _range_list,
    _sigma_list,
    chi2_sf,
)
from rover_tui.nav.trilateration.core import (
    Vec,
    _full,
    _gauss_newton,
    _inv_packed,
    _repair_ranges,
    _stats,
    _trace,
)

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

    def lls_point(self, ranges: Vec) -> Vec:
        """The ``lls`` position alone (``locate(ranges, method="lls").position``, the same
        bits, as floats): no residuals, covariance or verdict, for a display at a few Hz
        that needs only the point. ``ranges``: one finite float per anchor (not checked)."""
        return self._lls_point(ranges)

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
