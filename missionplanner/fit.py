"""The least-squares NURBS fit of a seed (paper IV-B) and the errors that ANCP compares with a threshold.

A seed (`missionplanner.seeding`) is a smoothed polyline; `fit_curve` approximates it with a degree-2
NURBS curve whose fixed control points (start, goal, locked take-off and landing points: III-D1) are
held by its `ControlLayout`. `ancp_error` is the error that `missionplanner.ancp` compares with τ, in
the reading the setting ``ancp_normalisation`` names (eq. 13 as printed by default).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from missionplanner.errors import PlanningError
from missionplanner.seeding import Seed
from missionplanner.settings import DEFAULT, Settings


@dataclass
class ControlLayout:
    """Which control points are fixed (start, goal, locked take-off/landing points) and the weights.

    Parameters
    ----------
    template
        ``(n_control, 3)`` control points with the fixed ones filled in (free ones are zero).
    weights
        ``(n_control,)`` NURBS weights.
    free
        Indices of the free (decision) control points.
    lower, upper
        ``(3,)`` bounds of a free control point, metres.
    """

    template: NDArray[np.float64]
    weights: NDArray[np.float64]
    free: NDArray[np.int64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @property
    def n_control(self) -> int:
        return int(self.weights.shape[0])

    @property
    def fixed(self) -> NDArray[np.int64]:
        return np.setdiff1d(np.arange(self.n_control), self.free)


def layout_from_evaluator(evaluator: Any) -> ControlLayout:
    """The fixed/free layout of a `missionplanner.evaluation.PathEvaluator`, the one source of truth
    for III-D1 (locked take-off and landing points) once the planner has built it."""
    template = np.asarray(evaluator.control_points(np.zeros((1, evaluator.n_var))))[0].astype(float)
    free = np.asarray(evaluator.free, dtype=np.int64)
    xl = np.asarray(evaluator.xl, dtype=float).reshape(-1, 3)
    xu = np.asarray(evaluator.xu, dtype=float).reshape(-1, 3)
    template[free] = 0.0
    return ControlLayout(template=template, weights=np.asarray(evaluator.weights, dtype=float).copy(),
                         free=free, lower=xl.min(axis=0), upper=xu.max(axis=0))


def control_layout(*, start: NDArray[np.floating], goal: NDArray[np.floating], n_control: int,
                   size: Sequence[float] | NDArray[np.floating], min_height: float, settings: Settings = DEFAULT
                   ) -> ControlLayout:
    """The layout of III-D1 without maps: P0 = start, P(n-1) = goal; a start (goal) below the minimum
    flight height locks P1 (P(n-2)) straight above it at that height with weight ``locked_weight``.

    Raises
    ------
    PlanningError
        When ``n_control`` leaves no free control point.
    """
    start = np.asarray(start, dtype=float).reshape(3)
    goal = np.asarray(goal, dtype=float).reshape(3)
    need = min_control_points(start=start, goal=goal, min_height=min_height)
    if n_control < need:
        raise PlanningError(f"{n_control} control points leave no free one (need at least {need})")
    template = np.zeros((n_control, 3))
    weights = np.ones(n_control)
    template[0], template[-1] = start, goal
    fixed = [0, n_control - 1]
    if start[2] < min_height:
        template[1] = (start[0], start[1], min_height)
        weights[1] = settings.locked_weight
        fixed.append(1)
    if goal[2] < min_height:
        template[-2] = (goal[0], goal[1], min_height)
        weights[-2] = settings.locked_weight
        fixed.append(n_control - 2)
    free = np.setdiff1d(np.arange(n_control), fixed)
    return ControlLayout(template=template, weights=weights, free=free.astype(np.int64),
                         lower=np.zeros(3), upper=np.asarray(size, dtype=float))


def min_control_points(*, start: NDArray[np.floating], goal: NDArray[np.floating],
                       min_height: float) -> int:
    """Smallest control-point count that leaves one free point: 3, plus one per locked end."""
    return 3 + int(np.asarray(start)[2] < min_height) + int(np.asarray(goal)[2] < min_height)


def chord_parameters(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """Chord-length curve parameters in [0, 1] of a polyline's points (Piegl & Tiller 9.2)."""
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(d)])
    return u / u[-1] if u[-1] > 0 else np.linspace(0.0, 1.0, len(points))


@dataclass
class CurveFit:
    """A least-squares NURBS fit: control points and the curve parameter of every target point."""

    control: NDArray[np.float64]
    u: NDArray[np.float64]


