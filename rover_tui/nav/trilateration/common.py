"""What every multilateration solver shares: tuning constants, ``LocateResult``, checks.

This module owns the vocabulary of ``nav.trilateration``: the method names and tuning
constants (documented in the package docstring), the frozen ``LocateResult`` every entry
point returns, the chi-square tail probability behind the ``suspect`` verdict (closed
form, no scipy), and the input checks that turn NaN, infinite or negative ranges and
shape mismatches into a ``GeometryError`` naming the index (expected vs got).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rover_tui.errors import GeometryError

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
