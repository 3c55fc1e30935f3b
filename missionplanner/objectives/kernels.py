"""Compiled loops of the population evaluation: arc lengths, arc-length sampling, one map pass.

`missionplanner.evaluation.PathEvaluator` and `missionplanner.objectives.batch.PathBatch` call these
instead of their numpy formulations when `ENABLED` is true (the default). Each kernel does, per path
or per sample, the same arithmetic in the same order as the numpy code it replaces, so the results
agree with it to the last bits or to rounding (the tests compare both on random populations), but
without the whole-array temporaries and the per-map corner gathers:

- `arc_lengths`: chords and speeds of every path at the dense parameters, span by span from the
  degree + 1 live rational basis functions;
- `sample_paths`: per path, the stations equally spaced in arc length, their parameters (the
  monotone cubic u(s)), the curve points from the span polynomials and the segment parts;
- `read_maps`: per sample, the trilinear cell and weights once, then every channel of the
  interleaved grid stack (grid maps and the obstacle map) and the height map at the nearest node,
  with the cache lines of a sample a few ahead prefetched (its cell is known from its coordinates);
- `path_sums`, `components`: the per-path sums of the grid, collision and energy terms;
- `fill_channel`: one map's values into its channel of a block of the interleaved stack, as it is
  built (`GridStack`).

They run single-threaded (the batch runner runs one worker process per core) and release the GIL.
numba compiles them on their first call and caches them on disk beside this module (``cache=True``),
so only the first process after an install or an edit pays the compile.

Examples
--------
Two samples on a 2 × 2 × 2 lattice whose first channel is x + 10 z (channels 1–3 zero), over a
height map of 3, 4, 5, 6 m:

>>> import numpy as np
>>> data = np.zeros((8, 4), dtype=np.float32)
>>> data[:, 0] = [0, 10, 0, 10, 1, 11, 1, 11]      # node (i, j, k) at 4 i + 2 j + k
>>> x, y, z = np.array([0.5, 1.0]), np.array([0.0, 0.3]), np.array([0.5, 0.0])
>>> values, obstacle = np.empty((3, 2), dtype=np.float32), np.empty(2, dtype=np.float32)
>>> height = np.empty(2)
>>> read_maps(x, y, z, data, np.array([2, 2, 2]), np.ones(3), np.array([3.0, 4.0, 5.0, 6.0]),
...           values, obstacle, height)
>>> values[0].tolist(), height.tolist()            # nearest height node: (1, 0) for both samples
([5.5, 1.0], [5.0, 5.0])
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..prefetch import prefetch as _prefetch

# Tests (and bench_eval's reference) switch the compiled path off to compare with the numpy one.
ENABLED = True

_njit = numba.njit(cache=True, nogil=True)
# Samples this far ahead have their cell's corner lines prefetched in `read_maps`: along a path the
# cell changes every few samples and its x neighbours lie a plane (≈ 250 kB) apart, which the hardware
# prefetchers do not follow. Measured on SF at n_p 56: 8–64 ahead all ≈ 30 % off the map pass.
_AHEAD = 16


@_njit
def _arc_lengths(r: NDArray[np.float64], dr: NDArray[np.float64], bounds: NDArray[np.int64],
                 control: NDArray[np.float64], cum: NDArray[np.float64], speed: NDArray[np.float64]) -> None:
    p_count = control.shape[0]
    spans = bounds.size - 1
    for p in range(p_count):
        px = py = pz = 0.0
        total = 0.0
        for s in range(spans):
            for k in range(bounds[s], bounds[s + 1]):
                # degree 2: the three live basis functions of span s
                a0, a1, a2 = r[k, 0], r[k, 1], r[k, 2]
                b0, b1, b2 = dr[k, 0], dr[k, 1], dr[k, 2]
                c0, c1, c2 = control[p, s], control[p, s + 1], control[p, s + 2]
                x = a0 * c0[0] + a1 * c1[0] + a2 * c2[0]
                y = a0 * c0[1] + a1 * c1[1] + a2 * c2[1]
                z = a0 * c0[2] + a1 * c1[2] + a2 * c2[2]
                tx = b0 * c0[0] + b1 * c1[0] + b2 * c2[0]
                ty = b0 * c0[1] + b1 * c1[1] + b2 * c2[1]
                tz = b0 * c0[2] + b1 * c1[2] + b2 * c2[2]
                if k > 0:
                    dx, dy, dz = x - px, y - py, z - pz
                    total += math.sqrt(dx * dx + dy * dy + dz * dz)
                cum[p, k] = total
                speed[p, k] = math.sqrt(tx * tx + ty * ty + tz * tz)
                px, py, pz = x, y, z


def arc_lengths(r: NDArray[np.float64], dr: NDArray[np.float64], bounds: NDArray[np.int64],
                control: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cumulative chord length (0 at the first dense parameter) and speed |C'(u)| of every path at the
    dense parameters, ``(P, M)`` each.

    ``r``, ``dr`` are the ``(M, p + 1)`` live rational basis functions and derivatives at the dense
    parameters, ``bounds`` the first dense index of every knot span (and M), ``control`` ``(P, n, 3)``.

    Examples
    --------
    Three evenly spaced control points on a line (one knot span): C(u) = 100 u metres.

    >>> import numpy as np
    >>> from missionplanner import curve
    >>> u, w = np.linspace(0.0, 1.0, 5), np.ones(3)
    >>> r, dr = curve.rational_basis(3, u, w), curve.rational_basis_derivative(3, u, w)
    >>> control = np.array([[[0.0, 0, 0], [50, 0, 0], [100, 0, 0]]])
    >>> cum, speed = arc_lengths(r, dr, np.array([0, 5]), control)
    >>> cum.tolist(), speed.tolist()
    ([[0.0, 25.0, 50.0, 75.0, 100.0]], [[100.0, 100.0, 100.0, 100.0, 100.0]])
    """
    p_count, m = control.shape[0], r.shape[0]
    cum = np.empty((p_count, m))
    speed = np.empty((p_count, m))
    _arc_lengths(r, dr, bounds, np.ascontiguousarray(control), cum, speed)
    return cum, speed


