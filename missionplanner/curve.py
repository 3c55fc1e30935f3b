"""NURBS paths (paper III-A, eqs. 1–2): degree 2, clamped uniform knots, per-point weights.

Everything here works on whole populations: ``control`` is ``(P, n, 3)`` (P curves of n control
points), parameters ``u`` lie in [0, 1]. The B-spline basis follows Piegl & Tiller (The NURBS Book,
algorithms A2.1/A2.2), vectorised over ``u``; a curve is ``C(u) = Σ R_i(u) P_i`` with the rational
basis ``R_i = N_i w_i / Σ_j N_j w_j``, so one precomputed ``R`` evaluates a population in one
matrix product. geomdl is the reference in the tests.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

DEGREE = 2  # paper III-A: p = 2


def clamped_uniform_knots(n_control: int, degree: int = DEGREE) -> NDArray[np.float64]:
    """The clamped uniform knot vector of ``n_control`` points: ``degree + 1`` zeros, evenly spaced
    inner knots, ``degree + 1`` ones (``n_control + degree + 1`` knots, as geomdl generates them)."""
    _check_counts(n_control, degree)
    inner = np.arange(1, n_control - degree) / (n_control - degree)
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


def basis_functions(n_control: int, u: NDArray[np.floating], *, degree: int = DEGREE
                    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The non-zero B-spline basis functions at every ``u`` (any shape).

    Returns
    -------
    span, values
        ``span[...]`` is the knot span index s (``u`` in [t_s, t_s+1), the last span for u = 1) and
        ``values[..., j]`` is N_{s-degree+j, degree}(u), j = 0..degree; all other N are zero.
    """
    uu = _check_parameters(u)
    _check_counts(n_control, degree)
    # Uniform inner knots: the span follows from arithmetic, no search needed.
    span = np.floor(uu * (n_control - degree)).astype(np.int64) + degree
    np.clip(span, degree, n_control - 1, out=span)
    return _basis_functions_in_span(n_control, uu, span, degree=degree)


def _basis_functions_in_span(n_control: int, u: NDArray[np.float64], span: NDArray[np.int64], *,
                             degree: int = DEGREE) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """A2.2 for given spans (the polynomial pieces, also at the span's closing knot)."""
    knots = clamped_uniform_knots(n_control, degree)
    vals = np.empty(u.shape + (degree + 1,), dtype=np.float64)
    vals[..., 0] = 1.0
    left = np.empty_like(vals)
    right = np.empty_like(vals)
    for j in range(1, degree + 1):
        left[..., j] = u - knots[span + 1 - j]
        right[..., j] = knots[span + j] - u
        saved = np.zeros(u.shape)
        for r in range(j):
            temp = vals[..., r] / (right[..., r + 1] + left[..., j - r])
            vals[..., r] = saved + right[..., r + 1] * temp
            saved = left[..., j - r] * temp
        vals[..., j] = saved
    return span, vals


def basis_matrix(n_control: int, u: NDArray[np.floating], *, degree: int = DEGREE) -> NDArray[np.float64]:
    """B-spline basis N_{i,p}(u): row k holds all ``n_control`` functions at ``u[k]``.

    Returns
    -------
    ndarray
        ``(len(u), n_control)``; each row sums to 1 (partition of unity).
    """
    uu = _check_parameters(u).reshape(-1)
    span, vals = basis_functions(n_control, uu, degree=degree)
    out = np.zeros((uu.size, n_control))
    cols = span[:, None] - degree + np.arange(degree + 1)
    np.put_along_axis(out, cols, vals, axis=1)
    return out


