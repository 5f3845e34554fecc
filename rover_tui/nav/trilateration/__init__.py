"""Multilateration: a position, its covariance and a consistency verdict from ranges.

This package owns the step from ranges to anchors (metres) to a position fix. It is pure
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

Modules (import from ``rover_tui.nav.trilateration``; the split is an implementation
detail):

* ``common``       - method names, tuning constants, ``LocateResult``, ``chi2_sf``, input checks;
* ``core``         - the plain-float hot path: damped Gauss-Newton, verdict sums, range repair;
* ``locator``      - ``Locator`` (lls, ml, gc, centroid, robust, auto) and ``locate``;
* ``cca``          - the CCA annulus / pairwise centroids behind ``method="centroid"``;
* ``bounds``       - ``crlb``, ``crlb_rmse``, ``gdop`` and ``gdop_grid``;
* ``site_locator`` - ``SiteLocator`` and ``locate_on_site`` (3-D ranges by anchor id),
  ``predicted_error_m`` (the 1-σ error bound at a point of a site, for placement maps).
"""

from __future__ import annotations

from rover_tui.nav.trilateration.bounds import crlb, crlb_rmse, gdop, gdop_grid
from rover_tui.nav.trilateration.common import CCA_GRID as CCA_GRID
from rover_tui.nav.trilateration.common import CCA_K as CCA_K
from rover_tui.nav.trilateration.common import (
    CHI2_ALPHA,
    DEFAULT_SIGMA_M,
    METHODS,
    LocateResult,
    chi2_sf,
)
from rover_tui.nav.trilateration.common import DEGENERATE_COND as DEGENERATE_COND
from rover_tui.nav.trilateration.common import GC_PENALTIES as GC_PENALTIES
from rover_tui.nav.trilateration.common import GC_VIOLATION_M as GC_VIOLATION_M
from rover_tui.nav.trilateration.common import LLS_COND_MAX as LLS_COND_MAX
from rover_tui.nav.trilateration.common import ML_MAX_ITER as ML_MAX_ITER
from rover_tui.nav.trilateration.common import ML_TOL_M as ML_TOL_M
from rover_tui.nav.trilateration.common import ROBUST_MARGIN as ROBUST_MARGIN
from rover_tui.nav.trilateration.core import Packed as Packed
from rover_tui.nav.trilateration.core import Vec as Vec
from rover_tui.nav.trilateration.locator import Locator, locate
from rover_tui.nav.trilateration.site_locator import (
    SiteLocator,
    locate_on_site,
    predicted_error_m,
)

# __all__ is the public API as before the split; the tuning constants and the Vec / Packed
# aliases imported above with ``as`` stay importable from here too, as they were.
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
    "predicted_error_m",
]
