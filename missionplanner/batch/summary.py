"""What a batch leaves beside its run logs: ``summary.csv`` (one row per pair) and ``corridors.png``
(how many selected paths cross each cell of the city's map)."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.batch.runner import ROW_FIELDS
from missionplanner.fileio import save_figure, write_atomic

if TYPE_CHECKING:
    from missionplanner.grids import MapSet

__all__ = ["SUMMARY_COLUMNS", "write_summary", "corridor_density", "plot_corridors"]

SUMMARY_COLUMNS = ROW_FIELDS


def write_summary(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """``summary.csv``: `SUMMARY_COLUMNS`, one row per pair in the given order, written atomically.
    Empty cells where a failed pair has no value; ``energy`` in J, the selected path's objectives.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "summary.csv"
    >>> _ = write_summary([{"name": "a", "status": "ok", "length_m": 312.5, "n_p": 7},
    ...                    {"name": "b", "status": "failed", "error": "PlanningError: no seed path"}], out)
    >>> print(out.read_text().splitlines()[2])
    b,failed,,,,,,,,,,,,,,,,,,,PlanningError: no seed path
    """
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in SUMMARY_COLUMNS})
    return write_atomic(path, buf.getvalue())


def corridor_density(maps: MapSet, paths: Sequence[NDArray[np.floating]]) -> NDArray[np.int64]:
    """``(nx, ny)``: how many of ``paths`` (each (K, 3) local metres) cross each map cell; a path counts
    once per cell, however long it stays there (resampled at half a cell so that no cell is skipped).

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.samples import block_maps
    >>> maps = block_maps(tempfile.mkdtemp())
    >>> line = np.array([[10.0, 10.0, 60.0], [10.0, 50.0, 60.0]])
    >>> d = corridor_density(maps, [line, line + [0, 0, 10]])
    >>> int(d.max()), int((d > 0).sum())
    (2, 11)
    """
    nx, ny = maps.buildings.shape
    rx, ry = (float(v) for v in maps.spec.resolution[:2])
    out = np.zeros((nx, ny), dtype=np.int64)
    for p in paths:
        p = np.asarray(p, dtype=float)[:, :2]
        if len(p) == 0:
            continue
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / (0.5 * min(rx, ry)))) + 1))
        x, y = np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])
        i = np.clip(np.rint(x / rx).astype(int), 0, nx - 1)
        j = np.clip(np.rint(y / ry).astype(int), 0, ny - 1)
        cells = np.unique(i * ny + j)
        out.flat[cells] += 1
    return out


def plot_corridors(maps: MapSet, paths: Mapping[str, NDArray[np.floating]], path: str | Path, *,
                   title: str = "") -> Path:
    """``corridors.png``: the density of the selected paths (`corridor_density`) over the city's map
    (streets, water, buildings by height), with each pair's start and goal. Written atomically.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from missionplanner.samples import block_maps
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> line = np.array([[10.0, 10.0, 60.0], [200.0, 200.0, 60.0]])
    >>> plot_corridors(maps, {"a": line}, tmp / "corridors.png").stat().st_size > 10_000
    True
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from missionplanner.maps import add_geodetic_axes, underlay, underlay_image

    lx, ly = (float(v) for v in maps.spec.extent[:2])
    extent = (0.0, lx, 0.0, ly)
    density = corridor_density(maps, list(paths.values()))
    fig, ax = plt.subplots(figsize=(9, 8), constrained_layout=True)
    ax.imshow(underlay_image(underlay(maps.metadata), maps.height.data), origin="lower", extent=extent,
              interpolation="nearest")
    if density.max() > 0:
        shown = np.ma.masked_equal(density, 0).T
        norm = LogNorm(vmin=1, vmax=max(2, int(density.max()))) if density.max() > 10 else None
        im = ax.imshow(shown, origin="lower", extent=extent, cmap="plasma", alpha=0.85, interpolation="nearest",
                       norm=norm, vmin=None if norm else 1, vmax=None if norm else max(1, int(density.max())))
        fig.colorbar(im, ax=ax, shrink=0.8, label="selected paths through the cell")
    for p in paths.values():
        p = np.asarray(p, dtype=float)
        if len(p):
            ax.plot(p[[0, -1], 0], p[[0, -1], 1], "o", ms=3, color="black", alpha=0.6)
    ax.set_xlim(0, lx)
    ax.set_ylim(0, ly)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    add_geodetic_axes(ax, maps.frame)
    ax.set_title(title or f"{len(paths)} selected paths of {maps.metadata.get('city', 'the city')} "
                 "(dots: starts and goals)   © OpenStreetMap contributors", fontsize=9)
    return save_figure(fig, path, dpi=110)
