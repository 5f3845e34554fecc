"""Properties of the multilateration solvers over random, non-degenerate layouts."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

from rover_tui.errors import GeometryError
from rover_tui.nav.trilateration import Locator, gdop

EXACT_METHODS = ("lls", "ml", "gc", "robust", "auto")  # centroid is a grid estimate


def coords(dims: int) -> st.SearchStrategy[tuple[float, ...]]:
    lo = (-10.0, -10.0, 0.0)[:dims]
    hi = (10.0, 10.0, 4.0)[:dims]
    return st.tuples(*(st.floats(a, b, allow_nan=False) for a, b in zip(lo, hi)))


def layout(dims: int) -> st.SearchStrategy[tuple[np.ndarray, np.ndarray]]:
    n = st.integers(dims + 1, 8)
    return n.flatmap(
        lambda k: st.tuples(
            st.lists(coords(dims), min_size=k, max_size=k).map(np.array),
            coords(dims).map(np.array),
        )
    )


def usable(anchors: np.ndarray, p: np.ndarray) -> Locator:
    """Non-degenerate: anchors apart, the point off the anchors, a conditioned layout."""
    d = np.linalg.norm(anchors[:, None] - anchors[None], axis=2)
    assume(np.min(d + np.eye(len(anchors)) * 1e9) > 0.5)
    assume(np.min(np.linalg.norm(anchors - p, axis=1)) > 0.2)
    try:
        loc = Locator(anchors)
    except GeometryError:
        assume(False)
        raise
    assume(loc.condition < 100.0)
    assume(gdop(anchors, p) < 30.0)
    return loc


def check_covariance(cov: np.ndarray) -> None:
    assert np.all(np.isfinite(cov))
    np.testing.assert_array_equal(cov, cov.T)  # exactly symmetric
    assert np.min(np.linalg.eigvalsh(cov)) >= -1e-15 * np.max(np.abs(cov))


@given(layout(2))
def test_noise_free_2d_recovers_the_point(case: tuple[np.ndarray, np.ndarray]) -> None:
    anchors, p = case
    loc = usable(anchors, p)
    r = np.linalg.norm(anchors - p, axis=1)
    for method in EXACT_METHODS:
        res = loc.locate(r, method=method)
        assert np.max(np.abs(res.position - p)) < 1e-9, (method, res)
        assert not res.suspect and "outlier_removed" not in res.flags
        check_covariance(res.covariance)


@given(layout(3))
def test_noise_free_3d_recovers_the_point(case: tuple[np.ndarray, np.ndarray]) -> None:
    anchors, p = case
    loc = usable(anchors, p)
    r = np.linalg.norm(anchors - p, axis=1)
    for method in EXACT_METHODS:
        res = loc.locate(r, method=method)
        assert np.max(np.abs(res.position - p)) < 1e-9, (method, res)
        check_covariance(res.covariance)


@given(layout(2), st.integers(0, 2**32 - 1))
def test_centroid_noise_free_is_close(case: tuple[np.ndarray, np.ndarray], seed: int) -> None:
    anchors, p = case
    loc = usable(anchors, p)
    res = loc.locate(np.linalg.norm(anchors - p, axis=1), method="centroid")
    # The annuli are +-2 sigma = +-46 mm wide; their common area is centred on the point
    # up to curvature, so the centroid is within a fraction of that. Outside the anchors
    # the area can be a long curved sliver whose centroid lies off the point (anchors (0, 1),
    # (3, 2), (-2, 0) and the point (-3, 0): 30 cm): then its own chi-square test must
    # flag it as suspect.
    close = np.linalg.norm(res.position - p) < 0.03 * max(1.0, gdop(anchors, p))
    assert close or res.suspect, res
    check_covariance(res.covariance)


def test_a_biased_centroid_outside_the_anchors_says_it_is_suspect() -> None:
    """The counterexample Hypothesis found to "the noise-free centroid is close"."""
    anchors, p = np.array([(0.0, 1.0), (3.0, 2.0), (-2.0, 0.0)]), np.array([-3.0, 0.0])
    res = Locator(anchors).locate(np.linalg.norm(anchors - p, axis=1), method="centroid")
    assert np.linalg.norm(res.position - p) > 0.2 and res.suspect


@given(st.one_of(layout(2), layout(3)), st.integers(0, 2**32 - 1))
def test_noisy_ml_is_a_stationary_point_no_worse_than_lls(
    case: tuple[np.ndarray, np.ndarray], seed: int
) -> None:
    anchors, p = case
    loc = usable(anchors, p)
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.01, 0.05, len(anchors))
    r = np.abs(np.linalg.norm(anchors - p, axis=1) + rng.normal(0, s))
    ml = loc.locate(r, s, method="ml")
    lls = loc.locate(r, s, method="lls")
    assert ml.chi2 <= lls.chi2 * (1 + 1e-12) + 1e-18
    check_covariance(ml.covariance)
    assert ml.chi2 >= 0.0 and 0.0 <= ml.p_value <= 1.0
    if "not_converged" not in ml.flags:
        # The gradient J^T W e vanishes at the solution: the Gauss-Newton step left,
        # (J^T W J)^-1 J^T W e, is below a nanometre.
        diff = ml.position - anchors
        jac = diff / np.linalg.norm(diff, axis=1)[:, None]
        grad = jac.T @ (ml.residuals_m / s**2)
        step = np.linalg.solve(jac.T @ (jac / s[:, None] ** 2), grad)
        assert np.max(np.abs(step)) < 1e-9
    for method in ("gc", "robust"):
        res = loc.locate(r, s, method=method)
        assert np.all(np.isfinite(res.position))
        check_covariance(res.covariance)
