from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rover_tui.errors import GeometryError
from rover_tui.nav.site import DEFAULT_SITE, UnknownAnchorError, load_site
from rover_tui.nav.trilateration import (
    DEFAULT_SIGMA_M,
    METHODS,
    LocateResult,
    Locator,
    SiteLocator,
    chi2_sf,
    crlb,
    crlb_rmse,
    gdop,
    gdop_grid,
    locate,
    locate_on_site,
)
from rover_tui.nav.trilateration.core import _gauss_newton

SITES = Path(__file__).resolve().parents[2] / "sites"
TRI = DEFAULT_SITE.positions_m(2)  # the thesis triangle
CROSS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
FIVE = load_site(SITES / "lab-5-anchors.yaml").positions_m(2)
SIGMA = 0.023


def exact(anchors: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.asarray(np.linalg.norm(anchors - p, axis=1), dtype=np.float64)


# ---------------------------------------------------------------- analytic cases


@pytest.mark.parametrize("method", METHODS)
def test_every_method_recovers_an_exact_fix(method: str) -> None:
    p = np.array([0.7, 1.2])
    res = locate(TRI, exact(TRI, p), method=method)
    tol = 5e-3 if method == "centroid" else 1e-12
    np.testing.assert_allclose(res.position, p, atol=tol)
    assert res.anchors_used == (0, 1, 2)
    assert res.dof == 1
    assert not res.suspect


def test_lls_matches_the_reference_linear_system() -> None:
    rng = np.random.default_rng(0)
    p = np.array([0.3, -0.2])
    r = exact(CROSS, p) + rng.normal(0, 0.05, 4)
    # 2 (a_i - a_0)^T x = r_0^2 - r_i^2 + |a_i|^2 - |a_0|^2   (thesis 2.5.1)
    a_mat = 2 * (CROSS[1:] - CROSS[0])
    b = r[0] ** 2 - r[1:] ** 2 + (CROSS[1:] ** 2).sum(1) - (CROSS[0] ** 2).sum()
    ref = np.linalg.lstsq(a_mat, b, rcond=None)[0]
    res = locate(CROSS, r, method="lls")
    np.testing.assert_allclose(res.position, ref, atol=1e-12)
    assert res.method == "lls" and res.iterations == 0


def test_lls_uses_qr_when_ill_conditioned() -> None:
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [2.0, 0.003]])  # 3 mm off a line
    loc = Locator(anchors)
    assert {"ill_conditioned", "collinear"} <= loc.geometry_flags
    p = np.array([1.0, 2.0])
    res = loc.locate(exact(anchors, p), method="lls")
    np.testing.assert_allclose(res.position, p, atol=1e-9)
    assert {"ill_conditioned", "collinear"} <= res.flags


