"""Many start/goal pairs over one city on a Dask cluster (``missionplanner batch``).

`run_batch` is the whole job: the pairs checked against the maps, planned on a local cluster or any
cluster by address (`missionplanner.batch.runner.plan_batch`), one run log per pair, ``summary.csv``
and ``corridors.png`` (`missionplanner.batch.summary`, `missionplanner.plotting.plot_corridors`). The
pairs come from a file or the reproduction's generator (`missionplanner.batch.pairs`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from missionplanner.batch.pairs import Pair, PairsError, check_pairs, generate_pairs, read_pairs
from missionplanner.batch.runner import BatchRun, BatchTask, plan_batch, tasks_for
from missionplanner.batch.summary import write_summary
from missionplanner.plotting import plot_corridors
from missionplanner.settings import DEFAULT, Settings

if TYPE_CHECKING:
    from distributed import Client

    from missionplanner.grids import MapSet

__all__ = ["run_batch", "Pair", "PairsError", "read_pairs", "check_pairs", "generate_pairs", "BatchTask",
           "BatchRun", "plan_batch", "tasks_for", "write_summary"]


def run_batch(pairs: Sequence[Pair], *, maps: MapSet, out: str | Path, settings: Settings = DEFAULT,
              select: str = "knee", standard: bool = False, city: str = "", workers: int | None = None,
              scheduler: str | None = None, client: Client | None = None, resume: bool = True,
              progress: bool = False, **hooks: Any) -> BatchRun:
    """Check every pair, plan them all, and write ``OUT/runs/NAME.mcap``, ``OUT/summary.csv`` and
    ``OUT/corridors.png``.

    Parameters
    ----------
    pairs
        The pairs (`read_pairs`, `generate_pairs`).
    maps
        The city's maps (`missionplanner.maps.load_or_build_maps`), loaded once.
    out
        Output folder.
    settings, select, standard
        Planner settings, selection rule and baseline mode of every pair.
    city
        The city source, recorded in each log.
    workers, scheduler, client, resume, progress, hooks
        As `plan_batch` (``on_start``, ``on_result``).

    Returns
    -------
    BatchRun
        With ``files``: ``summary`` and ``corridors`` paths.

    Raises
    ------
    PairsError
        Pairs outside the box, inside buildings, or with start equal to goal: all listed, nothing planned.

    Examples
    --------
    One pair on a two-building block at 300 evaluations, on an in-process cluster of one worker:

    >>> import pathlib, tempfile
    >>> from distributed import Client
    >>> from missionplanner.samples import block_maps
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> maps = block_maps(tmp)
    >>> pair = Pair("corner", (60.1701, 24.9402, 0), (60.1716, 24.9437, 0))
    >>> with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address="127.0.0.1:0") as client:
    ...     run = run_batch([pair], maps=maps, out=tmp / "out", settings=DEFAULT.replace(evaluations=300),
    ...                     client=client)
    >>> run.rows[0]["status"], sorted(p.name for p in (tmp / "out").iterdir())
    ('ok', ['corridors.png', 'runs', 'summary.csv'])
    >>> print((tmp / "out" / "summary.csv").read_text().splitlines()[0][:40])
    name,status,length_m,n_p,pareto_size,n_f
    """
    ends = check_pairs(maps, pairs)
    tasks = tasks_for(pairs, ends, select=select, standard=standard)
    run = plan_batch(tasks, maps=maps, out=out, settings=settings, city=city, workers=workers, scheduler=scheduler,
                     client=client, resume=resume, progress=progress, **hooks)
    out = Path(out)
    run.files["summary"] = str(write_summary(run.rows, out / "summary.csv"))
    run.files["corridors"] = str(plot_corridors(maps, run.paths, out / "corridors.png"))
    return run
