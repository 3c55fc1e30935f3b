"""What a batch leaves beside its run logs: ``summary.csv`` (one row per pair) and the counts behind
``corridors.png`` (how many selected paths cross each cell of the city's map, `corridor_density`; the
picture is `missionplanner.plotting.plot_corridors`)."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.batch.runner import ROW_FIELDS
from missionplanner.fileio import write_atomic

if TYPE_CHECKING:
    from missionplanner.grids import MapSet

__all__ = ["SUMMARY_COLUMNS", "write_summary", "corridor_density"]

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