def test_ml_symmetric_case_is_analytic() -> None:
    r = np.full(4, 1.1)  # inconsistent: every range 0.1 m long
    res = locate(CROSS, r, sigmas=np.full(4, 0.05), method="ml")
    np.testing.assert_allclose(res.position, [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(res.residuals_m, 0.1, atol=1e-12)
    assert res.chi2 == pytest.approx(4 * (0.1 / 0.05) ** 2)
    assert res.dof == 2 and res.suspect  # chi2 = 16 with 2 dof
    # J rows are +-x, +-y: J^T W J = 2 / s^2 I, so the covariance is s^2 / 2 I.
    np.testing.assert_allclose(res.covariance, np.eye(2) * 0.05**2 / 2, rtol=1e-9)
    assert res.gdop == pytest.approx(1.0)


def test_ml_converges_to_1e12_for_exact_ranges() -> None:
    p = np.array([2.7, 4.6])  # outside the triangle
    res = Locator(TRI).locate(exact(TRI, p), method="ml")
    assert np.max(np.abs(res.position - p)) < 1e-12
    assert "not_converged" not in res.flags


def test_ml_matches_scipy_least_squares() -> None:
    optimize = pytest.importorskip("scipy.optimize")
    rng = np.random.default_rng(0)
    p = np.array([-1.0, 3.0])
    s = np.array([0.02, 0.03, 0.05, 0.04, 0.02])
    r = exact(FIVE, p) + rng.normal(0, s)
    ref = optimize.least_squares(
        lambda x: (r - np.linalg.norm(FIVE - x, axis=1)) / s, p + 0.1, xtol=1e-15, ftol=1e-15
    ).x
    res = locate(FIVE, r, s, method="ml")
    np.testing.assert_allclose(res.position, ref, atol=1e-9)


def test_gauss_newton_reports_non_convergence() -> None:
    rows = [tuple(a) for a in TRI.tolist()]
    r = exact(TRI, np.array([0.5, 1.0])).tolist()
    _, it, ok = _gauss_newton(rows, r, [1.0] * 3, [30.0, -20.0], 1e-12, max_iter=1)
    assert (it, ok) == (1, False)


def test_gc_satisfies_the_disc_constraints() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        p = rng.uniform([-2, 0.5], [2, 3])
        r = exact(TRI, p) + rng.normal(0, SIGMA, 3) + 0.03  # long-biased: a common area
        res = locate(TRI, r, method="gc")
        assert np.all(np.linalg.norm(TRI - res.position, axis=1) <= r + 1e-6)
        assert "no_common_area" not in res.flags


def test_gc_repairs_circles_that_do_not_meet() -> None:
    p = np.array([0.0, 1.3])
    r = exact(TRI, p)
    r[:2] = 1.0  # anchors 101 and 103 are 4.6 m apart: 1 + 1 < 4.6
    res = locate(TRI, r, method="gc")
    assert "ranges_corrected" in res.flags
    assert np.all(np.isfinite(res.position))
    plain = locate(TRI, r, method="ml")
    assert "ranges_corrected" not in plain.flags


def test_gc_and_centroid_flag_no_common_area() -> None:
    # Each pair of discs overlaps near its edge midpoint, but the triangle's centre is
    # 2.656 m from every anchor: no point lies in all three (discs or annuli).
    tri = np.array([[-2.3, 0.0], [2.3, 0.0], [0.0, 2.3 * math.sqrt(3.0)]])  # exact
    r = np.full(3, 2.4)
    gc = locate(tri, r, method="gc")
    assert "no_common_area" in gc.flags
    cca = locate(tri, r, method="centroid")
    assert "no_common_area" in cca.flags
    # By symmetry, the mean of the three inner pairwise intersections is the centroid.
    np.testing.assert_allclose(cca.position, tri.mean(axis=0), atol=1e-9)


def test_centroid_symmetric_case() -> None:
    anchors = np.array([[-2.0, 0.0], [2.0, 0.0], [0.0, 3.0]])
    p = np.array([0.0, 1.0])
    res = locate(anchors, exact(anchors, p), method="centroid")
    assert abs(res.position[0]) < 1e-9  # the window and grid are symmetric in x
    assert abs(res.position[1] - 1.0) < 5e-3
    assert res.method == "centroid"


def test_centroid_is_2d_only() -> None:
    a3 = np.array([[0, 0, 0], [4, 0, 1], [0, 4, 2], [4, 4, 0.5]], dtype=float)
    with pytest.raises(GeometryError, match="2-D only"):
        locate(a3, exact(a3, np.array([1.0, 1.0, 1.0])), method="centroid")


def test_centroid_accuracy_with_noise() -> None:
    rng = np.random.default_rng(0)
    loc = Locator(TRI)
    err2 = []
    for _ in range(200):
        p = rng.uniform([-1.5, 0.5], [1.5, 2.5])
        res = loc.locate(exact(TRI, p) + rng.normal(0, SIGMA, 3), method="centroid")
        err2.append(np.sum((res.position - p) ** 2))
    assert math.sqrt(np.mean(err2)) < 0.05  # the thesis's disc CCA was 159 / 200 mm off


# ---------------------------------------------------------------- robust, auto


def liar_ranges(anchors: np.ndarray, p: np.ndarray, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    r = exact(anchors, p) + rng.normal(0, SIGMA, len(anchors))
    r[k] += 0.300
    return r


def test_robust_finds_a_300mm_liar_among_five() -> None:
    p = np.array([0.5, 1.5])
    res = locate(FIVE, liar_ranges(FIVE, p, 2, 0), method="robust")
    assert "outlier_removed" in res.flags and not res.suspect
    assert res.anchors_used == (0, 1, 3, 4)
    assert res.dof == 2
    assert res.residuals_m.shape == (5,)
    assert res.residuals_m[2] == pytest.approx(0.3, abs=0.08)  # the liar's bias shows
    honest = crlb_rmse(np.delete(FIVE, 2, axis=0), p, SIGMA)
    assert np.linalg.norm(res.position - p) < 4 * honest
    ml = locate(FIVE, liar_ranges(FIVE, p, 2, 0), method="ml")
    assert ml.suspect and np.linalg.norm(ml.position - p) > 0.05


def test_robust_identifies_the_liar_almost_always_with_five() -> None:
    rng = np.random.default_rng(0)
    loc = Locator(FIVE)
    hits = 0
    trials = 100
    for t in range(trials):
        p = rng.uniform([-3.5, -0.5], [3.5, 4.5])
        k = t % 5
        res = loc.locate(liar_ranges(FIVE, p, k, t), method="auto")
        assert res.method == "robust"
        hits += "outlier_removed" in res.flags and k not in res.anchors_used
    assert hits >= 0.95 * trials


def test_robust_with_honest_ranges_is_ml() -> None:
    rng = np.random.default_rng(0)
    r = exact(FIVE, np.array([1.0, 1.0])) + rng.normal(0, SIGMA, 5)
    a = locate(FIVE, r, method="robust")
    b = locate(FIVE, r, method="ml")
    np.testing.assert_array_equal(a.position, b.position)
    assert a.flags == b.flags == frozenset()


def test_three_anchors_detect_but_cannot_locate_a_liar() -> None:
    p = np.array([0.0, 1.3])  # the triangle's centre: the bias is well observed
    r = liar_ranges(TRI, p, 0, 0)
    for method in ("ml", "robust", "auto"):
        res = locate(TRI, r, method=method)
        assert res.suspect
        assert "outlier_removed" not in res.flags
        assert res.anchors_used == (0, 1, 2)


def test_four_anchors_never_confidently_wrong_often() -> None:
    rng = np.random.default_rng(0)
    four = FIVE[:4]
    loc = Locator(four)
    confident_wrong = 0
    trials = 200
    for t in range(trials):
        p = rng.uniform([-3.5, -0.5], [3.5, 4.5])
        k = t % 4
        res = loc.locate(liar_ranges(four, p, k, t), method="robust")
        e = res.position - p
        wrong = float(e @ np.linalg.solve(res.covariance, e)) > 13.8
        confident_wrong += wrong and not res.suspect
    assert confident_wrong <= 0.03 * trials


def test_robust_removes_two_liars_among_eight() -> None:
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    eight = np.stack([5 * np.cos(ang), 5 * np.sin(ang)], axis=1)
    p = np.array([0.4, -0.3])
    rng = np.random.default_rng(0)
    r = exact(eight, p) + rng.normal(0, SIGMA, 8)
    r[1] += 1.0
    r[6] += 0.6
    res = locate(eight, r, method="robust")
    assert "outlier_removed" in res.flags and not res.suspect
    assert 1 not in res.anchors_used and 6 not in res.anchors_used
    assert np.linalg.norm(res.position - p) < 0.1


def test_auto_rule() -> None:
    assert locate(TRI, exact(TRI, np.array([0.0, 1.0]))).method == "ml"
    assert locate(FIVE, exact(FIVE, np.array([0.0, 1.0]))).method == "robust"
    line = np.array([[0.0, 0.0], [2.0, 0.001], [4.0, 0.0], [6.0, 0.002]])
    res = locate(line, exact(line, np.array([3.0, 2.0])))
    assert res.method == "ml" and "collinear" in res.flags


# ---------------------------------------------------------------- degenerate input


def test_collinear_anchors_raise() -> None:
    with pytest.raises(GeometryError, match="collinear.*mirror"):
        Locator(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))


def test_coplanar_anchors_in_3d_raise() -> None:
    a = np.array([[0, 0, 1], [4, 0, 1], [0, 4, 1], [4, 4, 1]], dtype=float)
    with pytest.raises(GeometryError, match="coplanar.*locate_on_site"):
        Locator(a)


def test_three_anchors_in_3d_raise_clearly() -> None:
    with pytest.raises(GeometryError, match="two mirror solutions"):
        locate(np.array([[0, 0, 1], [4, 0, 1], [0, 4, 2]], dtype=float), [1.0, 2.0, 3.0])


def test_too_few_anchors() -> None:
    with pytest.raises(GeometryError, match="2-D needs at least 3 anchors; got 2"):
        locate(np.array([[0.0, 0.0], [1.0, 0.0]]), [1.0, 1.0])


@pytest.mark.parametrize(
    ("bad", "text"),
    [(math.nan, r"ranges\[1\] = nan"), (-0.5, r"ranges\[1\] = -0.5"),
     (math.inf, r"ranges\[1\] = inf")],
)
def test_bad_ranges_name_the_index(bad: float, text: str) -> None:
    with pytest.raises(GeometryError, match=text):
        locate(TRI, [1.0, bad, 2.0])


def test_shape_mismatches_say_expected_and_got() -> None:
    with pytest.raises(GeometryError, match=r"ranges must have shape \(3,\).*got \(2,\)"):
        locate(TRI, [1.0, 2.0])
    with pytest.raises(GeometryError, match=r"sigmas must have shape \(3,\).*got \(4,\)"):
        locate(TRI, [1.0, 2.0, 3.0], sigmas=[0.1] * 4)
    with pytest.raises(GeometryError, match=r"\(N, 2\) or \(N, 3\).*got shape \(3, 4\)"):
        locate(np.zeros((3, 4)), [1.0, 2.0, 3.0])
    with pytest.raises(GeometryError, match="anchor 1 has a non-finite"):
        locate(np.array([[0, 0], [np.nan, 1], [1, 0]]), [1.0, 2.0, 3.0])


def test_bad_sigmas_and_method() -> None:
    with pytest.raises(GeometryError, match=r"sigmas\[2\] = 0.0"):
        locate(TRI, [2.0, 2.0, 2.0], sigmas=[0.1, 0.1, 0.0])
    with pytest.raises(GeometryError, match="unknown method 'best'"):
        locate(TRI, [2.0, 2.0, 2.0], method="best")
    with pytest.raises(ValueError, match="alpha"):
        Locator(TRI, alpha=1.5)


def test_scalar_sigma_and_default_sigma() -> None:
    r = exact(TRI, np.array([0.1, 0.2])) + np.array([0.01, -0.01, 0.02])
    a = locate(TRI, r, sigmas=DEFAULT_SIGMA_M)
    b = locate(TRI, r)
    np.testing.assert_array_equal(a.position, b.position)
    assert a.chi2 == b.chi2


def test_inputs_are_not_modified_and_results_are_frozen() -> None:
    anchors = FIVE.copy()
    r = liar_ranges(FIVE, np.array([0.0, 1.0]), 1, 0)
    s = np.full(5, SIGMA)
    before = (anchors.copy(), r.copy(), s.copy())
    for method in METHODS:
        res = locate(anchors, r, s, method=method)
        for arr in (res.position, res.covariance, res.residuals_m):
            with pytest.raises(ValueError):
                arr[0] = 1.0
    np.testing.assert_array_equal(anchors, before[0])
    np.testing.assert_array_equal(r, before[1])
    np.testing.assert_array_equal(s, before[2])
    with pytest.raises(AttributeError):
        res.method = "x"  # type: ignore[misc]
    loc = Locator(anchors)
    anchors[0, 0] = 99.0  # the Locator keeps its own copy
    assert loc.anchors[0, 0] == FIVE[0, 0]


# ---------------------------------------------------------------- statistics and bounds


def test_chi2_sf_matches_scipy() -> None:
    stats = pytest.importorskip("scipy.stats")
    for dof in range(1, 9):
        for x in (0.0, 0.01, 0.5, 1.0, 3.84, 6.63, 13.8, 40.0):
            assert chi2_sf(x, dof) == pytest.approx(stats.chi2.sf(x, dof), rel=1e-10, abs=1e-300)
    with pytest.raises(ValueError):
        chi2_sf(1.0, 0)


def test_crlb_symmetric_case() -> None:
    c = crlb(CROSS, [0.0, 0.0], SIGMA)
    np.testing.assert_allclose(c, np.eye(2) * SIGMA**2 / 2)
    assert crlb_rmse(CROSS, [0.0, 0.0], SIGMA) == pytest.approx(SIGMA)
    per = crlb(CROSS, [0.0, 0.0], [0.01, 0.01, 0.02, 0.02])
    np.testing.assert_allclose(np.diag(per), [0.01**2 / 2, 0.02**2 / 2])
    assert gdop(CROSS, [0.0, 0.0]) == pytest.approx(1.0)


def test_crlb_3d_and_gdop_relation() -> None:
    a = np.array([[0, 0, 0], [4, 0, 1], [0, 4, 2], [4, 4, 0.5]], dtype=float)
    x = np.array([1.0, 2.0, 1.5])
    assert math.sqrt(np.trace(crlb(a, x, SIGMA))) == pytest.approx(SIGMA * gdop(a, x))


def test_equilateral_centre_has_the_smallest_gdop() -> None:
    centre = TRI.mean(axis=0)
    g0 = gdop(TRI, centre)
    assert g0 == pytest.approx(math.sqrt(4.0 / 3.0))  # H^T H = 1.5 I
    rng = np.random.default_rng(0)
    for p in rng.uniform([-2.0, 0.0], [2.0, 3.9], (50, 2)):
        assert gdop(TRI, p) >= g0 - 1e-12


def test_singular_geometry() -> None:
    two = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert gdop(two, [2.0, 0.0]) == math.inf
    with pytest.raises(GeometryError, match="no Cramer-Rao bound"):
        crlb(two, [2.0, 0.0], SIGMA)
    with pytest.raises(GeometryError, match=r"position must have shape \(2,\)"):
        gdop(TRI, [1.0, 2.0, 3.0])


def test_gdop_grid_matches_pointwise_and_height() -> None:
    xs = np.linspace(-3, 3, 7)
    ys = np.linspace(-1, 5, 5)
    g = gdop_grid(TRI, xs, ys)
    assert g.shape == (5, 7)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            assert g[i, j] == pytest.approx(gdop(TRI, [x, y]))
    dz = DEFAULT_SITE.height_offsets_m()
    gz = gdop_grid(TRI, xs, ys, dz_m=dz)
    # Independent check: horizontal rows of the 3-D unit vectors.
    x, y = 0.5, 2.0
    d3 = np.column_stack([x - TRI[:, 0], y - TRI[:, 1], dz])
    h = d3[:, :2] / np.linalg.norm(d3, axis=1)[:, None]
    ref = math.sqrt(np.trace(np.linalg.inv(h.T @ h)))
    assert gdop_grid(TRI, [x], [y], dz)[0, 0] == pytest.approx(ref)
    assert np.all(gz >= g - 1e-12)  # height only loses horizontal information
    # On an anchor with no height offset its row carries no direction: not a crash.
    on = gdop_grid(TRI, [TRI[0, 0]], [TRI[0, 1]])
    assert np.isfinite(on[0, 0])


def test_result_properties() -> None:
    res = locate(TRI, exact(TRI, np.array([0.0, 1.0])))
    assert isinstance(res, LocateResult)
    assert res.used_anchor_ids == () and not res.suspect
    assert res.p_value == pytest.approx(1.0)


# ---------------------------------------------------------------- site level


def three_d_ranges(p_xy: np.ndarray) -> dict[int, float]:
    xyz = DEFAULT_SITE.positions_m(3)
    rover = np.array([p_xy[0], p_xy[1], DEFAULT_SITE.rover_antenna_height_m])
    return {a.id: float(np.linalg.norm(xyz[i] - rover)) for i, a in
            enumerate(DEFAULT_SITE.anchors)}


def test_locate_on_site_solves_in_2d_with_heights() -> None:
    p = np.array([0.5, 1.0])
    ranges = three_d_ranges(p)
    res = locate_on_site(DEFAULT_SITE, ranges)
    np.testing.assert_allclose(res.position, p, atol=1e-9)
    assert res.anchor_ids == (101, 103, 106)
    assert res.used_anchor_ids == (101, 103, 106)
    assert not res.suspect
    # Without the height correction the 3-D ranges do not fit a 2-D point: chi2 says so.
    flat = locate(TRI, list(ranges.values()))
    assert flat.suspect


def test_locate_on_site_subsets_and_ids() -> None:
    lab = load_site(SITES / "lab-5-anchors.yaml")
    xyz = lab.positions_m(3)
    rover = np.array([0.2, 1.1, 0.25])
    ranges = {a.id: float(np.linalg.norm(xyz[i] - rover)) for i, a in enumerate(lab.anchors)}
    del ranges[104]
    shuffled = dict(reversed(list(ranges.items())))
    sl = SiteLocator(lab)
    res = sl.locate(shuffled, {106: 0.05})
    np.testing.assert_allclose(res.position, rover[:2], atol=1e-9)
    assert res.anchor_ids == (101, 103, 105, 106)  # site order, whatever the dict order
    assert res.method == "robust"


def test_locate_on_site_clamps_a_range_below_the_height() -> None:
    ranges = three_d_ranges(np.array([-2.3, 0.0]))  # right under anchor 101
    ranges[101] = 0.70  # shorter than the 0.75 m height offset
    res = locate_on_site(DEFAULT_SITE, ranges)
    assert "range_below_height" in res.flags
    assert np.linalg.norm(res.position - [-2.3, 0.0]) < 0.2


def test_locate_on_site_errors() -> None:
    ranges = three_d_ranges(np.array([0.0, 1.0]))
    with pytest.raises(UnknownAnchorError, match="anchor 104"):
        locate_on_site(DEFAULT_SITE, {**ranges, 104: 2.0})
    with pytest.raises(UnknownAnchorError, match="anchor 7"):
        locate_on_site(DEFAULT_SITE, ranges, {7: 0.1})
    with pytest.raises(GeometryError, match="at least 3 anchors; got 2 \\(101, 103\\)"):
        locate_on_site(DEFAULT_SITE, {101: 2.0, 103: 2.0})
    with pytest.raises(GeometryError, match="anchor 103 = nan"):
        locate_on_site(DEFAULT_SITE, {**ranges, 103: math.nan})
    with pytest.raises(GeometryError, match="sigma of anchor 101"):
        locate_on_site(DEFAULT_SITE, ranges, {101: -1.0})


@pytest.mark.parametrize("site_file", ["default.yaml", "lab-5-anchors.yaml"])
def test_site_lls_point_is_the_lls_fix_bit_for_bit(site_file: str) -> None:
    site = load_site(SITES / site_file)
    xyz = site.positions_m(3)
    rng = np.random.default_rng(7)
    sl = SiteLocator(site)
    for _ in range(50):
        rover = np.array([*rng.uniform(-2.0, 2.0, 2), site.rover_antenna_height_m])
        ranges = {a.id: float(np.linalg.norm(xyz[i] - rover)) + float(rng.normal(0, 0.03))
                  for i, a in enumerate(site.anchors)}
        if len(ranges) > 3 and rng.random() < 0.3:  # a subset, in another order
            del ranges[site.anchors[0].id]
            ranges = dict(reversed(list(ranges.items())))
        if rng.random() < 0.2:
            ranges[site.anchors[-1].id] = 0.1  # below its height: clamped the same way
        x, y = sl.lls_point(ranges)
        full = sl.locate(ranges, method="lls").position
        assert (x, y) == (float(full[0]), float(full[1]))
        assert type(x) is float and type(y) is float


def test_site_lls_point_errors_match_locate() -> None:
    ranges = three_d_ranges(np.array([0.0, 1.0]))
    sl = SiteLocator(DEFAULT_SITE)
    with pytest.raises(UnknownAnchorError, match="anchor 104"):
        sl.lls_point({**ranges, 104: 2.0})
    with pytest.raises(GeometryError, match="at least 3 anchors; got 2 \\(101, 103\\)"):
        sl.lls_point({101: 2.0, 103: 2.0})
    with pytest.raises(GeometryError, match="anchor 103 = inf"):
        sl.lls_point({**ranges, 103: math.inf})