def basis_derivative_matrix(n_control: int, u: NDArray[np.floating], *, degree: int = DEGREE
                            ) -> NDArray[np.float64]:
    """First derivatives dN_{i,p}/du, ``(len(u), n_control)`` (The NURBS Book, eq. 2.7)."""
    uu = _check_parameters(u).reshape(-1)
    knots = clamped_uniform_knots(n_control, degree)
    lower = _basis_on_knots(knots, degree - 1, uu)                     # (m, n + 1)
    out = np.zeros((uu.size, n_control))
    for i in range(n_control):
        a = knots[i + degree] - knots[i]
        b = knots[i + degree + 1] - knots[i + 1]
        if a > 0:
            out[:, i] += degree / a * lower[:, i]
        if b > 0:
            out[:, i] -= degree / b * lower[:, i + 1]
    return out


def rational_basis_derivative(n_control: int, u: NDArray[np.floating], weights: NDArray[np.floating], *,
                              degree: int = DEGREE) -> NDArray[np.float64]:
    """dR_i/du of the rational basis, ``(len(u), n_control)``: C'(u) = Σ R_i'(u) P_i."""
    w = _check_weights(weights, n_control)
    if w.ndim != 1:
        raise InputError(f"rational_basis_derivative: weights must be one vector of {n_control}")
    nw = basis_matrix(n_control, u, degree=degree) * w
    dnw = basis_derivative_matrix(n_control, u, degree=degree) * w
    total = nw.sum(axis=1, keepdims=True)
    return (dnw * total - nw * dnw.sum(axis=1, keepdims=True)) / total ** 2


def rational_basis(n_control: int, u: NDArray[np.floating], weights: NDArray[np.floating], *,
                   degree: int = DEGREE) -> NDArray[np.float64]:
    """Rational basis R_i(u) = N_i(u) w_i / Σ_j N_j(u) w_j, ``(len(u), n_control)``."""
    w = _check_weights(weights, n_control)
    if w.ndim != 1:
        raise InputError(f"rational_basis: weights must be one vector of {n_control}, got shape {w.shape}")
    nw = basis_matrix(n_control, u, degree=degree) * w
    return nw / nw.sum(axis=1, keepdims=True)


def evaluate_curves(control: NDArray[np.floating], weights: NDArray[np.floating],
                    u: NDArray[np.floating]) -> NDArray[np.float64]:
    """Points of a population of NURBS curves (degree 2) at the same parameters.

    Parameters
    ----------
    control
        ``(P, n, 3)`` control points (a single curve ``(n, 3)`` is accepted).
    weights
        ``(n,)`` weights shared by all curves, or ``(P, n)`` one row per curve.
    u
        ``(m,)`` parameters in [0, 1].

    Returns
    -------
    ndarray
        ``(P, m, 3)`` (``(m, 3)`` for a single curve).

    Examples
    --------
    The knots of a five-point curve, and a straight three-point line evaluated at its ends and middle:

    >>> import numpy as np
    >>> clamped_uniform_knots(5).tolist()
    [0.0, 0.0, 0.0, 0.3333333333333333, 0.6666666666666666, 1.0, 1.0, 1.0]
    >>> line = np.array([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]])
    >>> evaluate_curves(line, np.ones(3), np.array([0.0, 0.5, 1.0]))[0, :, 0].tolist()
    [0.0, 1.0, 2.0]
    """
    ctrl, single = _check_control(control)
    n = ctrl.shape[1]
    w = _check_weights(weights, n)
    if w.ndim == 1:
        # One (m, n) @ (n, 3P) product for the whole population.
        r = rational_basis(n, u, w)
        flat = ctrl.transpose(1, 0, 2).reshape(n, -1)
        out = (r @ flat).reshape(r.shape[0], ctrl.shape[0], 3).transpose(1, 0, 2)
    else:
        if w.shape[0] != ctrl.shape[0]:
            raise InputError(f"evaluate_curves: {w.shape[0]} weight rows for {ctrl.shape[0]} curves")
        nb = basis_matrix(n, u)
        nw = nb[None, :, :] * w[:, None, :]
        out = np.matmul(nw / nw.sum(axis=2, keepdims=True), ctrl)
    return np.ascontiguousarray(out[0] if single else out)