@_njit
def sample_paths(ud: NDArray[np.float64], cum: NDArray[np.float64], speed: NDArray[np.float64],
                 stations: NDArray[np.float64], coef: NDArray[np.float64], first: int,
                 u: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64],
                 seg: NDArray[np.float64], horizontal: NDArray[np.float64], dz: NDArray[np.float64]) -> None:
    """Per path: K stations equally spaced in arc length, their parameters, points and segment parts.

    Parameters
    ----------
    ud
        ``(M,)`` dense parameters, strictly increasing from 0 to 1.
    cum, speed
        ``(C, M)`` cumulative chord lengths (each path's total > 0) and speeds at ``ud``.
    stations
        ``(K,)`` the stations as fractions of the length, ``np.linspace(0, 1, K)``.
    coef
        ``(P, S, 3, 4)`` `missionplanner.curve.span_polynomials` (degree 2) of the whole population; the
        chunk's paths are rows ``first … first + C − 1``.
    u, x, y, z
        ``(C, K)`` outputs: parameters and points.
    seg, horizontal, dz
        ``(C, K − 1)`` outputs: segment lengths, horizontal lengths and height steps.
    """
    c_count, m = cum.shape
    k_count = stations.size
    spans = coef.shape[1]                # degree 2: three coefficients per span and component
    count = np.empty(m, dtype=np.int64)
    for p in range(c_count):
        total = cum[p, m - 1]
        # stations before each vertex, ceil(s_j / L (K − 1)) (curve._station_segments); a first
        # branch-free pass, so that the station loop below only steps through it
        for j in range(m):
            count[j] = int(math.ceil(cum[p, j] / total * (k_count - 1)))
        count[m - 1] = k_count           # the last station closes the last interval
        j = 0
        px = py = pz = 0.0
        for station in range(k_count):
            while count[j + 1] <= station:
                j += 1
            # curve._station_parameters: the fraction along interval j in metres, then the cubic
            s_lo = cum[p, j]
            h_s = cum[p, j + 1] - s_lo
            lo = ud[j]
            h_u = ud[j + 1] - lo
            mean = h_s / h_u
            v0, v1 = speed[p, j], speed[p, j + 1]
            m0 = min(mean / v0, 3.0) if v0 > 0 else 3.0
            m1 = min(mean / v1, 3.0) if v1 > 0 else 3.0
            if h_s > 0:
                t = min(max((stations[station] * total - s_lo) / h_s, 0.0), 1.0)
            else:
                t = 0.0                  # a zero-length interval: the station sits at its start
            # the monotone cubic of curve._monotone_cubic, in its order of operations
            rest = 1.0 - t
            a = (m0 - 1.0) * rest - (m1 - 1.0) * t
            uu = ((rest * t) * a + t) * h_u + lo
            u[p, station] = uu
            # the span polynomial at uu (curve._evaluate_planes)
            xs = uu * spans
            js = min(int(xs), spans - 1)
            tl = xs - js
            c = coef[first + p, js]
            w0 = (c[2, 0] * tl + c[1, 0]) * tl + c[0, 0]
            w1 = (c[2, 1] * tl + c[1, 1]) * tl + c[0, 1]
            w2 = (c[2, 2] * tl + c[1, 2]) * tl + c[0, 2]
            w3 = (c[2, 3] * tl + c[1, 3]) * tl + c[0, 3]
            xk, yk, zk = w0 / w3, w1 / w3, w2 / w3
            x[p, station], y[p, station], z[p, station] = xk, yk, zk
            if station > 0:
                # segment_parts: sqrt((dx² + dy²) + dz²) and sqrt(dx² + dy²)
                ddx, ddy, ddz = xk - px, yk - py, zk - pz
                h2 = ddx * ddx + ddy * ddy
                seg[p, station - 1] = math.sqrt(ddz * ddz + h2)
                horizontal[p, station - 1] = math.sqrt(h2)
                dz[p, station - 1] = ddz
            px, py, pz = xk, yk, zk


