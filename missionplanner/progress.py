"""Progress bars for long work: one place that decides how a bar looks and where it goes.

Every long step (reading a city, building maps, the evolution, an upload, a flight) shows its
progress through :func:`progress_bar`, so they all write to stderr (stdout stays machine-readable
for ``--json``) and all switch off the same way.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["progress_bar"]


def progress_bar(*, total: int, desc: str, unit: str = "it", enabled: bool = True,
                 leave: bool = False) -> Any:
    """A tqdm bar on stderr.

    Parameters
    ----------
    total : int
        Number of steps the work has.
    desc : str
        Short label in front of the bar ("maps", "evolution", "upload", …).
    unit : str
        What one step is ("eval", "item", "wp", …).
    enabled : bool
        False gives a bar that does nothing (``--quiet``, tests).
    leave : bool
        Keep the finished bar on screen.

    Returns
    -------
    tqdm.tqdm
        Use ``update(n)``, or set ``n`` and call ``refresh()``; ``close()`` when done, or use it as
        a context manager.

    Examples
    --------
    >>> with progress_bar(total=3, desc="demo", enabled=False) as bar:  # --quiet: draws nothing
    ...     _ = bar.update(3)
    >>> bar.disable
    True
    """
    # Imported here: tqdm costs import time, and most library calls never show a bar. A disabled bar
    # draws nothing, so it needs no tqdm.auto, whose notebook check imports asyncio (issue 16: ``plan
    # --quiet`` and ``--json`` runs paid for it).
    bar: Any
    if enabled:
        from tqdm.auto import tqdm as bar
    else:
        from tqdm.std import tqdm as bar

    return bar(total=total, desc=desc, unit=unit, disable=not enabled, leave=leave, file=sys.stderr)