def span_polynomials(control: NDArray[np.floating], weights: NDArray[np.floating]) -> NDArray[np.float64]:
    """Each curve's homogeneous form (w x, w y, w z, w) as a polynomial on every knot span.

    On span j (u from j/(n−p) to (j+1)/(n−p)) a degree-p NURBS numerator and denominator are
    polynomials of degree p in the local parameter t ∈ [0, 1]; their coefficients are fitted
    exactly through p + 1 points per span.

    Returns
    -------
    ndarray
        ``(P, n − p, p + 1, 4)``: coefficient k of t^k on span j of curve P.
    """
    ctrl, _ = _check_control(control)
    p_count, n, _ = ctrl.shape
    w = _check_weights(weights, n)
    spans = n - DEGREE
    nodes = np.arange(DEGREE + 1) / DEGREE                                 # local t of the fit
    u = ((np.arange(spans)[:, None] + nodes[None, :]) / spans).reshape(-1)
    # The end node t = 1 of a span is the next span's start: the fit must still use this span's
    # polynomial pieces, so the span is given, not looked up.
    own = np.repeat(np.arange(spans) + DEGREE, DEGREE + 1)
    _, vals = _basis_functions_in_span(n, u, own)
    wp = np.broadcast_to(w, (p_count, n))
    hom = np.empty((p_count, n, 4))
    hom[..., :3] = ctrl * wp[..., None]
    hom[..., 3] = wp
    cols = own[:, None] - DEGREE + np.arange(DEGREE + 1)                   # (S·(p+1), p+1)
    values = np.einsum("rj,prjc->prc", vals, hom[:, cols])                 # (P, S·(p+1), 4)
    vander = nodes[:, None] ** np.arange(DEGREE + 1)[None, :]
    coef = np.einsum("ki,psic->pskc", np.linalg.inv(vander),
                     values.reshape(p_count, spans, DEGREE + 1, 4))
    return np.ascontiguousarray(coef)


def evaluate_curves_at(control: NDArray[np.floating], weights: NDArray[np.floating],
                       u: NDArray[np.floating], *, polynomials: NDArray[np.float64] | None = None
                       ) -> NDArray[np.float64]:
    """Points of each curve at its own parameters: ``u`` is ``(P, K)``, the result ``(P, K, 3)``.

    Each point costs one gather of its span's polynomial (`span_polynomials`, pass them in when
    already computed) and a Horner step, O(P K) whatever the number of control points.
    """
    ctrl, _ = _check_control(control)
    p_count, n, _ = ctrl.shape
    uu = _check_parameters(u)
    if uu.ndim != 2 or uu.shape[0] != p_count:
        raise InputError(f"evaluate_curves_at: u must be (P, K) with P = {p_count}, got {uu.shape}")
    coef = span_polynomials(ctrl, weights) if polynomials is None else polynomials
    xyz = _evaluate_planes(span_planes(coef), uu, first=0, spans=n - DEGREE)
    out = np.empty(uu.shape + (3,))
    for c in range(3):
        out[..., c] = xyz[c]
    return out


def span_planes(polynomials: NDArray[np.float64]) -> NDArray[np.float64]:
    """`span_polynomials` output ``(P, S, p + 1, 4)`` as ``(4 (p + 1), P S)`` coefficient planes: row
    ``4 k + c`` holds coefficient k of component c (w x, w y, w z, w) of every curve's every span."""
    return np.ascontiguousarray(polynomials.reshape(-1, (DEGREE + 1) * 4).T)