@_njit
def read_maps(x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64],
              data: NDArray[np.float32], shape: NDArray[np.int64], inv_res: NDArray[np.float64],
              height_map: NDArray[np.floating],
              values: NDArray[np.float32], obstacle: NDArray[np.float32], height: NDArray[np.floating]) -> None:
    """Every channel of a 3-D grid stack at the samples (trilinear, clamped) and the height map at
    the nearest node, with one cell lookup per sample.

    Parameters
    ----------
    x, y, z
        ``(N,)`` sample coordinates, metres.
    data
        ``(nx ny nz, 4)`` the stack's interleaved float32 nodes (`GridStack`), z fastest.
    shape, inv_res
        The lattice's node counts and 1 / resolution per axis.
    values, obstacle
        Outputs: channels 0–2 (the grid maps) ``(3, N)`` and channel 3 (the obstacle map) ``(N,)``.
    height_map
        ``(nx ny,)`` the height map's nodes; ``height`` ``(N,)`` gets the nearest one.
    """
    n = x.size
    nx, ny, nz = shape[0], shape[1], shape[2]
    sy, sx = nz, ny * nz
    # an axis with a single node has no upper neighbour: its corner offset is 0
    ox = sx if nx > 1 else 0
    oy = sy if ny > 1 else 0
    oz = 1 if nz > 1 else 0
    ux, uy, uz = float(max(nx - 2, 0)), float(max(ny - 2, 0)), float(max(nz - 2, 0))
    v = np.empty(4, dtype=np.float32)
    for i in range(n):
        # the lower corners' lines of sample i + _AHEAD (the upper z corners share them mostly)
        ia = min(i + _AHEAD, n - 1)
        ax = int(min(np.floor(min(max(x[ia] * inv_res[0], 0.0), nx - 1.0)), ux))
        ay = int(min(np.floor(min(max(y[ia] * inv_res[1], 0.0), ny - 1.0)), uy))
        az = int(min(np.floor(min(max(z[ia] * inv_res[2], 0.0), nz - 1.0)), uz))
        ahead = ax * sx + ay * sy + az
        _prefetch(data, ahead)
        _prefetch(data, ahead + oy)
        _prefetch(data, ahead + ox)
        _prefetch(data, ahead + ox + oy)
        # GridStack.locate: clamp to the box, the cell in float, the fraction as float32
        qx = min(max(x[i] * inv_res[0], 0.0), nx - 1.0)
        qy = min(max(y[i] * inv_res[1], 0.0), ny - 1.0)
        qz = min(max(z[i] * inv_res[2], 0.0), nz - 1.0)
        lx, ly, lz = min(np.floor(qx), ux), min(np.floor(qy), uy), min(np.floor(qz), uz)
        tx, ty, tz = np.float32(qx - lx), np.float32(qy - ly), np.float32(qz - lz)
        cx, cy, cz = int(lx), int(ly), int(lz)
        i0 = cx * sx + cy * sy + cz
        i1, i2, i4 = i0 + oz, i0 + oy, i0 + ox
        i3, i5, i6 = i2 + oz, i4 + oz, i4 + oy
        i7 = i6 + oz
        # corners binary in (x, y, z), z fastest; lerped z first, then y, then x (GridStack.interpolate)
        for w in range(4):
            c0, c2, c4, c6 = data[i0, w], data[i2, w], data[i4, w], data[i6, w]
            a0 = c0 + (data[i1, w] - c0) * tz
            a1 = c2 + (data[i3, w] - c2) * tz
            a2 = c4 + (data[i5, w] - c4) * tz
            a3 = c6 + (data[i7, w] - c6) * tz
            b0 = a0 + (a1 - a0) * ty
            b1 = a2 + (a3 - a2) * ty
            v[w] = b0 + (b1 - b0) * tx
        values[0, i] = v[0]
        values[1, i] = v[1]
        values[2, i] = v[2]
        obstacle[i] = v[3]
        hx = cx + (1 if tx >= 0.5 else 0)
        hy = cy + (1 if ty >= 0.5 else 0)
        height[i] = height_map[hx * ny + hy]


