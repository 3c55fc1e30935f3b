"""Radio towers: OpenCelliD CSV exports, and the choice between them and the OSM masts of the city.

The radio map (III-C4) needs at least one tower: an OpenCelliD file if given, else the OSM
communication towers, else (with a note in the report) every ``man_made=mast|tower``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from missionplanner.errors import DataError, InputError
from missionplanner.settings import DEFAULT, Settings

__all__ = ["OPENCELLID_HEADER", "RADIO_TYPES", "TOWER_COLUMNS", "choose_towers", "read_towers"]

RADIO_TYPES = ("GSM", "UMTS", "LTE", "NR", "CDMA", "NBIOT")
# OpenCelliD column spellings: standard export first, then the VIAS / older variant
TOWER_COLUMNS = {"radio": ("radio", "radio_type"), "lon": ("lon", "long", "longitude"),
                 "lat": ("lat", "latitude"), "samples": ("samples",)}
OPENCELLID_HEADER = ("radio", "mcc", "net", "area", "cell", "unit", "lon", "lat", "range", "samples",
                     "changeable", "created", "updated", "averageSignal")


def read_towers(path: str | Path, *, settings: Settings = DEFAULT) -> pd.DataFrame:
    """Radio towers from an OpenCelliD CSV: the standard export (``radio,mcc,net,area,cell,unit,lon,lat,
    range,samples,…``, with or without its header line) or the variant with ``radio_type``/``long``.
    Keeps the radio types and minimum sample count of the settings; extra columns are ignored;
    duplicate positions are merged.

    Raises
    ------
    InputError
        The file does not exist.
    DataError
        The file is not a CSV with a radio type, longitude, latitude and samples column, or a value is
        not a number.

    Examples
    --------
    A headerless standard export: an LTE cell with enough samples, one with too few, a GSM cell:

    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> csv_path = Path(tmp.name) / "cells.csv"
    >>> _ = csv_path.write_text("LTE,244,5,1,1,0,24.94,60.17,500,80,1,0,0,0\\n"
    ...                         "LTE,244,5,1,2,0,24.95,60.17,500,3,1,0,0,0\\n"
    ...                         "GSM,244,5,1,3,0,24.96,60.17,500,90,1,0,0,0\\n")
    >>> towers = read_towers(csv_path)
    >>> towers[["lon", "lat", "source"]].values.tolist(), towers.attrs["rows"]
    ([[24.94, 60.17, 'opencellid']], 3)
    >>> tmp.cleanup()
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"towers file {p} does not exist")
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"towers file {p}: cannot read it as text CSV ({exc})") from exc
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise DataError(f"towers file {p} is empty")
    head = [c.strip() for c in rows[0]]
    if head and head[0].upper() in RADIO_TYPES:
        header, body = list(OPENCELLID_HEADER), rows  # headerless standard export
    else:
        header, body = head, rows[1:]
    lower = [h.lower() for h in header]
    idx: dict[str, int] = {}
    for key, names in TOWER_COLUMNS.items():
        for nm in names:
            if nm.lower() in lower:
                idx[key] = lower.index(nm.lower())
                break
    missing = [k for k in TOWER_COLUMNS if k not in idx]
    if missing:
        raise DataError(
            f"towers file {p}: unknown columns {header[:12]}; need OpenCelliD columns "
            f"radio (or radio_type), lon (or long), lat and samples — missing {', '.join(missing)}")
    keep_radio = {r.upper() for r in settings.tower_radio}
    out = []
    n_rows = 0
    for line_no, r in enumerate(body, start=2 if body is not rows else 1):
        n_rows += 1
        try:
            radio = r[idx["radio"]].strip().upper()
            lon, lat = float(r[idx["lon"]]), float(r[idx["lat"]])
            samples = float(r[idx["samples"]] or 0)
        except (IndexError, ValueError) as exc:
            raise DataError(f"towers file {p}, line {line_no}: {exc}") from exc
        if not (-180 <= lon <= 180 and -90 <= lat <= 90):
            raise DataError(f"towers file {p}, line {line_no}: lon/lat {lon},{lat} out of range")
        if radio in keep_radio and samples >= settings.tower_min_samples:
            out.append({"lon": lon, "lat": lat, "height": np.nan, "source": "opencellid"})
    df = pd.DataFrame(out, columns=["lon", "lat", "height", "source"])
    df = df.drop_duplicates(subset=["lon", "lat"]).reset_index(drop=True)
    df.attrs["rows"] = n_rows
    return df


def choose_towers(osm_towers: list[dict[str, Any]], any_masts: list[dict[str, Any]],
                  towers_csv: Path | None, *, name: str, settings: Settings,
                  report: dict[str, Any]) -> pd.DataFrame:
    """The towers of a city: the OpenCelliD file if given, else the OSM communication towers, else
    all OSM masts (noted in ``report["messages"]``); the source goes into ``report["tower_source"]``."""
    cols = ["lon", "lat", "height", "source"]
    msgs = report.setdefault("messages", [])
    if towers_csv is not None:
        df = read_towers(towers_csv, settings=settings)
        report["tower_source"] = f"OpenCelliD {Path(towers_csv).name}"
        report["tower_rows"] = df.attrs.get("rows", 0)
        if df.empty:
            raise DataError(
                f"towers file {towers_csv}: no {'/'.join(settings.tower_radio)} rows with at least "
                f"{settings.tower_min_samples} samples (settings tower_radio, tower_min_samples)")
        return df
    if osm_towers:
        report["tower_source"] = "OSM man_made=mast|tower with tower:type=communication"
        return pd.DataFrame(osm_towers)[cols].drop_duplicates(subset=["lon", "lat"]).reset_index(drop=True)
    if any_masts:
        report["tower_source"] = "OSM man_made=mast|tower (fallback: no communication towers)"
        msgs.append(f"no communication towers in {name}: using all {len(any_masts)} man_made=mast|tower "
                    "points as radio towers; give --towers CSV (OpenCelliD) for real cells")
        report["tower_fallback"] = True
        return pd.DataFrame(any_masts)[cols].drop_duplicates(subset=["lon", "lat"]).reset_index(drop=True)
    raise DataError(f"{name}: no radio towers (no man_made=mast|tower in the data); the radio map needs "
                    "at least one: give --towers FILE.csv (an OpenCelliD export)")

