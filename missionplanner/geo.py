"""The local metric frame of a planning box.

A transverse Mercator projection centred on the box, shifted so that the box's south-west ground
corner is (0, 0, 0): x east, y north, z metres above the ground. All conversions are vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Transformer

from missionplanner.errors import InputError


@lru_cache(maxsize=64)
def _transformers(crs: str) -> tuple[Transformer, Transformer]:
    """lon/lat → ``crs`` and back, one pair per projection string (a box's frame is built more than once).

    The lon/lat side is the projection's own geographic CRS, not ``EPSG:4326``: the same PROJ pipeline
    (unit conversion and ``tmerc``, its parameters written by PROJ the same way, so the same numbers to
    the bit; tests/test_geo.py compares both on many centres and points), without the lookup of the
    EPSG code and of a WGS 84 → "unknown datum" operation in proj.db, which cost about 0.1 s of CPU
    per frame. pyproj's transformers are thread-safe (one PROJ object per thread), so one pair serves
    every thread.
    """
    projected = CRS(crs)
    geographic = projected.geodetic_crs
    return (Transformer.from_crs(geographic, projected, always_xy=True),
            Transformer.from_crs(projected, geographic, always_xy=True))


@dataclass(frozen=True)
class LocalFrame:
    """Transverse Mercator frame centred on (``lat0``, ``lon0``), origin at the box's SW corner.

    Parameters
    ----------
    lat0, lon0
        Centre of the projection, degrees.
    x_offset, y_offset
        Projected coordinates of the box's south-west corner, metres; subtracted so it becomes (0, 0).
    size
        Box extent (Lx, Ly, top) in metres.

    Examples
    --------
    A box over central Helsinki; a point goes to local metres and back:

    >>> frame = LocalFrame.from_bbox(west=24.935, south=60.164, east=24.953, north=60.179)
    >>> x, y, z = frame.to_local(60.17, 24.94, 30.0)
    >>> lat, lon, alt = frame.to_geodetic(x, y, z)
    >>> round(float(lat), 6), round(float(lon), 6), float(alt)
    (60.17, 24.94, 30.0)
    """

    lat0: float
    lon0: float
    x_offset: float
    y_offset: float
    size: tuple[float, float, float]
    _fwd: Any = field(init=False, repr=False, compare=False)
    _inv: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        crs = (f"+proj=tmerc +lat_0={self.lat0!r} +lon_0={self.lon0!r} +k=1 +x_0=0 +y_0=0 "
               "+ellps=WGS84 +units=m +no_defs")
        fwd, inv = _transformers(crs)
        object.__setattr__(self, "_fwd", fwd)
        object.__setattr__(self, "_inv", inv)

    @classmethod
    def from_bbox(cls, *, west: float, south: float, east: float, north: float,
                  top: float = 300.0, multiple_of: tuple[float, float] | None = None) -> LocalFrame:
        """The frame of a lon/lat box: width measured along the centre parallel, depth along the
        centre meridian, optionally trimmed down to a multiple of the cell size (x, y)."""
        if not (west < east and south < north):
            raise InputError(f"bbox W,S,E,N = {west},{south},{east},{north}: need W < E and S < N")
        if not (-90 <= south and north <= 90 and -180 <= west and east <= 180):
            raise InputError(f"bbox W,S,E,N = {west},{south},{east},{north} is outside lat/lon range")
        if top <= 0:
            raise InputError(f"box height (--top) must be positive, got {top}")
        lat0, lon0 = (south + north) / 2.0, (west + east) / 2.0
        probe = cls(lat0=lat0, lon0=lon0, x_offset=0.0, y_offset=0.0, size=(1.0, 1.0, top))
        xw, _ = probe._fwd.transform(west, lat0)
        xe, _ = probe._fwd.transform(east, lat0)
        _, ys = probe._fwd.transform(lon0, south)
        _, yn = probe._fwd.transform(lon0, north)
        lx, ly = float(xe - xw), float(yn - ys)
        if multiple_of is not None:
            rx, ry = multiple_of
            if rx <= 0 or ry <= 0:
                raise InputError(f"resolution must be positive, got {multiple_of}")
            lx, ly = np.floor(lx / rx + 1e-9) * rx, np.floor(ly / ry + 1e-9) * ry
            if lx <= 0 or ly <= 0:
                raise InputError(f"box {lx:.0f} x {ly:.0f} m is smaller than one cell {multiple_of}")
        return cls(lat0=lat0, lon0=lon0, x_offset=-lx / 2.0, y_offset=-ly / 2.0,
                   size=(float(lx), float(ly), float(top)))

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """The box as (west, south, east, north), degrees, the extreme lon/lat of its corners."""
        lx, ly, _ = self.size
        lat, lon, _ = self.to_geodetic(np.array([0, lx, lx, 0.0]), np.array([0, 0, ly, ly]), 0.0)
        return float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max())

    def to_local(self, lat: ArrayLike, lon: ArrayLike, alt: ArrayLike = 0.0
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Degrees and metres above ground → local x, y, z in metres."""
        e, n = self._fwd.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        alt_arr = np.broadcast_to(np.asarray(alt, dtype=float), np.shape(e)).copy()
        return np.asarray(e) - self.x_offset, np.asarray(n) - self.y_offset, alt_arr

    def to_geodetic(self, x: ArrayLike, y: ArrayLike, z: ArrayLike = 0.0
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Local x, y, z in metres → latitude, longitude (degrees) and metres above ground."""
        xa = np.asarray(x, dtype=float) + self.x_offset
        ya = np.asarray(y, dtype=float) + self.y_offset
        lon, lat = self._inv.transform(xa, ya)
        alt = np.broadcast_to(np.asarray(z, dtype=float), np.shape(lat)).copy()
        return np.asarray(lat), np.asarray(lon), alt

    def contains(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.bool_]:
        """Whether local points lie inside the box's footprint (edges included)."""
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return (xa >= 0) & (xa <= self.size[0]) & (ya >= 0) & (ya <= self.size[1])

    def as_dict(self) -> dict[str, Any]:
        """Plain values, enough to rebuild the frame (``LocalFrame(**d)``)."""
        return {"lat0": self.lat0, "lon0": self.lon0, "x_offset": self.x_offset,
                "y_offset": self.y_offset, "size": list(self.size)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LocalFrame:
        """Inverse of `as_dict`."""
        return cls(lat0=d["lat0"], lon0=d["lon0"], x_offset=d["x_offset"], y_offset=d["y_offset"],
                   size=tuple(d["size"]))
