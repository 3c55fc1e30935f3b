"""Picking one path from the Pareto set (paper V-B4): the knee point, preference weights, or an index.

All rules work on the objective values after min–max normalisation over the Pareto set, so an
objective measured in joules does not drown one measured in map units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from missionplanner.errors import InputError
from missionplanner.objectives import OBJECTIVES
from missionplanner.settings import Settings


@dataclass(frozen=True)
class Selection:
    """A parsed selection rule: ``kind`` is ``"knee"``, ``"weights"`` or ``"index"``."""

    kind: str
    weights: tuple[float, ...] | None = None
    index: int | None = None

    @property
    def named_weights(self) -> dict[str, float] | None:
        """The weights by objective name (``None`` unless ``kind == "weights"``), as logs store them."""
        return None if self.weights is None else dict(zip(OBJECTIVES, self.weights, strict=True))

    def __str__(self) -> str:
        if self.kind == "weights":
            assert self.weights is not None
            return "weights:" + ",".join(f"{n}={w:g}" for n, w in zip(OBJECTIVES, self.weights, strict=True) if w)
        if self.kind == "index":
            return f"index:{self.index}"
        return "knee"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_selection(text: str, *, objectives: Sequence[str] = OBJECTIVES) -> Selection:
    """Parse ``knee``, ``weights:risk=2,noise=1`` (unnamed objectives weigh 0), ``weights:2,0,0,1``
    (one weight per objective, in their order) or ``index:K``.

    Examples
    --------
    >>> parse_selection("weights:risk=2,noise=1") == parse_selection("weights:2,0,0,1")
    True
    >>> str(parse_selection("weights:0.5,0.5,0,0")), parse_selection("index:3").index
    ('weights:risk=0.5,radio=0.5', 3)

    Raises
    ------
    InputError
        For an unknown rule, an unknown or repeated objective name, a weight that is not a non-negative
        number, all-zero weights, or an index that is not a non-negative integer.
    """
    rule = text.strip()
    if rule == "knee":
        return Selection("knee")
    kind, sep, body = rule.partition(":")
    if not sep:
        raise InputError(f"unknown selection {text!r}: use knee, weights:NAME=W,... or index:K")
    if kind == "index":
        try:
            k = int(body)
        except ValueError:
            raise InputError(f"selection {text!r}: the index must be an integer, got {body!r}") from None
        if k < 0:
            raise InputError(f"selection {text!r}: the index must be ≥ 0")
        return Selection("index", index=k)
    if kind == "weights":
        w = dict.fromkeys(objectives, 0.0)
        given: set[str] = set()
        if not body.strip():
            raise InputError(f"selection {text!r}: give at least one NAME=W, names {', '.join(objectives)}")
        parts = body.split(",")
        if "=" not in body and len(parts) == len(objectives):
            # one weight per objective, in order (the explorer's sliders): the same as naming them all
            parts = [f"{n}={v}" for n, v in zip(objectives, parts, strict=True)]
        elif "=" not in body and all(_is_number(p) for p in parts):
            raise InputError(f"selection {text!r}: {len(parts)} weights for {len(objectives)} objectives; "
                             f"give one per objective ({', '.join(objectives)}) or name them, as risk=1")
        for part in parts:
            name, eq, value = part.partition("=")
            name = name.strip()
            if name not in w:
                raise InputError(f"selection {text!r}: unknown objective {name!r}; "
                                 f"known: {', '.join(objectives)}")
            if not eq:
                raise InputError(f"selection {text!r}: {name!r} needs a weight, as {name}=1")
            if name in given:  # silently keeping the last value hides a typo in a script
                raise InputError(f"selection {text!r}: {name!r} is given twice; give each objective once")
            given.add(name)
            try:
                v = float(value)
            except ValueError:
                raise InputError(f"selection {text!r}: weight of {name!r} is not a number: {value!r}") from None
            if not np.isfinite(v) or v < 0:
                raise InputError(f"selection {text!r}: weight of {name!r} must be finite and ≥ 0, got {v}")
            w[name] = v
        if not any(w.values()):
            raise InputError(f"selection {text!r}: all weights are zero")
        return Selection("weights", weights=tuple(w[n] for n in objectives))
    raise InputError(f"unknown selection {text!r}: use knee, weights:NAME=W,... or index:K")


def normalise_front(F: NDArray[np.floating]) -> NDArray[np.float64]:
    """Min–max normalisation per objective over the set; a constant objective becomes 0."""
    F = np.asarray(F, dtype=float)
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return (F - lo) / span


def knee_point(F: NDArray[np.floating]) -> int:
    """Index of the member nearest (Euclidean) to the ideal point after min–max normalisation."""
    N = normalise_front(F)
    return int(np.argmin(np.linalg.norm(N, axis=1)))


def weighted_choice(F: NDArray[np.floating], weights: Sequence[float]) -> int:
    """Index of the member minimising the weighted sum of min–max normalised objectives."""
    w = np.asarray(weights, dtype=float)
    if w.shape != (np.shape(F)[1],):
        raise InputError(f"{w.size} weights for {np.shape(F)[1]} objectives")
    return int(np.argmin(normalise_front(F) @ w))


class ParetoFront(Protocol):
    """What `select` needs of a planning result (`missionplanner.planner.PlanResult` has both)."""

    F: NDArray[np.float64]
    feasible: NDArray[np.bool_]


def select(front: NDArray[np.floating] | ParetoFront, rule: str | Selection = "knee", *,
           feasible: NDArray[np.bool_] | None = None) -> int:
    """Pick one member of a Pareto set by a selection rule: the public way to choose a path.

    Parameters
    ----------
    front
        A planning result (`missionplanner.plan`'s), or the objective values of a Pareto set
        (members × objectives).
    rule
        ``"knee"`` (default), ``"weights:risk=2,noise=1"``, ``"index:K"``, or a parsed `Selection`
        (see `parse_selection`).
    feasible
        When given (for a result: its ``feasible`` flags by default) and some members are feasible,
        knee and weights choose among those only (the normalisation too); ``index`` always refers to
        the whole set.

    Returns
    -------
    int
        Index into ``F``.

    Examples
    --------
    Three paths trading the first objective against the second:

    >>> import numpy as np
    >>> F = np.array([[0.0, 10.0, 1, 1], [5.0, 5.0, 1, 1], [10.0, 0.0, 1, 1]])
    >>> select(F, "knee"), select(F, "weights:risk=1"), select(F, "index:2")
    (1, 0, 2)

    A result's infeasible members are left out of knee and weights (the first path here):

    >>> from types import SimpleNamespace
    >>> result = SimpleNamespace(F=F, feasible=np.array([False, True, True]))
    >>> select(result, rule="weights:risk=1"), select(result)
    (1, 1)
    >>> result.F[select(result, rule="weights:radio=1")].tolist()
    [10.0, 0.0, 1.0, 1.0]
    """
    sel = parse_selection(rule) if isinstance(rule, str) else rule
    if not isinstance(front, np.ndarray) and hasattr(front, "F"):
        if feasible is None:
            feasible = getattr(front, "feasible", None)
        front = front.F
    F = np.asarray(front, dtype=float)
    if F.ndim != 2 or len(F) == 0:
        raise InputError("cannot select from an empty Pareto set")
    if sel.kind == "index":
        assert sel.index is not None
        if sel.index >= len(F):
            raise InputError(f"selection index:{sel.index} is out of range: the Pareto set has {len(F)} "
                             f"members (0..{len(F) - 1})")
        return sel.index
    pool = np.arange(len(F))
    if feasible is not None and np.any(feasible):
        pool = np.flatnonzero(np.asarray(feasible, dtype=bool))
    if sel.kind == "knee":
        return int(pool[knee_point(F[pool])])
    assert sel.weights is not None
    return int(pool[weighted_choice(F[pool], sel.weights)])


def check_selection_index(rule: Selection, settings: Settings) -> None:
    """Refuse ``index:K`` before planning when K cannot exist: the Pareto set holds at most one path per
    evaluation (the archive) and never more than the population without it.

    Raises
    ------
    InputError
        ``K`` at or above that bound.
    """
    if rule.kind != "index" or rule.index is None:
        return
    bound = max(settings.evaluations, settings.population) if settings.pareto_archive else settings.population
    if rule.index >= bound:
        raise InputError(f"--select index:{rule.index}: the Pareto set of this run has fewer than {bound} paths "
                         f"(at most one per evaluation{'' if settings.pareto_archive else ' in the final population'}"
                         "); index:0 is the first; --json lists them all")
