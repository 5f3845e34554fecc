"""Geometry bounds of a fix: the Cramer-Rao bound, GDOP at a point, and GDOP maps of a site.

This module owns what the anchor layout allows before any range is measured: ``crlb`` =
(H^T Sigma^-1 H)^-1 with H_i = (x - a_i)^T / |x - a_i| (the best covariance an unbiased
solver can reach with Gaussian range errors), ``crlb_rmse``, ``gdop`` = sqrt(tr (H^T H)^-1)
(thesis 2.2.1: the equilateral layout minimises it), and ``gdop_grid``, the horizontal GDOP
over a grid with each anchor's height above the rover's antenna, for the TUI's placement
map and the benchmarks. It needs no solver, only the packed-matrix helpers of ``core``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from rover_tui.errors import GeometryError
from rover_tui.nav.trilateration.common import _check_sigmas, _FloatArray
from rover_tui.nav.trilateration.core import _full, _inv_packed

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