def fit_curve(points: NDArray[np.floating], layout: ControlLayout, *,
              min_height: float | None = None, iterations: int = 3) -> CurveFit:
    """Least-squares NURBS fit of a polyline with the fixed control points held (IV-B).

    The rational basis is linear in the control points for fixed weights, so the free points solve
    one linear least-squares problem at given parameters. The parameters start as chord lengths and
    are then corrected ``iterations`` times by projecting every target point onto the fitted curve
    (Hoschek's parameter correction): a weight-100 locked point holds the curve near itself over much
    of its basis support, where chord-length parameters would pull target points onto it. The free
    points are finally clipped to the decision bounds (and z to ``min_height``: eq. 9 holds).

    Parameters
    ----------
    points
        ``(M, 3)`` target polyline from the first to the last non-leg point (locked point or start).
    layout
        Fixed points, weights and bounds.
    min_height
        Lower bound of the free points' z.
    iterations
        Parameter-correction rounds.

    Examples
    --------
    A straight 400 m line at 60 m with five control points, the ends fixed: the three free points
    fall on the line, the middle one halfway:

    >>> import numpy as np
    >>> start, goal = np.array([0.0, 50, 60]), np.array([400.0, 50, 60])
    >>> layout = control_layout(start=start, goal=goal, n_control=5, size=(400, 100, 150), min_height=50.0)
    >>> fitted = fit_curve(np.linspace(start, goal, 41), layout, min_height=50.0)
    >>> fitted.control[layout.free].round(0).tolist()
    [[67.0, 50.0, 60.0], [200.0, 50.0, 60.0], [333.0, 50.0, 60.0]]
    """
    from missionplanner.curve import rational_basis

    q = np.asarray(points, dtype=np.float64)
    n = layout.n_control
    u = chord_parameters(q)
    # The polyline starts at a locked point or the start; their rows are exact by construction and
    # the curve reaches a locked point only approximately, so they are left out of the fit.
    fit_rows = np.ones(len(q), dtype=bool)
    fit_rows[0] = fit_rows[-1] = False
    if fit_rows.sum() == 0:
        fit_rows[:] = True
    fixed, free = layout.fixed, layout.free
    lower = layout.lower.copy()
    if min_height is not None:
        lower[2] = max(lower[2], min_height)
    dense_u = _dense_u(max(20 * len(q), 2000))
    dense_cols, dense_r = _sparse_basis(layout.weights, dense_u)   # the same for every correction
    control = layout.template.copy()
    for it in range(iterations + 1):
        basis = rational_basis(n, u[fit_rows], layout.weights)
        rhs = q[fit_rows] - basis[:, fixed] @ layout.template[fixed]
        sol, *_ = np.linalg.lstsq(basis[:, free], rhs, rcond=None)
        control = layout.template.copy()
        control[free] = np.clip(sol, lower, layout.upper)
        if it == iterations:
            break
        dense = np.einsum("mj,mjk->mk", dense_r, control[dense_cols])
        new_u = dense_u[cKDTree(dense).query(q)[1]]
        new_u[0], new_u[-1] = u[0], u[-1]
        u = np.maximum.accumulate(new_u)  # the order along the path is kept
    return CurveFit(control=control, u=u)


def chamfer_distance(a: NDArray[np.floating], b: NDArray[np.floating]) -> float:
    """Adjusted Chamfer distance of eq. 13: the larger of the two directed sums of squared
    nearest-neighbour distances, in the points' units (squared)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ab = cKDTree(b).query(a)[0]
    ba = cKDTree(a).query(b)[0]
    return float(max(np.square(ab).sum(), np.square(ba).sum()))


@functools.lru_cache(maxsize=16)
def _dense_u(n_points: int) -> NDArray[np.float64]:
    """Curve parameters dense enough for arc length: uniform, plus geometric clusters at both ends,
    where a weight-100 locked point packs the whole vertical leg into u < 1e-3. Cached read-only:
    ANCP asks for the same set in every one of its ~60 fits of a seed."""
    ends = np.geomspace(1e-8, 2e-2, 400)
    u = np.unique(np.concatenate([np.linspace(0.0, 1.0, n_points), ends, 1.0 - ends]))
    u.setflags(write=False)
    return u


def _sparse_basis(weights: NDArray[np.float64], u: NDArray[np.float64]
                  ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The degree + 1 non-zero rational basis functions at each ``u``: their control-point indices
    and values, so that ``einsum("mj,mjk->mk", values, control[indices])`` is the curve at ``u``.

    The same curve as `missionplanner.curve.evaluate_curves` (to rounding) without its dense
    ``(len(u), n_control)`` basis: the parameter correction evaluates 20 points per seed node at
    every count ANCP tries, which at 10 km (1 100 nodes, counts up to 60) was most of ANCP's time.
    """
    from missionplanner.curve import DEGREE, basis_functions

    span, vals = basis_functions(len(weights), u)
    cols = span[:, None] - DEGREE + np.arange(DEGREE + 1)
    nw = vals * weights[cols]
    return cols, nw / nw.sum(axis=1, keepdims=True)


