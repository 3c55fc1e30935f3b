"""Objective and constraint values of a whole population of NURBS paths (paper III-A to III-D).

`PathEvaluator` turns a decision matrix (one row per path: the free inner control points, eq. 1)
into F (objectives, in `OBJECTIVES` order) and G (constraint violations, pymoo's G ≤ 0 feasible)
— the body of the planner's pymoo problem. Per population it does:

1. control points: the row's free points plus start, goal and the locked take-off/landing points;
2. chord lengths and speeds of all paths at a dense parameter grid, knot span by knot span, from
   the three rational basis functions (and derivatives) that are non-zero there: O(M P) whatever
   n_control, and neither the dense points nor the tangents are kept;
3. one sample count K for the population, so the longest path is sampled at most
   ``sample_spacing`` × the finest cell apart; then, chunk by chunk of paths (≈ 256 k samples: the
   temporaries stay bounded and mostly in cache), each path's parameters at K stations equally spaced in arc
   length (station counting + one ``np.repeat`` per chunk, monotone cubic u(s) from the speeds);
   K grows if a chord still exceeds the limit;
4. the curves evaluated exactly at those parameters (per-span polynomials: points lie on the
   curves);
5. every registered term (`objectives.registry`) on each chunk's batch (`objectives.batch.PathBatch`;
   the terms are per path, so chunks change nothing): the grid maps and the obstacle map (in the
   stack's padding channel) are read in one trilinear pass, block by block, and the height map at
   the nearest node from the same cell lookup.

Steps 2–5 run as compiled loops (`missionplanner.objectives.kernels`: per path or per sample, the same
arithmetic in the same order, without the whole-array temporaries; the per-path sums of the grid and
collision terms too). ``kernels.ENABLED = False`` runs the numpy formulation described above, which
the tests and ``benchmarks/bench_eval.py`` compare against.

Usage (``maps`` from `missionplanner.maps.load_or_build_maps`, points in the local frame)::

    ev = PathEvaluator(maps, start=np.array([10.0, 10, 0]), goal=np.array([900.0, 700, 0]), n_control=15)
    F, G = ev.evaluate(X)              # X: (P, ev.n_var) within ev.xl, ev.xu
    F_soft = ev.penalised(F, G)        # eq. 8
    ev.summary(X)["energy_wh"]         # and length, climb, descent, flight time per path
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import NDArray

from . import curve
from .errors import DataError, InputError
from .grids import MapSet
from .objectives import energy as energy_mod
from .objectives import kernels, registry
from .objectives.batch import GridStack, PathBatch, components_from_parts, segment_parts
from .settings import DEFAULT, Settings

# rows, parameters (C, K), x, y, z (C, K) each, and their segment_parts (seg, horizontal, dz)
_Chunk = tuple[slice, NDArray[np.float64], list[NDArray[np.float64]],
               tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]

# PathBatch lives in objectives.batch; the name stays importable from here for one release.
__all__ = ["PathBatch", "PathEvaluator", "path_summary"]

# The dense polyline is a little shorter than the arc and the stations are placed by interpolation:
# K is chosen for this much more length than measured.
_LENGTH_MARGIN = 5e-3
# Samples per chunk of paths sampled and evaluated together (≈ 100 bytes of temporaries each). With the
# numpy formulation, SF at n_p 56 (CPU per population): 4 k samples 164 ms (call overhead), 16 k 121,
# 32 k 113, 64 k 111, unchunked 126. With the compiled kernels, whose loops keep no large temporaries,
# the per-chunk Python calls dominate instead (load 5): 16 k 65 ms, 64 k 61, 128 k 58, 256 k 56, 1 M 56.
_CHUNK_SAMPLES = 262144


class PathEvaluator:
    """Objectives and constraints of NURBS paths between a fixed start and goal.

    Parameters
    ----------
    maps
        Objective maps (already shifted), height and obstacle maps, minimum flight height.
    start, goal
        Local x, y, z in metres (z above ground), inside the box.
    n_control
        Control points of every path, start and goal included (≥ 3 plus the locked ones).
    settings
        ``locked_weight``, ``sample_spacing``, ``dense_points_per_span``, ``penalty_xi`` and the
        energy constants are read here.

    Notes
    -----
    When the start lies below ``maps.min_flight_height`` the second control point is locked
    straight above it at that height with weight ``settings.locked_weight`` (III-D1); likewise the
    second-to-last point for the goal, each side on its own. Locked points are no decision
    variables. The decision vector is ``[x_1, y_1, z_1, …]`` of the free inner points (eq. 1),
    bounded to the box ``[0, Lx] × [0, Ly] × [0, top]`` of the grid.

    Examples
    --------
    Two paths over the maps of a two-building block (`missionplanner.samples.block_osm`), from a start
    to a goal on the ground 283 m apart:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> ev = PathEvaluator(maps, start=np.array([10.0, 10, 0]), goal=np.array([210.0, 210, 0]), n_control=5)
    >>> ev.n_var, ev.free.tolist(), ev.locked.tolist()     # P1 and P3 locked above start and goal at 50 m
    (3, [2], [1, 3])
    >>> X = np.array([[110.0, 150, 100], [56, 100, 20]])   # the free point at 100 m, or at 20 m
    >>> F, G = ev.evaluate(X)
    >>> F.shape, G.tolist()                                 # the second path's point is 30 m too low (g1)
    ((2, 4), [[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    >>> ev.summary(X)["length_m"].round().tolist(), (F[:, 2] / 1000).round(1).tolist()   # m, kJ
    ([382.0, 382.0], [14.4, 14.1])
    >>> tmp.cleanup()
    """

    def __init__(self, maps: MapSet, *, start: NDArray[np.floating], goal: NDArray[np.floating],
                 n_control: int, settings: Settings = DEFAULT) -> None:
        self.maps = maps
        self.settings = settings
        self.extent = np.array(maps.spec.extent, dtype=np.float64)
        self.start = self._check_point(start, "start")
        self.goal = self._check_point(goal, "goal")
        if isinstance(n_control, bool) or not isinstance(n_control, (int, np.integer)):
            raise InputError(f"n_control must be an integer, got {n_control!r}")
        n = int(n_control)
        zmin = float(maps.min_flight_height)
        lock_start = bool(self.start[2] < zmin)
        lock_goal = bool(self.goal[2] < zmin)
        locked = [i for i, on in ((1, lock_start), (n - 2, lock_goal)) if on]
        need = curve.DEGREE + 1 + len(locked)
        if n < need:
            raise InputError(
                f"n_control = {n} leaves no free control point: need at least {need} (start locked: "
                f"{lock_start}, goal locked: {lock_goal}, degree {curve.DEGREE})")
        self.n_control = n
        self.lock_start, self.lock_goal = lock_start, lock_goal
        self.locked = np.array(locked, dtype=np.int64)
        self.free = np.array([i for i in range(1, n - 1) if i not in locked], dtype=np.int64)
        self.n_var = 3 * int(self.free.size)
        self.weights = np.ones(n)
        self.weights[self.locked] = settings.locked_weight
        template = np.zeros((n, 3))
        template[0], template[-1] = self.start, self.goal
        if lock_start:
            template[1] = (self.start[0], self.start[1], zmin)
        if lock_goal:
            template[n - 2] = (self.goal[0], self.goal[1], zmin)
        self._template = template
        self.xl = np.zeros(self.n_var)
        self.xu = np.tile(self.extent, self.free.size)
        self.spacing = float(settings.sample_spacing) * float(min(maps.spec.resolution))
        if not self.spacing > 0:
            raise InputError(f"sample spacing must be positive, got {self.spacing} m")
        m = int(settings.dense_points_per_span) * (n - curve.DEGREE) + 1
        self.u_dense = curve.dense_parameters(n, self.weights, m)
        # Points and tangents at the dense parameters from the degree + 1 rational basis functions
        # that are non-zero there (R_i and R_i' vanish outside the span's columns, the denominator
        # included): O(M) per path whatever n, where a dense (M × n) product grew with n².
        span, _ = curve.basis_functions(n, self.u_dense)
        cols = span[:, None] - curve.DEGREE + np.arange(curve.DEGREE + 1)
        r = curve.rational_basis(n, self.u_dense, self.weights)
        dr = curve.rational_basis_derivative(n, self.u_dense, self.weights)
        self._dense_r = np.take_along_axis(r, cols, axis=1)                 # (M, p + 1)
        self._dense_dr = np.take_along_axis(dr, cols, axis=1)
        # u_dense is increasing, so each knot span's parameters are one contiguous block
        self._span_bounds = np.searchsorted(span, np.arange(curve.DEGREE, n + 1))
        self.grid_names = registry.grid_maps()
        self._grid_stack, self._surface_stack = _stacks(maps, self.grid_names)
        self.n_evaluations = 0

    # --- decision vector <-> control points ---------------------------------------------------
    def control_points(self, X: NDArray[np.floating]) -> NDArray[np.float64]:
        """``(P, n_var)`` decision matrix → ``(P, n_control, 3)`` control points."""
        x = self._check_decision(X)
        out = np.broadcast_to(self._template, (x.shape[0],) + self._template.shape).copy()
        out[:, self.free] = x.reshape(x.shape[0], self.free.size, 3)
        return out

    def decision_vector(self, control: NDArray[np.floating]) -> NDArray[np.float64]:
        """Inverse of `control_points`: ``(P, n_control, 3)`` → ``(P, n_var)`` (fixed points dropped)."""
        c = np.asarray(control, dtype=np.float64)
        if c.ndim == 2:
            c = c[None]
        if c.ndim != 3 or c.shape[1:] != (self.n_control, 3):
            raise InputError(f"control points must be (P, {self.n_control}, 3), got shape {np.shape(control)}")
        if not np.isfinite(c).all():
            raise InputError("control points contain NaN or infinity")
        return np.ascontiguousarray(c[:, self.free].reshape(c.shape[0], self.n_var))

    # --- sampling ------------------------------------------------------------------------------
    def n_samples(self, length: float) -> int:
        """K for a longest path of ``length`` metres: spacing at most ``self.spacing``."""
        return max(2, int(math.ceil(length * (1.0 + _LENGTH_MARGIN) / self.spacing)) + 1)

    def sample_parameters(self, X: NDArray[np.floating]) -> NDArray[np.float64]:
        """Curve parameters ``(P, K)`` of the equidistant samples (what `sample` evaluates)."""
        return self._sample(self.control_points(X))[1]

    def sample(self, X: NDArray[np.floating]) -> NDArray[np.float64]:
        """``(P, K, 3)`` points equidistant in arc length on each path, one K for the population."""
        return self._sample(self.control_points(X))[2]

    def sample_control(self, control: NDArray[np.floating]) -> NDArray[np.float64]:
        """Like `sample`, from full control points ``(P, n_control, 3)`` (their weights are this
        evaluator's)."""
        return self._sample(self.control_points(self.decision_vector(control)))[2]

    def _sample(self, control: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """Control points, parameters ``(P, K)``, points ``(P, K, 3)``, segment lengths ``(P, K − 1)``."""
        p = control.shape[0]
        if p == 0:
            return control, np.zeros((0, 2)), np.zeros((0, 2, 3)), np.zeros((0, 1))
        chunks = self._sampled_chunks(control)
        k = chunks[0][1].shape[1]
        u = np.empty((p, k))
        points = np.empty((p, k, 3))
        seg = np.empty((p, k - 1))
        for rows, uc, xyz, parts in chunks:
            u[rows] = uc
            for c in range(3):
                points[rows, :, c] = xyz[c]
            seg[rows] = parts[0]
        return control, u, points, seg

    def _sampled_chunks(self, control: NDArray[np.float64]) -> list[_Chunk]:
        """The population sampled chunk by chunk of paths (one K for all): per chunk its rows, the
        parameters ``(C, K)``, x, y, z ``(C, K)`` each, and their `segment_parts`.

        A chunk's temporaries (≈ ``_CHUNK_SAMPLES`` samples each) stay bounded and mostly in the
        cache, where one pass over the whole population per step was memory-bound.
        """
        cum, speed = self._arc_lengths(control)
        k = self.n_samples(float(cum[:, -1].max()))
        coef = curve.span_polynomials(control, self.weights)
        # the compiled sampler needs every path's length > 0 (a point-like path takes the numpy one)
        compiled = kernels.ENABLED and curve.DEGREE == 2 and bool((cum[:, -1] > 0.0).all())
        planes = None if compiled else curve.span_planes(coef)
        spans = self.n_control - curve.DEGREE
        out: list[_Chunk] = []
        # Stations drift slightly off equal spacing where a dense interval is long or turns fast;
        # if that pushes a chord past the limit, take proportionally more samples (rarely needed).
        for attempt in range(4):
            out = []
            worst = 0.0
            for rows in _chunk_rows(control.shape[0], k):
                if planes is None:
                    c = rows.stop - rows.start
                    u, x, y, z = (np.empty((c, k)) for _ in range(4))
                    parts = (np.empty((c, k - 1)), np.empty((c, k - 1)), np.empty((c, k - 1)))
                    kernels.sample_paths(self.u_dense, cum[rows], speed[rows], np.linspace(0.0, 1.0, k), coef,
                                         rows.start, u, x, y, z, *parts)
                    xyz = [x, y, z]
                else:
                    u = curve._station_parameters(self.u_dense, cum[rows], speed[rows], k)
                    xyz = curve._evaluate_planes(planes, u, first=rows.start, spans=spans)
                    parts = segment_parts(xyz)
                worst = max(worst, float(parts[0].max()))
                out.append((rows, u, xyz, parts))
            if attempt == 3 or worst <= self.spacing:
                break
            k = int(math.ceil((k - 1) * worst / self.spacing * (1.0 + _LENGTH_MARGIN))) + 1
        return out

    def _arc_lengths(self, control: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Cumulative arc length of the dense polyline (0 at ``u = 0``) and the speed |C'(u)| of every
        path at ``u_dense``, ``(P, M)`` each.

        Per knot span, its block of dense parameters times the span's degree + 1 control points of
        all paths (the only non-zero rational basis functions there): one small product per span
        (einsum's C loop: a threaded BLAS is slower on such small products when the cores are
        busy), whose chords and speeds are taken while the block is still in cache. Neither the
        dense points nor the tangents are kept.
        """
        if kernels.ENABLED:
            return kernels.arc_lengths(self._dense_r, self._dense_dr, self._span_bounds, control)
        p = control.shape[0]
        n = self.n_control
        # by_point[i, c P + p]: coordinate c of control point i of path p, so each coordinate of a
        # block is one contiguous (rows, P) slice
        by_point = np.ascontiguousarray(control.transpose(1, 2, 0)).reshape(n, 3 * p)
        m = self.u_dense.size
        b = self._span_bounds
        rows_max = int(np.diff(b).max())
        seg = np.empty((p, m))
        speed = np.empty((p, m))
        block = np.empty((rows_max + 1, 3 * p))     # row 0: the previous block's last point
        work = np.empty((rows_max, 3 * p))
        norm = np.empty((rows_max, p))
        for s in range(n - curve.DEGREE):
            lo, hi = int(b[s]), int(b[s + 1])
            r = hi - lo
            if r == 0:
                continue
            window = by_point[s:s + curve.DEGREE + 1]
            np.einsum("kj,jq->kq", self._dense_r[lo:hi], window, out=block[1:r + 1])
            if lo == 0:
                block[0] = block[1]                 # the first chord is 0: cum starts at 0
            d = np.subtract(block[1:r + 1], block[:r], out=work[:r])
            seg[:, lo:hi] = _row_norms(d, p, norm[:r]).T
            block[0] = block[r]
            np.einsum("kj,jq->kq", self._dense_dr[lo:hi], window, out=d)
            speed[:, lo:hi] = _row_norms(d, p, norm[:r]).T
        np.cumsum(seg, axis=1, out=seg)
        return seg, speed

    # --- evaluation -----------------------------------------------------------------------------
    def batch(self, X: NDArray[np.floating]) -> PathBatch:
        """The sampled population of ``X``, ready for any registered term."""
        control, _, points, seg = self._sample(self.control_points(X))
        return PathBatch(control=control, free=self.free, points=points, maps=self.maps,
                         settings=self.settings, grid_stack=self._grid_stack,
                         surface_stack=self._surface_stack, _cache={"seg": seg})

    def evaluate(self, X: NDArray[np.floating]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Objectives and constraint violations of a population.

        Parameters
        ----------
        X
            ``(P, n_var)`` decision matrix (a single row ``(n_var,)`` is taken as P = 1).

        Returns
        -------
        F, G
            ``(P, 4)`` objectives in `OBJECTIVES` order (energy in J) and ``(P, 3)`` violations in
            `CONSTRAINTS` order: ≥ 0, 0 when satisfied (pymoo: G ≤ 0 feasible).
        """
        control = self.control_points(X)
        p = control.shape[0]
        F = np.empty((p, len(registry.OBJECTIVE_TERMS)))
        G = np.empty((p, len(registry.CONSTRAINT_TERMS)))
        # The terms are per path: evaluating them chunk by chunk keeps each chunk's samples and map
        # readings in cache and gives the same values as one batch of the population.
        for rows, _, xyz, (seg, horizontal, dz) in self._sampled_chunks(control) if p else []:
            points = np.empty(xyz[0].shape + (3,))
            for c in range(3):
                points[..., c] = xyz[c]
            b = PathBatch(control=control[rows], free=self.free, points=points, maps=self.maps,
                          settings=self.settings, grid_stack=self._grid_stack,
                          surface_stack=self._surface_stack,
                          _cache={"seg": seg, "axes": xyz, "components": _components(seg, horizontal, dz)})
            F[rows] = np.column_stack([t.evaluate(b) for t in registry.OBJECTIVE_TERMS])
            G[rows] = np.column_stack([t.evaluate(b) for t in registry.CONSTRAINT_TERMS])
        self.n_evaluations += p
        return F, G

    def penalised(self, F: NDArray[np.floating], G: NDArray[np.floating]) -> NDArray[np.float64]:
        """Eq. 8: every objective plus ``settings.penalty_xi`` × the summed violations.

        √(H(−g) g²) = |g| for a violated g, so with G the summed violations the penalty is ξ ΣG.
        """
        f = np.asarray(F, dtype=np.float64)
        g = np.asarray(G, dtype=np.float64)
        n_f, n_g = len(registry.OBJECTIVE_TERMS), len(registry.CONSTRAINT_TERMS)
        if f.ndim != 2 or f.shape[1] != n_f:
            raise InputError(f"F must be (P, {n_f}), got shape {f.shape}")
        if g.shape != (f.shape[0], n_g):
            raise InputError(f"G must be ({f.shape[0]}, {n_g}), got shape {g.shape}")
        return f + self.settings.penalty_xi * np.clip(g, 0.0, None).sum(axis=1, keepdims=True)

    def summary(self, X: NDArray[np.floating]) -> dict[str, NDArray[np.float64]]:
        """Length, climb, descent (m), energy (J and Wh) and estimated flight time (s) per path."""
        return path_summary(self.sample(X), settings=self.settings)

    # --- checks ---------------------------------------------------------------------------------
    def _check_point(self, point: NDArray[np.floating], what: str) -> NDArray[np.float64]:
        p = np.asarray(point, dtype=np.float64)
        if p.shape != (3,):
            raise InputError(f"{what} must be local (x, y, z) metres, got shape {p.shape}")
        if not np.isfinite(p).all():
            raise InputError(f"{what} {p.tolist()} contains NaN or infinity")
        if (p < 0).any() or (p > self.extent + 1e-9).any():
            raise InputError(f"{what} {p.tolist()} m lies outside the box [0, {self.extent[0]:g}] x "
                             f"[0, {self.extent[1]:g}] x [0, {self.extent[2]:g}] m")
        return p

    def _check_decision(self, X: NDArray[np.floating]) -> NDArray[np.float64]:
        try:
            x = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"decision matrix is not numeric: {exc}") from None
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.n_var:
            raise InputError(
                f"decision matrix has shape {np.shape(X)}, expected (P, {self.n_var}): "
                f"x, y, z of {self.free.size} free control points (n_control = {self.n_control}, "
                f"locked: {self.locked.tolist()})")
        bad = ~np.isfinite(x).all(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            raise InputError(f"decision matrix rows {rows[:10].tolist()}{' …' if rows.size > 10 else ''} "
                             f"contain NaN or infinity")
        return x


def path_summary(points: NDArray[np.floating], *, settings: Settings = DEFAULT
                 ) -> dict[str, NDArray[np.float64]]:
    """People-facing figures of sampled paths ``(P, K, 3)``, each ``(P,)``.

    Returns
    -------
    dict
        ``length_m``, ``horizontal_m``, ``climb_m``, ``descent_m``, ``energy_j`` (eq. 5),
        ``energy_wh`` and ``flight_time_s`` (`objectives.energy.flight_time`).
    """
    c = energy_mod.path_components(points)
    e = energy_mod.energy_from_components(c["horizontal"], c["climb"], c["descent"], settings=settings)
    return {"length_m": c["length"], "horizontal_m": c["horizontal"], "climb_m": c["climb"],
            "descent_m": c["descent"], "energy_j": e, "energy_wh": energy_mod.joules_to_wh(e),
            "flight_time_s": energy_mod.flight_time(points, settings=settings)}


def _chunk_rows(p: int, k: int) -> list[slice]:
    """Consecutive row ranges of about ``_CHUNK_SAMPLES`` samples (at least one path each)."""
    step = max(1, _CHUNK_SAMPLES // max(k, 1))
    return [slice(lo, min(p, lo + step)) for lo in range(0, p, step)]


def _components(seg: NDArray[np.float64], horizontal: NDArray[np.float64], dz: NDArray[np.float64]
                ) -> dict[str, NDArray[np.float64]]:
    """`components_from_parts`, compiled when `kernels.ENABLED`."""
    if not kernels.ENABLED:
        return components_from_parts(seg, horizontal, dz)
    out = {name: np.empty(seg.shape[0]) for name in ("length", "horizontal", "climb", "descent")}
    kernels.components(seg, horizontal, dz, out["length"], out["horizontal"], out["climb"], out["descent"])
    return out


def _row_norms(d: NDArray[np.float64], p: int, out: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean norms ``(rows, P)`` of vectors stored as ``d[:, c P + p]`` (``d`` is overwritten);
    summed x² + y² + z² in that order, as the einsum over a trailing axis of 3 did."""
    d *= d
    np.add(d[:, :p], d[:, p:2 * p], out=out)
    out += d[:, 2 * p:]
    return np.sqrt(out, out=out)


# Samplers copy the maps (interleaved); evaluators of one MapSet (one per seed/niche, different
# n_control) share them instead of holding a copy each.
_STACKS: dict[tuple[int, tuple[str, ...]], tuple[weakref.ref, GridStack | None, GridStack]] = {}


def prepare_stacks(maps: MapSet) -> None:
    """Build the interleaved map stacks that every `PathEvaluator` of ``maps`` shares, ahead of the
    first one (the planner does it on a spare core while the seeds are searched).

    Raises
    ------
    DataError
        As `PathEvaluator` does: a grid map missing or of the wrong dimension.
    """
    _stacks(maps, registry.grid_maps())


def _stacks(maps: MapSet, names: tuple[str, ...]) -> tuple[GridStack | None, GridStack]:
    key = (id(maps), names)
    hit = _STACKS.get(key)
    if hit is not None and hit[0]() is maps:
        return hit[1], hit[2]
    missing = [n for n in names if n not in maps.objectives]
    if missing:
        raise DataError(f"map set lacks the objective maps {missing} (has {sorted(maps.objectives)})")
    for n in names:
        if maps.objectives[n].ndim != 3:
            raise DataError(f"objective map {n!r} must be 3-D, got {maps.objectives[n].ndim}-D")
    if maps.height.ndim != 2 or maps.obstacle.ndim != 2:
        raise DataError("height and obstacle maps must be 2-D")
    grid_maps = [maps.objectives[n] for n in names]
    # The obstacle map rides in the grid stack's padding channel when there is one (three grid
    # maps pad to four): its bilinear reading then costs no lookup of its own.
    fits = len(names) == 3 and maps.obstacle.data.shape == maps.objectives[names[0]].data.shape[:2]
    planar = [maps.obstacle] if fits else []
    grid = GridStack(grid_maps, planar=planar) if names else None
    surface = GridStack([maps.height, maps.obstacle])
    _STACKS[key] = (weakref.ref(maps), grid, surface)
    weakref.finalize(maps, _STACKS.pop, key, None)   # free the copies with the map set
    return grid, surface
