"""Path reduction: from the planner's dense samples to as few straight legs as the maps allow.

The vertical take-off and landing columns are found first; every cruise point is then raised, by at
most the tolerance, to the floor its two adjacent legs need (z_f,min and the height map under the
legs). The greedy farthest reach (galloping, then binary search) accepts a straight leg only if every
dense point it replaces lies within ``settings.waypoint_tolerance`` and the leg, sampled every
``settings.sample_spacing`` cells and at every grid-line crossing, stays above the minimum flight
height, above the height map and under the ceiling; a leg too steep to fly at
``settings.min_leg_speed`` is split into a vertical and a level part.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import PlanningError
from missionplanner.mission.profiles import VehicleProfile
from missionplanner.mission.rates import _VERTICAL, _allowed_speed


def _segment_distance(points: NDArray[np.float64], a: NDArray[np.float64],
                      b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of each point to the segment a–b (3-D)."""
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(points)) if den == 0 else np.clip((points - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _polyline_distance(points: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of each point to the nearest segment of a polyline, one vectorised pass (K × M)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    rel = points[:, None, :] - a[None, :, :]
    t = np.where(den > 0, np.einsum("kij,ij->ki", rel, ab) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(rel - t[..., None] * ab[None], axis=2)
    return d.min(axis=1)


def _where(frame: Any, p: NDArray[np.float64]) -> str:
    lat, lon, _ = frame.to_geodetic(p[0], p[1], p[2])
    return f"lat {float(lat):.6f}, lon {float(lon):.6f}, z {p[2]:.1f} m (local x {p[0]:.1f}, y {p[1]:.1f})"


def leg_samples(a: NDArray[np.float64], b: NDArray[np.float64], *, spacing: float,
                resolution: tuple[float, float]) -> NDArray[np.float64]:
    """Points along each leg a[i]–b[i] (shapes (n, 3) → (n, L, 3)): every ``spacing`` m, where the leg
    crosses a grid line of the 2-D maps (the kinks of the bilinear height map, so a roof edge between
    two samples is not missed), and halfway between those (a bilinear cell can bulge inside).

    Examples
    --------
    A 10 m leg across a 4 m grid, sampled every 5 m: its ends and middle, the crossings at x = 4 and 8,
    and the points halfway between neighbours:

    >>> import numpy as np
    >>> s = leg_samples(np.array([[0.0, 1, 50]]), np.array([[10.0, 1, 50]]), spacing=5.0, resolution=(4.0, 4.0))
    >>> sorted(set(s[0, :, 0].round(2).tolist()))
    [0.0, 2.0, 4.0, 4.5, 5.0, 6.5, 8.0, 9.0, 10.0]
    """
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    d = b - a
    n_lin = max(int(math.ceil(float(np.linalg.norm(d, axis=1).max(initial=0.0)) / spacing)), 1) + 1
    parts = [np.broadcast_to(np.linspace(0.0, 1.0, n_lin), (len(a), n_lin))]
    for axis, res in zip((0, 1), resolution, strict=True):
        lo = np.minimum(a[:, axis], b[:, axis])
        n_cross = int(np.ceil(float(np.abs(d[:, axis]).max(initial=0.0)) / res)) + 1
        k = np.floor(lo / res)[:, None] + 1 + np.arange(n_cross)[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (k * res - a[:, axis, None]) / d[:, axis, None]
        parts.append(np.where(np.isfinite(t) & (t > 0) & (t < 1), t, 0.0))
    t = np.sort(np.concatenate(parts, axis=1), axis=1)
    t = np.concatenate([t, (t[:, 1:] + t[:, :-1]) / 2], axis=1)
    return a[:, None, :] + t[..., None] * d[:, None, :]


class _LegChecker:
    """The leg test of the waypoint reduction: deviation from the dense path, minimum height, height
    map, ceiling and the slowest speed, each vectorised over the leg's samples."""

    def __init__(self, *, orig: NDArray[np.float64], pts: NDArray[np.float64], maps: Any, z_min: float,
                 ceiling: float, tol: float, spacing: float, profile: VehicleProfile,
                 min_speed: float) -> None:
        self.orig, self.pts, self.maps = orig, pts, maps
        self.z_min, self.ceiling, self.tol, self.spacing = z_min, ceiling, tol, spacing
        self.profile, self.min_speed = profile, min_speed

    def samples(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        s = leg_samples(a, b, spacing=self.spacing, resolution=self.maps.height.spec.resolution[:2])[0]
        return s[np.argsort(np.linalg.norm(s - a, axis=1), kind="stable")]

    def straight(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> str | None:
        """Why the straight leg a–b breaks a map constraint (None if it does not)."""
        s = self.samples(a, b)
        low = s[:, 2] < self.z_min - 1e-6
        if low.any():
            return f"below the minimum flight height {self.z_min:g} m at {_where(self.maps.frame, s[low][0])}"
        top = self.maps.height.sample(s)
        hit = s[:, 2] < top - 1e-6
        if hit.any():
            k = int(np.argmax(hit))
            return (f"inside a building (height map {top[k]:.1f} m) at {_where(self.maps.frame, s[k])}")
        high = s[:, 2] > self.ceiling + 1e-6
        if high.any():
            return f"above the ceiling {self.ceiling:g} m at {_where(self.maps.frame, s[high][0])}"
        return None

    def too_steep(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        h = float(np.hypot(*(b - a)[:2]))
        return h > _VERTICAL and _allowed_speed(h, float(b[2] - a[2]), self.profile) < self.min_speed

    def valid(self, i: int, j: int) -> bool:
        a, b = self.pts[i], self.pts[j]
        if j > i + 1 and _segment_distance(self.orig[i + 1:j], a, b).max() > self.tol:
            return False
        return not self.too_steep(a, b) and self.straight(a, b) is None


def _vertical_column(path: NDArray[np.float64], *, tol: float, z_min: float, min_climb: float,
                     frame: Any, what: str) -> tuple[int, float]:
    """The vertical take-off (or, on the reversed path, landing) column: the last index still within
    ``tol`` horizontally of the end point, and the column's top (lifted to z_min when the end point is
    below it, at least ``min_climb`` above the end point)."""
    h = np.hypot(path[:, 0] - path[0, 0], path[:, 1] - path[0, 1])
    out = np.nonzero(h > tol)[0]
    i = int(out[0]) - 1 if out.size else len(path) - 1
    top = float(path[: i + 1, 2].max())
    if path[0, 2] < z_min:
        if top < z_min - tol:
            raise PlanningError(
                f"the path leaves the vertical {what} column at z {top:.1f} m, below the minimum flight "
                f"height {z_min:g} m minus the tolerance {tol:g} m, at {_where(frame, path[i])}; "
                "plan with locked take-off/landing control points (paper III-D1)")
        top = max(top, z_min)
    return i, max(top, float(path[0, 2]) + min_climb)


def _clearance_floor(pts: NDArray[np.float64], *, maps: Any, z_min: float, spacing: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Per point, the lowest z at which both legs to its neighbours clear z_min and the height map
    (sampled every ``spacing`` m along the legs, all legs in one call), and whether a building sets it."""
    seg = leg_samples(pts[:-1], pts[1:], spacing=spacing, resolution=maps.height.spec.resolution[:2])
    seg_top = maps.height.sample(seg).max(axis=1)
    near = np.full(len(pts), -np.inf)
    near[:-1] = seg_top
    near[1:] = np.maximum(near[1:], seg_top)
    return np.maximum(near, z_min), near > z_min


def _reduce(checker: _LegChecker, frame: Any) -> tuple[list[NDArray[np.float64]], int]:
    """Greedy farthest reach over ``checker.pts``: returns the kept points (with vertical/level corners
    where a leg is too steep to fly slowly enough) and the number of split legs."""
    n = len(checker.pts)
    kept = [checker.pts[0]]
    splits = 0
    a = 0
    while a < n - 1:
        if not checker.valid(a, a + 1):
            p, q = checker.pts[a], checker.pts[a + 1]
            reason = checker.straight(p, q)
            if reason is None and checker.too_steep(p, q):
                # climb first, or fly level first when descending: the corner is the higher one
                corner = np.array([p[0], p[1], q[2]]) if q[2] > p[2] else np.array([q[0], q[1], p[2]])
                dev = float(_segment_distance(corner[None], checker.orig[a], checker.orig[a + 1])[0])
                reason = (checker.straight(p, corner) or checker.straight(corner, q)
                          or (f"a leg too steep to fly at {checker.min_speed:g} m/s cannot be split within "
                              f"the tolerance ({dev:.2f} m) at {_where(frame, p)}"
                              if dev > checker.tol else None))
                if reason is None:
                    kept += [corner, q]
                    splits += 1
                    a += 1
                    continue
            raise PlanningError(f"the path cannot be turned into valid mission legs even at full density: "
                                f"leg {a}→{a + 1} is {reason or 'invalid'}")
        lo, step = a + 1, 2
        hi = None
        while hi is None:
            probe = a + step
            if probe >= n - 1:
                probe = n - 1
                if checker.valid(a, probe):
                    lo = probe
                else:
                    hi = probe
                break
            if checker.valid(a, probe):
                lo, step = probe, step * 2
            else:
                hi = probe
        if hi is not None:
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if checker.valid(a, mid):
                    lo = mid
                else:
                    hi = mid
        kept.append(checker.pts[lo])
        a = lo
    return kept, splits


def cruise_points(p: NDArray[np.float64], *, maps: Any, tol: float, z_min: float, min_climb: float,
                  spacing: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The dense path between the take-off and landing columns: ``orig`` as planned, ``pts`` with the
    column tops as ends and every point raised to the floor its two adjacent legs need, and ``lift``,
    how much each point was raised.

    Raises
    ------
    PlanningError
        A column that leaves below z_min, start and goal within the tolerance of each other, or a point
        that would need more than the tolerance of lift (says where).
    """
    frame = maps.frame
    i_up, z_up = _vertical_column(p, tol=tol, z_min=z_min, min_climb=min_climb, frame=frame, what="take-off")
    j, z_down = _vertical_column(p[::-1], tol=tol, z_min=z_min, min_climb=min_climb, frame=frame, what="landing")
    i_down = len(p) - 1 - j
    if i_down <= i_up:
        raise PlanningError(f"start and goal are within the tolerance {tol:g} m of each other horizontally "
                            f"({_where(frame, p[0])}): nothing to cruise")
    orig = p[i_up:i_down + 1]
    pts = orig.copy()
    pts[0] = (p[0, 0], p[0, 1], z_up)
    pts[-1] = (p[-1, 0], p[-1, 1], z_down)
    # Lift, by at most the tolerance, every point to the floor its two adjacent legs need: z_min (the
    # curve only approaches its locked control points) and the height map under those legs (samples a
    # few dm inside a building edge between or at the planner's points). After that even the densest
    # legs are valid; a deeper dip is refused.
    floor, building = _clearance_floor(pts, maps=maps, z_min=z_min, spacing=spacing)
    lift = floor - pts[:, 2]
    if lift.max() > tol:
        k = int(np.argmax(lift))
        what = (f"inside a building (height map {floor[k]:.1f} m)" if building[k]
                else f"below the minimum flight height {z_min:g} m")
        raise PlanningError(f"the path is {lift[k]:.1f} m {what} outside the vertical take-off/landing legs, "
                            f"more than the tolerance {tol:g} m, at {_where(frame, orig[k])}")
    pts[:, 2] = np.maximum(pts[:, 2], floor)
    return orig, pts, lift


def reduce_path(orig: NDArray[np.float64], pts: NDArray[np.float64], *, maps: Any, z_min: float,
                ceiling: float, tol: float, spacing: float, profile: VehicleProfile,
                min_speed: float) -> tuple[list[NDArray[np.float64]], int]:
    """As few straight legs as the maps allow over ``pts`` (the lifted ``orig``): the kept points,
    corners of split legs included, and the number of split legs (see the module docstring)."""
    checker = _LegChecker(orig=orig, pts=pts, maps=maps, z_min=z_min, ceiling=ceiling, tol=tol,
                          spacing=spacing, profile=profile, min_speed=min_speed)
    return _reduce(checker, maps.frame)
