"""JSON encoding of log messages: numpy arrays written without a per-number Python step, numbers
rounded for compact logs, time stamps, and the mission plan both ways.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from missionplanner.errors import InputError
from missionplanner.mission.items import MissionItem, MissionPlan

# JSON encoding. orjson writes numpy arrays natively (OPT_SERIALIZE_NUMPY): a Pareto set of 136 paths
# of 1000 points is 400 000 numbers, and any per-number Python step costs seconds (issue 16). Floats are
# written in their shortest round-trip form, as the standard library writes them, so a reader gets the same
# numbers; NaN and infinities become null, as the schemas say (orjson does that itself).

_JSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _json_default(obj: Any) -> Any:
    """What orjson does not write by itself, as a value it does write (it calls this again on the result).

    Parameters
    ----------
    obj
        A value orjson refused: a numpy array it cannot take as it is (0-d, strided, object or big-endian
        dtype), a set, a non-dict mapping, a path, bytes, an object with ``as_dict``; anything else is
        written as its ``str``.

    Returns
    -------
    Any
        A JSON-ready stand-in: a contiguous copy or list of an array, a list, a dict, a str.
    """
    if isinstance(obj, np.ndarray):
        if obj.ndim == 0:
            return obj.item()
        flat = np.ascontiguousarray(obj)
        # a contiguous array that came here has a dtype orjson does not take: give it Python values
        return flat if flat is not obj else obj.tolist()
    if isinstance(obj, np.floating):  # float128: orjson takes floats up to 64 bits
        return float(obj)
    if isinstance(obj, (set, frozenset)):
        return list(obj)
    if isinstance(obj, Mapping):
        return dict(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(obj)).decode("ascii")
    if hasattr(obj, "as_dict"):
        return obj.as_dict()
    return str(obj)


def _dumps(obj: Any) -> bytes:
    """Compact JSON of a message: dicts, lists, tuples, numpy arrays and scalars, enums (their value),
    dataclasses (fields not starting with ``_``); NaN and infinities become null.

    Raises
    ------
    InputError
        The value cannot be JSON: an integer beyond 64 bits, a key that is not a str, number, bool or
        None, nesting deeper than 254 levels.

    Examples
    --------
    >>> _dumps({"F": np.array([[1.5, np.nan]]), "ok": np.bool_(True), "n": np.int64(3)})
    b'{"F":[[1.5,null]],"ok":true,"n":3}'
    """
    try:
        return orjson.dumps(obj, default=_json_default, option=_JSON_OPTIONS)
    except orjson.JSONEncodeError as exc:
        raise InputError(f"a log message cannot be written as JSON: {exc}") from exc


_POW10 = 10.0 ** np.arange(23)  # the powers of ten a float64 holds exactly


def _sig(values: Any, digits: int = 6) -> np.ndarray:
    """Values rounded to ``digits`` significant digits, the same numbers as ``float(f"{v:.{digits}g}")``
    (compact JSON for per-generation logs); NaN and infinities stay (written as null).

    Vectorised: ``v × 10^k`` (or ``v / 10^-k``) with an exact power of ten is one correctly rounded
    operation, so its nearest integer is the decimal rounding unless it lies within a hair of a half;
    those few values, and magnitudes beyond 10^±22, go through the string formatting instead.
    """
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    flat = arr.ravel()
    out = flat.copy()
    todo = np.flatnonzero(np.isfinite(flat) & (flat != 0.0))
    v = flat[todo]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        k = digits - 1 - np.floor(np.log10(np.abs(v))).astype(np.int64)
        scale = _POW10[np.minimum(np.abs(k), len(_POW10) - 1)]
        q = np.where(k >= 0, v * scale, v / scale)
        n = np.rint(q)
        rounded = np.where(k >= 0, n / scale, n * scale)
    aq = np.abs(q)
    exact = ((np.abs(k) < len(_POW10)) & (aq >= 10.0 ** (digits - 1)) & (aq < 10.0 ** digits)
             & (np.abs(aq - np.floor(aq) - 0.5) > 1e-6))
    for j in np.flatnonzero(~exact).tolist():
        rounded[j] = float(f"{v[j]:.{digits}g}")
    out[todo] = rounded
    return out.reshape(arr.shape)


def _stamp(t: float) -> dict[str, int]:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _points3(arr: Any, decimals: int = 3) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"expected an (N, 3) array of points, got shape {a.shape}")
    return np.round(a, decimals)


def _item_dict(it: MissionItem) -> dict[str, Any]:
    return {"seq": int(it.seq), "command": int(it.command), "frame": int(it.frame),
            "params": [None if math.isnan(p) else float(p) for p in it.params], "current": int(it.current),
            "autocontinue": int(it.autocontinue), "mission_type": int(it.mission_type)}


def _item_from_dict(d: Mapping[str, Any]) -> MissionItem:
    return MissionItem(seq=int(d["seq"]), command=int(d["command"]), frame=int(d["frame"]),
                       # a tuple of any length: MissionItem refuses all but seven params
                       params=tuple(math.nan if p is None else float(p) for p in d["params"]),  # type: ignore[arg-type]
                       current=int(d["current"]), autocontinue=int(d["autocontinue"]),
                       mission_type=int(d["mission_type"]))


def _plan_dict(plan: MissionPlan, t: float) -> dict[str, Any]:
    return {"timestamp": _stamp(t), "firmware": plan.firmware, "vehicle": plan.vehicle,
            "home": None if plan.home is None else [float(v) for v in plan.home],
            "cruise_speed": float(plan.cruise_speed), "hover_speed": float(plan.hover_speed),
            "mission": [_item_dict(i) for i in plan.mission], "fence": [_item_dict(i) for i in plan.fence],
            "rally": [_item_dict(i) for i in plan.rally]}


def _plan_from_dict(d: Mapping[str, Any]) -> MissionPlan:
    home = d.get("home")
    return MissionPlan(mission=[_item_from_dict(i) for i in d["mission"]],
                       fence=[_item_from_dict(i) for i in d["fence"]],
                       rally=[_item_from_dict(i) for i in d["rally"]],
                       # the three numbers _plan_dict wrote
                       home=None if home is None else tuple(float(v) for v in home),  # type: ignore[arg-type]
                       firmware=d["firmware"], vehicle=d["vehicle"],
                       cruise_speed=float(d.get("cruise_speed", 14.0)),
                       hover_speed=float(d.get("hover_speed", 5.0)))
