"""Progress bars for long work: one place that decides how a bar looks and where it goes.

Every long step (reading a city, building maps, the evolution, an upload, a flight) shows its
progress through :func:`progress_bar`, so they all write to stderr (stdout stays machine-readable
for ``--json``) and all switch off the same way.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = ["EtaWarning", "progress_bar", "warn_on_stderr"]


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


def warn_on_stderr(text: str) -> None:
    """One ``warning: …`` line on stderr, where the bars are (the commands' way to warn)."""
    print(f"warning: {text}", file=sys.stderr)


class EtaWarning:
    """Wraps the planner's per-generation callback: warns once when the evolution's rate says the whole
    budget takes more than ``limit`` seconds (the progress bar alone shows the ETA without comment).

    Parameters
    ----------
    budget : int
        The run's evaluation budget.
    inner : callable, optional
        The callback to wrap; called first with every generation's history entry.
    limit : float
        Seconds of remaining work above which it warns.
    clock : callable
        Seconds now (`time.perf_counter`).
    warn : callable, optional
        Called with the one warning text; default `warn_on_stderr`. `ground_station.job.run_job` passes
        its own (`warnings.warn` unless told otherwise).

    Examples
    --------
    10 s per 100 evaluations with 99 700 to go: one warning, not one per generation.

    >>> said = []
    >>> eta = EtaWarning(100_000, clock=iter([0.0, 10.0, 20.0]).__next__, warn=said.append)
    >>> for done in (200, 300, 400):
    ...     eta({"evaluations": done})
    >>> len(said), said[0][:68]
    (1, 'at the current rate the remaining 99700 evaluations take about 2.8 h')
    """

    def __init__(self, budget: int, inner: Callable[[dict[str, Any]], None] | None = None, *,
                 limit: float = 3600.0, clock: Callable[[], float] = time.perf_counter,
                 warn: Callable[[str], None] | None = None) -> None:
        self.budget, self.inner, self.limit, self.clock = budget, inner, limit, clock
        self.warn = warn or warn_on_stderr
        self.first: tuple[float, int] | None = None
        self.warned = False

    def __call__(self, entry: dict[str, Any]) -> None:
        if self.inner is not None:
            self.inner(entry)
        done, now = int(entry.get("evaluations", 0)), self.clock()
        if self.first is None:  # the first generation also paid for the seeds and ANCP: rate from here on
            self.first = (now, done)
            return
        t0, e0 = self.first
        if self.warned or done <= e0 or now <= t0:
            return
        eta = (now - t0) / (done - e0) * (self.budget - done)
        if eta > self.limit:
            self.warned = True
            self.warn(f"at the current rate the remaining {self.budget - done} evaluations take about "
                      f"{eta / 3600:.1f} h; Ctrl-C stops the run (its log is kept), a smaller --evaluations is "
                      "faster")
