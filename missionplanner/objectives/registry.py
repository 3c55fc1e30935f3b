"""The one table of objectives and constraints.

Each row names a term, the function that evaluates it for a `missionplanner.objectives.batch.PathBatch`
(a population of sampled paths) and returns one value per path, its unit and its source. A grid
objective also names the 3-D map of `MapSet.objectives` it integrates; the evaluator samples all
those maps in one pass. Adding an objective or a constraint is one new module plus one row here
(and its name in `missionplanner.objectives.OBJECTIVES` / `CONSTRAINTS`, which fix the column
order everywhere).

Constraint functions return the *amount of violation* (≥ 0, 0 when satisfied), which is pymoo's
G ≤ 0-feasible convention and, summed, the penalty term of eq. 8.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from . import CONSTRAINTS, OBJECTIVES, collision, energy, min_height
from .line_integral import grid_objective

if TYPE_CHECKING:
    from .batch import PathBatch


@dataclass(frozen=True)
class Term:
    """One objective or constraint.

    Parameters
    ----------
    name
        Column name (``"risk"``, ``"min_height"``, ...).
    evaluate
        ``PathBatch → (P,)`` values; for constraints the violation, 0 when satisfied.
    unit
        Unit of the values.
    source
        Where the definition comes from (paper equation or "ours").
    grid_map
        For grid objectives: the name of the map in ``MapSet.objectives`` it integrates.
    """

    name: str
    evaluate: Callable[[PathBatch], NDArray[np.float64]]
    unit: str
    source: str
    grid_map: str | None = None


OBJECTIVE_TERMS: tuple[Term, ...] = (
    Term("risk", grid_objective("risk"), "cells·m", "paper III-C1, eq. 3", grid_map="risk"),
    Term("radio", grid_objective("radio"), "m (shifted D)", "paper III-C4, eqs. 3, 7", grid_map="radio"),
    Term("energy", energy.energy, "J", "paper III-C2, eq. 5"),
    Term("noise", grid_objective("noise"), "cells·m", "paper III-C3, eqs. 3, 6", grid_map="noise"),
)

CONSTRAINT_TERMS: tuple[Term, ...] = (
    Term("min_height", min_height.min_height, "m", "paper III-D1, eq. 9"),
    Term("height_map", collision.height_map, "m", "paper III-D2, eq. 10"),
    Term("obstacle_map", collision.obstacle_map, "cells", "paper III-D2, eqs. 11-12"),
)


def grid_maps() -> tuple[str, ...]:
    """Names of the 3-D maps the grid objectives read, in table order."""
    return tuple(t.grid_map for t in OBJECTIVE_TERMS if t.grid_map is not None)


def table() -> str:
    """The registry as a Markdown table (for the README).

    Examples
    --------
    >>> grid_maps()
    ('risk', 'radio', 'noise')
    >>> for row in table().splitlines()[:4]:
    ...     print(row)
    | kind | name | unit | source |
    |---|---|---|---|
    | objective | `risk` | cells·m | paper III-C1, eq. 3 |
    | objective | `radio` | m (shifted D) | paper III-C4, eqs. 3, 7 |
    """
    rows = ["| kind | name | unit | source |", "|---|---|---|---|"]
    rows += [f"| objective | `{t.name}` | {t.unit} | {t.source} |" for t in OBJECTIVE_TERMS]
    rows += [f"| constraint | `{t.name}` | {t.unit} | {t.source} |" for t in CONSTRAINT_TERMS]
    return "\n".join(rows)


if tuple(t.name for t in OBJECTIVE_TERMS) != OBJECTIVES or tuple(t.name for t in CONSTRAINT_TERMS) != CONSTRAINTS:
    raise ImportError("objectives registry is out of step with OBJECTIVES/CONSTRAINTS in objectives/__init__")