def _evaluate_planes(planes: NDArray[np.float64], u: NDArray[np.float64], *, first: int, spans: int
                     ) -> list[NDArray[np.float64]]:
    """x, y, z ``(C, K)`` each of curves ``first … first + C − 1`` of `span_planes` at their own
    parameters ``u`` ``(C, K)`` (trusted: finite, in [0, 1])."""
    c_count, k = u.shape
    x = u * spans
    j = x.astype(np.int64)                                                 # u ≥ 0: truncation is floor
    np.minimum(j, spans - 1, out=j)
    x -= j
    t = x.reshape(-1)
    j += ((np.arange(c_count, dtype=np.int64) + first) * spans)[:, None]
    j = j.reshape(-1)
    # One coefficient plane per (power, component), gathered and Horner-stepped as flat arrays:
    # (C K,) loops instead of loops over a trailing axis of 4. The indices are valid by
    # construction, so the gathers skip the bounds check (mode="wrap").
    acc = []
    for c in range(4):
        a = planes[4 * DEGREE + c].take(j, mode="wrap")
        for q in range(DEGREE - 1, -1, -1):
            a *= t
            a += planes[4 * q + c].take(j, mode="wrap")
        acc.append(a)
    for c in range(3):
        np.divide(acc[c], acc[3], out=acc[c])
    return [acc[c].reshape(c_count, k) for c in range(3)]


