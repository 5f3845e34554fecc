"""Fixes on a surveyed site: 3-D ranges keyed by anchor id to a 2-D ``LocateResult``.

This module owns the step from a ``nav.site.Site`` and its anchor ids to the array solver:
each 3-D range is projected on the rover's plane with the site's height offsets
(``ranging.horizontal_range``), the rover is solved in 2-D by a cached ``Locator`` per
anchor subset, and the result names its rows by site id (``anchor_ids``). It is the only
part of the package that knows about sites, so the solver stays arrays in, arrays out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from rover_tui.errors import GeometryError
from rover_tui.nav.ranging import horizontal_range, horizontal_range_m
from rover_tui.nav.site import Site
from rover_tui.nav.trilateration.bounds import crlb_rmse
from rover_tui.nav.trilateration.common import CHI2_ALPHA, DEFAULT_SIGMA_M, LocateResult
from rover_tui.nav.trilateration.locator import Locator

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
        self._dz_m: list[float] = self._dz.tolist()  # lls_point: floats, not array items
        self._locators: dict[tuple[int, ...], Locator] = {}

    def locate(
        self,
        ranges_by_anchor_id: Mapping[int, float],
        sigmas_by_anchor_id: Mapping[int, float] | None = None,
        method: str = "auto",
    ) -> LocateResult:
        rows, ids = self._rows(ranges_by_anchor_id)
        if sigmas_by_anchor_id is not None:
            for aid in sigmas_by_anchor_id:
                self.site.index_of(aid)
        h = np.empty(len(rows))
        sh = np.empty(len(rows))
        clamped = False
        for k, (row, aid) in enumerate(zip(rows, ids, strict=True)):
            r = _range_of(ranges_by_anchor_id, aid)
            s = (
                DEFAULT_SIGMA_M
                if sigmas_by_anchor_id is None
                else float(sigmas_by_anchor_id.get(aid, DEFAULT_SIGMA_M))
            )
            if not (math.isfinite(s) and s > 0.0):
                raise GeometryError(f"sigma of anchor {aid} = {s} is not a finite, positive sigma")
            hr = horizontal_range(r, float(self._dz[row]), s)
            h[k], sh[k] = hr.range_m, hr.sigma_m
            clamped |= hr.clamped
        res = self._locator(rows).locate(h, sh, method)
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

    def lls_point(self, ranges_by_anchor_id: Mapping[int, float]) -> tuple[float, float]:
        """The (x, y) of ``locate(ranges, method="lls")``, the same bits, without its
        statistics: a tenth of the cost, for the runner's telemetry fix at a few Hz."""
        rows, ids = self._rows(ranges_by_anchor_id)
        h = [horizontal_range_m(_range_of(ranges_by_anchor_id, aid), self._dz_m[row])
             for row, aid in zip(rows, ids, strict=True)]
        x, y = self._locator(rows).lls_point(h)
        return x, y

    def _rows(self, ranges_by_anchor_id: Mapping[int, float]) -> tuple[list[int], tuple[int, ...]]:
        """The site rows of the anchors ranged, sorted, and their ids (at least three)."""
        rows = sorted(self.site.index_of(aid) for aid in ranges_by_anchor_id)
        ids = tuple(self.site.anchors[i].id for i in rows)
        if len(rows) < 3:
            raise GeometryError(
                f"a 2-D fix needs ranges to at least 3 anchors; got {len(rows)}"
                f" ({', '.join(map(str, ids)) or 'none'})"
            )
        return rows, ids

    def _locator(self, rows: list[int]) -> Locator:
        key = tuple(rows)
        loc = self._locators.get(key)
        if loc is None:
            loc = self._locators[key] = Locator(self._xy[rows], alpha=self.alpha)
        return loc


def _range_of(ranges_by_anchor_id: Mapping[int, float], aid: int) -> float:
    """The range to ``aid`` as a float; GeometryError unless finite and >= 0."""
    r = float(ranges_by_anchor_id[aid])
    if not (math.isfinite(r) and r >= 0.0):
        raise GeometryError(f"range to anchor {aid} = {r} is not a finite, non-negative distance")
    return r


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


def predicted_error_m(
    site: Site, x_m: float, y_m: float, sigma_m: float = DEFAULT_SIGMA_M
) -> float | None:
    """Predicted 1-σ horizontal position error at (x, y): ``crlb_rmse`` in metres.

    The rover is solved in plan view from horizontal ranges sqrt(r^2 - dz^2), so a range
    error sigma becomes sigma * r / rho in the horizontal range (r slant, rho horizontal
    distance); the plan-view CRLB with those per-anchor sigmas equals sigma times the
    height-aware GDOP of the map. An anchor straight overhead (rho = 0) gives no
    horizontal information and is left out. None where the bound does not exist.
    """
    anchors = site.positions_m(2)
    p = np.array([x_m, y_m], dtype=np.float64)
    rho = np.linalg.norm(anchors - p, axis=1)
    keep = rho > 1e-9
    if int(keep.sum()) < 2:
        return None
    dz = site.height_offsets_m()[keep]
    slant = np.sqrt(rho[keep] ** 2 + dz**2)
    sigmas = sigma_m * slant / rho[keep]
    try:
        return crlb_rmse(anchors[keep], p, sigmas)
    except GeometryError:
        return None