def curve_correspondents(seed: Seed, fit: CurveFit, weights: NDArray[np.floating]) -> NDArray[np.float64]:
    """One curve point per seed node: ``C(u_k)`` at the fit's (corrected) parameter of each flight
    node, and for the vertical legs the curve point at the node's distance from start (goal).

    These are "the same number of curve points" of eq. 13; pairing them with the nodes the fit was
    made for keeps the sampling phase out of the error (equidistant points would be charged up to
    half a 14–17 m diagonal step per node, a floor far above τ for long paths).
    """
    from missionplanner.curve import evaluate_curves

    ctrl = np.asarray(fit.control, dtype=float)
    w = np.asarray(weights, dtype=float)
    body = evaluate_curves(ctrl[None], w, fit.u)[0]
    parts = [body]
    if seed.head or seed.tail:
        dense = evaluate_curves(ctrl[None], w, _dense_u(2000))[0]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
        if seed.head:
            legs = seed.nodes[:seed.head + 1]
            d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(legs, axis=0), axis=1))])[:-1]
            parts.insert(0, np.column_stack([np.interp(d, s, dense[:, k]) for k in range(3)]))
        if seed.tail:
            legs = seed.nodes[len(seed.nodes) - seed.tail - 1:][::-1]
            d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(legs, axis=0), axis=1))])[:-1]
            back = s[-1] - d
            parts.append(np.column_stack([np.interp(back, s, dense[:, k]) for k in range(3)])[::-1])
    return np.vstack(parts)


def fit_error(seed: Seed, fit: CurveFit, weights: NDArray[np.floating], *,
              cell: Sequence[float], reference: str = "smoothed") -> float:
    """Eq. 13 between the seed's nodes and as many curve points (`curve_correspondents`), in
    Dijkstra cells (coordinates divided by the Dijkstra resolution per axis)."""
    scale = np.asarray(cell, dtype=float)
    pts = curve_correspondents(seed, fit, weights)
    return chamfer_distance(pts / scale, seed.reference(reference) / scale)


def vias_error(seed: Seed, fit: CurveFit, weights: NDArray[np.floating], *,
               settings: Settings = DEFAULT) -> float:
    """The authors' ANCP error (VIAS ``get_optimal_num_cp``) per metre of the reference polyline.

    The curve is sampled at ``ceil(L_c / h)`` points equally spaced in arc length (L_c its length,
    h = ``0.5 × min(settings.resolution)``, VIAS's ``waypoint_resolution``); the error is the larger
    of the two directed sums of unsquared nearest-neighbour distances between those points and the
    reference nodes (``settings.ancp_reference``), metres, divided by the reference's length.
    """
    from missionplanner.curve import evaluate_curves, resample_equidistant

    ref = seed.reference(settings.ancp_reference)
    dense = evaluate_curves(np.asarray(fit.control, dtype=float)[None], np.asarray(weights, dtype=float),
                            _dense_u(4000))
    curve_length = float(np.linalg.norm(np.diff(dense[0], axis=0), axis=1).sum())
    spacing = 0.5 * float(min(settings.resolution))
    pts = resample_equidistant(dense, max(2, int(np.ceil(curve_length / spacing))))[0]
    ab = cKDTree(ref).query(pts)[0]
    ba = cKDTree(pts).query(ref)[0]
    length = float(np.linalg.norm(np.diff(ref, axis=0), axis=1).sum())
    # np.sum: scipy's stubs type a query's distances as "float or array"
    return float(max(np.sum(ab), np.sum(ba))) / max(length, 1e-9)


def ancp_error(seed: Seed, fit: CurveFit, weights: NDArray[np.floating], *,
               settings: Settings = DEFAULT) -> float:
    """The error ANCP compares with its threshold, by ``settings.ancp_normalisation``.

    ``"none"``: eq. 13 in Dijkstra cells² (against ``ancp_tau``); ``"vias"``: `vias_error` (against
    ``ancp_vias_threshold``); ``"length"``: eq. 13 in metres² divided by the reference polyline's
    length in metres (against ``ancp_tau``).
    """
    reference = settings.ancp_reference
    mode = settings.ancp_normalisation
    if mode == "none":
        return fit_error(seed, fit, weights, cell=settings.dijkstra_resolution, reference=reference)
    if mode == "vias":
        return vias_error(seed, fit, weights, settings=settings)
    # "length" (`Settings` admits no other value)
    ref = seed.reference(reference)
    length = float(np.linalg.norm(np.diff(ref, axis=0), axis=1).sum())
    return fit_error(seed, fit, weights, cell=(1.0, 1.0, 1.0), reference=reference) / max(length, 1e-9)