@_njit
def path_sums(values: NDArray[np.float32], seg: NDArray[np.float64], z: NDArray[np.float64],
              height: NDArray[np.floating], obstacle: NDArray[np.float32], integrals: NDArray[np.float64],
              depth: NDArray[np.float64], unsafe: NDArray[np.float64]) -> None:
    """Per path: eq. 3's trapezoidal line integral of every grid channel and the g2/g3 sums.

    Parameters
    ----------
    values
        ``(C, P, K)`` grid values at the samples.
    seg
        ``(P, K − 1)`` segment lengths.
    z, height, obstacle
        ``(P, K)`` sample heights, the height map and the obstacle map at the samples.
    integrals
        ``(C, P)`` output: Σ_k w_k v_k with w_k half of the two segments beside sample k
        (`missionplanner.objectives.line_integral.trapezoid_weights`).
    depth, unsafe
        ``(P,)`` outputs: Σ max(0, F_H − z) (g2) and Σ F_O over the samples below F_H (g3).
    """
    c_count, p_count, k_count = values.shape
    for p in range(p_count):
        for c in range(c_count):
            integrals[c, p] = 0.0
        d = 0.0
        o = 0.0
        for k in range(k_count):
            # trapezoid_weights' order: s_k, then + s_{k−1}, then × 0.5
            w = seg[p, k] if k < k_count - 1 else 0.0
            if k > 0:
                w += seg[p, k - 1]
            w *= 0.5
            for c in range(c_count):
                integrals[c, p] += np.float64(values[c, p, k]) * w
            h = np.float64(height[p, k])
            zk = z[p, k]
            if zk < h:
                d += h - zk
                o += np.float64(obstacle[p, k])
        depth[p] = d
        unsafe[p] = o


@_njit
def components(seg: NDArray[np.float64], horizontal: NDArray[np.float64], dz: NDArray[np.float64],
               length: NDArray[np.float64], flat: NDArray[np.float64], climb: NDArray[np.float64],
               descent: NDArray[np.float64]) -> None:
    """Per path ``(P,)``: Σ segment lengths, Σ horizontal lengths, Σ max(dz, 0) and −Σ min(dz, 0)
    of `missionplanner.objectives.batch.segment_parts` output ``(P, K − 1)``."""
    p_count, k_count = seg.shape
    for p in range(p_count):
        a = b = up = down = 0.0
        for k in range(k_count):
            a += seg[p, k]
            b += horizontal[p, k]
            step = dz[p, k]
            if step > 0:
                up += step
            elif step < 0:
                down -= step
        length[p], flat[p], climb[p], descent[p] = a, b, up, down


@_njit
def fill_channel(source: NDArray[np.float32], repeat: int, out: NDArray[np.float32], channel: int,
                 lo: int, hi: int) -> None:
    """``out[j, channel]`` for the nodes ``j`` of columns ``lo:hi``: ``source[j]`` when ``repeat`` is 1
    (a map on ``out``'s lattice), else ``source[c]`` for each of the ``repeat`` nodes of column ``c``
    (a 2-D map spread along z: `GridStack`'s planar channels). One channel of a block at a time: the
    block's rows of ``out`` stay in the cache while each map is copied in."""
    if repeat == 1:
        for c in range(lo, hi):
            out[c, channel] = source[c]
        return
    for c in range(lo, hi):
        v = source[c]
        for j in range(c * repeat, (c + 1) * repeat):
            out[j, channel] = v