def arc_length_positions(cumulative: NDArray[np.floating], n_samples: int
                         ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Where ``n_samples`` equidistant arc-length stations fall on each of P polylines.

    Parameters
    ----------
    cumulative
        ``(P, M)`` non-decreasing cumulative arc length of each polyline, starting at 0.
    n_samples
        K ≥ 2 stations per polyline, first and last at the ends.

    Returns
    -------
    segment, fraction
        ``(P, K)``: station k of polyline p lies ``fraction`` of the way along segment
        ``segment`` (from vertex ``segment`` to ``segment + 1``).
    """
    g, frac = _arc_length_stations(cumulative, n_samples)
    m = np.shape(cumulative)[1]
    g -= (np.arange(g.shape[0], dtype=np.int64) * m)[:, None]
    return g, frac


def _arc_length_stations(cumulative: NDArray[np.floating], n_samples: int
                         ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """`arc_length_positions` with the segment as a flat index into ``cumulative.reshape(-1)``."""
    cum = np.asarray(cumulative, dtype=np.float64)
    if cum.ndim != 2:
        raise InputError(f"arc_length_positions: cumulative lengths must be (P, M), got shape {cum.shape}")
    p_count, m = cum.shape
    if m < 2:
        raise InputError(f"arc_length_positions: need at least 2 vertices per polyline, got {m}")
    if n_samples < 2:
        raise InputError(f"arc_length_positions: need at least 2 samples, got {n_samples}")
    if (cum[:, 0] != 0.0).any():
        cum = cum - cum[:, :1]
    total = cum[:, -1:]
    if not np.isfinite(total).all() or (cum[:, 1:] < cum[:, :-1]).any():
        raise InputError("arc_length_positions: cumulative lengths must be finite and non-decreasing")
    return _stations(cum, n_samples)


def _stations(cum: NDArray[np.float64], n_samples: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """`_arc_length_stations` of trusted input: ``(P, M ≥ 2)`` float64, 0 in the first column, finite
    and non-decreasing (the evaluator's own cumulative lengths), ``n_samples`` ≥ 2."""
    m = cum.shape[1]
    total = cum[:, -1:]
    # A zero-length polyline has no arc length to follow; spread its stations over the vertices.
    degenerate = total[:, 0] <= 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = cum / total
    if degenerate.any():
        norm[degenerate] = np.linspace(0.0, 1.0, m)
    # Station k sits at t_k = k / (K − 1) of the normalised length. ceil(norm_j (K − 1)) counts the
    # stations before vertex j, so each segment's station count is a difference and one np.repeat
    # assigns all stations of the population (no search, no per-path loop). The last station
    # (t = 1) closes the last segment.
    g = _station_segments(norm * (n_samples - 1), n_samples)
    flat = norm.reshape(-1)
    # g is a valid segment index by construction: the gathers skip the bounds check (mode="wrap")
    lo = flat.take(g, mode="wrap")
    span = flat[1:].take(g, mode="wrap")           # flat[1:][g] is the segment's far vertex
    span -= lo
    frac = np.linspace(0.0, 1.0, n_samples) - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        frac /= span
    flat_zero = span <= 0                               # a zero-length segment: the station sits at its start
    if flat_zero.any():
        frac[flat_zero] = 0.0
    np.clip(frac, 0.0, 1.0, out=frac)
    return g, frac


def polyline_cumulative_length(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """``(P, M, 3)`` polylines → ``(P, M)`` cumulative arc length, 0 at the first vertex."""
    pts = np.asarray(points, dtype=np.float64)
    seg = np.sqrt(np.square(np.diff(pts, axis=1)).sum(axis=2))
    out = np.zeros(pts.shape[:2])
    np.cumsum(seg, axis=1, out=out[:, 1:])
    return out


def resample_equidistant(points: NDArray[np.floating], n_samples: int) -> NDArray[np.float64]:
    """Resample each dense polyline to ``n_samples`` points equally spaced in arc length.

    Parameters
    ----------
    points
        ``(P, M, 3)`` dense polylines (e.g. curves evaluated at many parameters).
    n_samples
        K ≥ 2; the first and last points are kept.

    Returns
    -------
    ndarray
        ``(P, K, 3)``, linear interpolation along each polyline, vectorised over the population.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise InputError(f"resample_equidistant: points must be (P, M, 3), got {pts.shape}")
    if not np.isfinite(pts).all():
        raise InputError("resample_equidistant: points contain NaN or infinity")
    seg, frac = arc_length_positions(polyline_cumulative_length(pts), n_samples)
    a = np.take_along_axis(pts, seg[..., None], axis=1)
    b = np.take_along_axis(pts, seg[..., None] + 1, axis=1)
    return a + frac[..., None] * (b - a)


def resample_parameters(u_dense: NDArray[np.floating], cumulative: NDArray[np.floating],
                        n_samples: int, *, speed: NDArray[np.floating] | None = None
                        ) -> NDArray[np.float64]:
    """Curve parameters of ``n_samples`` arc-length-equidistant stations, ``(P, K)``.

    Parameters
    ----------
    u_dense
        ``(M,)`` increasing parameters shared by all curves, or ``(P, M)`` one row per curve.
    cumulative
        ``(P, M)`` arc length of each curve at ``u_dense``.
    n_samples
        K ≥ 2.
    speed
        Optional ``(P, M)`` |C'(u)| at ``u_dense``. With it, u(s) is a monotone cubic Hermite
        between nodes (slopes 1/|C'|, Fritsch–Carlson limited), which keeps the spacing even where
        the speed changes fast (tight turns, the heavy-weight corners of the vertical legs);
        without it, u is linear in s between nodes.

    Evaluating the curves at the result (`evaluate_curves_at`) gives points exactly on the curves.
    """
    ud = np.asarray(u_dense, dtype=np.float64)
    cum = np.asarray(cumulative, dtype=np.float64)
    g, frac = _arc_length_stations(cum, n_samples)
    return _parameters(ud, cum, g, frac, speed=speed)


def _parameters(ud: NDArray[np.float64], cum: NDArray[np.float64], g: NDArray[np.int64],
                frac: NDArray[np.float64], *, speed: NDArray[np.floating] | None) -> NDArray[np.float64]:
    """`resample_parameters` from the stations ``g``, ``frac`` of ``cum`` (`_stations`); ``frac`` is
    consumed. Flat indices: one gather per quantity; x[1:][g] is x[g + 1] without an index
    temporary, and the gathers skip the bounds check (mode="wrap": the indices are valid)."""
    p_count, m = cum.shape
    if ud.ndim == 1:
        seg = g - (np.arange(p_count, dtype=np.int64) * m)[:, None]
        lo, h_u = ud.take(seg, mode="wrap"), ud[1:].take(seg, mode="wrap")
        rising = bool((ud[1:] > ud[:-1]).all())
    else:
        flat_u = np.ascontiguousarray(ud).reshape(-1)
        lo, h_u = flat_u.take(g, mode="wrap"), flat_u[1:].take(g, mode="wrap")
        rising = False
    h_u -= lo
    if speed is None:
        frac *= h_u
        frac += lo
        return frac
    flat_c = cum.reshape(-1)
    flat_v = np.ascontiguousarray(speed, dtype=np.float64).reshape(-1)
    mean = flat_c[1:].take(g, mode="wrap")
    mean -= flat_c.take(g, mode="wrap")                                              # h_s
    # chord speed of the interval (0 where the interval is empty)
    if rising:
        mean /= h_u
    else:
        mean = np.divide(mean, h_u, out=np.zeros_like(mean), where=h_u > 0)
    # Slopes of the normalised u(τ): mean speed / end speed, limited to [0, 3] (monotone cubic;
    # 3 where the end speed is 0).
    m0, m1 = flat_v.take(g, mode="wrap"), flat_v[1:].take(g, mode="wrap")
    if (flat_v > 0).all() and (mean >= 0).all():
        np.divide(mean, m0, out=m0)
        np.divide(mean, m1, out=m1)
        np.minimum(m0, 3.0, out=m0)
        np.minimum(m1, 3.0, out=m1)
    else:
        m0 = np.clip(np.divide(mean, m0, out=np.full_like(mean, 3.0), where=m0 > 0), 0.0, 3.0)
        m1 = np.clip(np.divide(mean, m1, out=np.full_like(mean, 3.0), where=m1 > 0), 0.0, 3.0)
    return _monotone_cubic(frac, m0, m1, h_u, lo)


def _station_parameters(ud: NDArray[np.float64], cum: NDArray[np.float64], speed: NDArray[np.float64],
                        n_samples: int) -> NDArray[np.float64]:
    """`resample_parameters` with ``speed`` for trusted input (the evaluator's own): ``ud`` ``(M,)``
    strictly increasing from 0 to 1, ``cum`` ``(P, M)`` float64 from 0, finite, non-decreasing,
    ``speed`` ``(P, M)`` float64.

    The same stations and the same cubic as `resample_parameters`; the fraction along a dense
    interval is taken in metres, (t_k L − s_g) / (s_g+1 − s_g), instead of in normalised length,
    which reuses the gathered s_g and s_g+1 of the slopes (rounding differs in the last bits).
    """
    p_count, m = cum.shape
    total = cum[:, -1:]
    if (total <= 0.0).any() or not (ud[1:] > ud[:-1]).all():   # a zero-length curve: the general path
        return _parameters(ud, cum, *_stations(cum, n_samples), speed=speed)
    # stations before each vertex, then one np.repeat assigns every station its interval (see _stations)
    before = cum / total
    before *= n_samples - 1
    g = _station_segments(before, n_samples)
    # every index below is valid by construction: the gathers skip the bounds check (mode="wrap")
    flat_c = cum.reshape(-1)
    s_lo = flat_c.take(g, mode="wrap")
    h_s = flat_c[1:].take(g, mode="wrap")
    h_s -= s_lo
    frac = np.linspace(0.0, 1.0, n_samples) * total
    frac -= s_lo
    with np.errstate(invalid="ignore", divide="ignore"):
        frac /= h_s
    if (h_s <= 0).any():                                # a zero-length interval: the station sits at its start
        frac[h_s <= 0] = 0.0
    np.maximum(frac, 0.0, out=frac)
    np.minimum(frac, 1.0, out=frac)
    seg = g - (np.arange(p_count, dtype=np.int64) * m)[:, None]
    lo = ud.take(seg, mode="wrap")
    h_u = ud[1:].take(seg, mode="wrap")
    h_u -= lo
    mean = np.divide(h_s, h_u, out=h_s)                 # chord speed of the interval (h_u > 0)
    flat_v = speed.reshape(-1)
    m0 = flat_v.take(g, mode="wrap")
    m1 = flat_v[1:].take(g, mode="wrap")
    if (flat_v > 0).all():
        np.divide(mean, m0, out=m0)
        np.divide(mean, m1, out=m1)
        np.minimum(m0, 3.0, out=m0)
        np.minimum(m1, 3.0, out=m1)
    else:
        m0 = np.clip(np.divide(mean, m0, out=np.full_like(mean, 3.0), where=m0 > 0), 0.0, 3.0)
        m1 = np.clip(np.divide(mean, m1, out=np.full_like(mean, 3.0), where=m1 > 0), 0.0, 3.0)
    return _monotone_cubic(frac, m0, m1, h_u, lo)


def dense_parameters(n_control: int, weights: NDArray[np.floating], n_points: int, *,
                     degree: int = DEGREE, floor: float = 0.3) -> NDArray[np.float64]:
    """``n_points`` parameters in [0, 1] placed so that linear/Hermite arc-length inversion between
    neighbours is accurate for any curve of these weights.

    A curve's speed is bounded by V(u) = Σ_i |R_i'(u)| times the size of its control polygon, and
    its relative change follows that of V. The parameters equidistribute half V (each interval
    covers a similar share of the curve) and half |d ln V| (the speed changes by a similar factor
    within each interval), plus ``floor`` of uniform spacing. Heavy weights need this: with
    w = 100 the vertical take-off leg is traversed within u < 1e-3 and the speed then drops by
    orders of magnitude around the locked point, which a uniform grid would miss.
    """
    w = _check_weights(weights, n_control)
    if w.ndim != 1:
        raise InputError(f"dense_parameters: weights must be one vector of {n_control}")
    if n_points < 2:
        raise InputError(f"dense_parameters: need at least 2 points, got {n_points}")
    fine_u = np.linspace(0.0, 1.0, max(1 << 17, 8 * n_points))
    # Σ_i |ΔR_i| between neighbours from the degree + 1 live functions only (O(len(fine_u))).
    span, vals = basis_functions(n_control, fine_u, degree=degree)
    cols = span[:, None] - degree + np.arange(degree + 1)
    r = vals * w[cols]
    r /= r.sum(axis=1, keepdims=True)
    shift = span[1:] - span[:-1]                                          # 0 or 1 on a fine grid
    window = np.zeros((fine_u.size - 1, degree + 2))
    window[:, :degree + 1] -= r[:-1]
    rows = np.arange(fine_u.size - 1)
    for j in range(degree + 1):
        window[rows, shift + j] += r[1:, j]
    variation = np.abs(window).sum(axis=1)                                # ≈ V(u) du per fine step
    log_v = np.log(variation + 1e-300)
    relative = np.abs(np.diff(log_v, prepend=log_v[0]))
    density = 0.5 * variation / variation.mean() + floor
    if relative.mean() > 0:
        density += 0.5 * relative / relative.mean()
    cum = np.concatenate([[0.0], np.cumsum(density)])
    out = np.interp(np.linspace(0.0, cum[-1], n_points), cum, fine_u)
    out[0], out[-1] = 0.0, 1.0
    return out


def _basis_on_knots(knots: NDArray[np.float64], degree: int, u: NDArray[np.float64]) -> NDArray[np.float64]:
    """All ``len(knots) - degree - 1`` B-spline functions of ``degree`` on ``knots`` at ``u``
    (Cox–de Boor, vectorised over u; u = 1 belongs to the last non-empty span)."""
    n0 = knots.size - 1
    last = int(np.flatnonzero(knots[:-1] < knots[1:])[-1])
    N = ((knots[:-1] <= u[:, None]) & (u[:, None] < knots[1:])).astype(np.float64)   # (m, n0)
    N[u >= knots[-1], last] = 1.0
    for p in range(1, degree + 1):
        nxt = np.zeros((u.size, n0 - p))
        for i in range(n0 - p):
            a = knots[i + p] - knots[i]
            b = knots[i + p + 1] - knots[i + 1]
            if a > 0:
                nxt[:, i] += (u - knots[i]) / a * N[:, i]
            if b > 0:
                nxt[:, i] += (knots[i + p + 1] - u) / b * N[:, i + 1]
        N = nxt
    return N


def _check_counts(n_control: int, degree: int) -> None:
    if degree < 1:
        raise InputError(f"NURBS degree must be at least 1, got {degree}")
    if n_control < degree + 1:
        raise InputError(f"a degree-{degree} NURBS needs at least {degree + 1} control points, got {n_control}")


def _check_parameters(u: NDArray[np.floating]) -> NDArray[np.float64]:
    uu = np.asarray(u, dtype=np.float64)
    if not np.isfinite(uu).all() or (uu.size and (uu.min() < 0.0 or uu.max() > 1.0)):
        raise InputError("curve parameters u must be finite and within [0, 1]")
    return uu


def _check_weights(weights: NDArray[np.floating], n_control: int) -> NDArray[np.float64]:
    w = np.asarray(weights, dtype=np.float64)
    if w.shape[-1:] != (n_control,) or w.ndim > 2:
        raise InputError(f"weights must be ({n_control},) or (P, {n_control}), got shape {w.shape}")
    if not np.isfinite(w).all() or (w <= 0).any():
        raise InputError("weights must be finite and positive")
    return w


def _check_control(control: NDArray[np.floating]) -> tuple[NDArray[np.float64], bool]:
    c = np.asarray(control, dtype=np.float64)
    single = c.ndim == 2
    if single:
        c = c[None]
    if c.ndim != 3 or c.shape[2] != 3:
        raise InputError(f"control points must be (P, n, 3) or (n, 3), got shape {np.shape(control)}")
    _check_counts(c.shape[1], DEGREE)
    if not np.isfinite(c).all():
        raise InputError("control points contain NaN or infinity")
    return c, single


def _monotone_cubic(t: NDArray[np.float64], m0: NDArray[np.float64], m1: NDArray[np.float64],
                    h_u: NDArray[np.float64], lo: NDArray[np.float64]) -> NDArray[np.float64]:
    """``lo + h_u g(t)`` with g(τ) = τ + τ (1 − τ) ((m0 − 1)(1 − τ) − (m1 − 1) τ), the monotone cubic
    through (0, 0) and (1, 1) with end slopes m0 and m1; in place in ``m0`` and ``m1`` (one temporary),
    since both callers run it over every sample of a population."""
    rest = 1.0 - t
    m0 -= 1.0
    m0 *= rest
    m1 -= 1.0
    m1 *= t
    m0 -= m1
    rest *= t
    rest *= m0
    rest += t
    rest *= h_u
    rest += lo
    return rest


def _station_segments(before: NDArray[np.float64], n_samples: int) -> NDArray[np.int64]:
    """The flat segment index of each of ``n_samples`` stations per path, from ``before`` =
    ``(P, M)`` normalised vertex positions times ``n_samples − 1`` (overwritten): ceil counts the
    stations before each vertex, so one np.repeat assigns all of them; the last station closes the
    last segment."""
    p_count, m = before.shape
    np.ceil(before, out=before)
    counts = before.astype(np.int64)
    per_segment = counts[:, 1:] - counts[:, :-1]
    per_segment[:, -1] += 1
    vertex = np.arange(p_count * m, dtype=np.int64).reshape(p_count, m)[:, :-1]
    return np.repeat(vertex.reshape(-1), per_segment.reshape(-1)).reshape(p_count, n_samples)
