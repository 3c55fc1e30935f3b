"""``missionplanner batch`` (issue 18) with the real planner on real Dask clusters: a LocalCluster of
worker processes, and a scheduler plus two workers started here with the ``dask`` command on loopback,
one of which is killed by its PID while it plans a pair. Budgets are small (300 evaluations) and the
cities tiny (the two-building block, the synthetic planner city), so the file stays short."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from missionplanner.batch import Pair, PairsError, check_pairs, generate_pairs, read_pairs
from missionplanner.batch.runner import (
    BatchTask,
    plan_batch,
    read_log_record,
    remove_orphans,
    task_key,
    tasks_for,
)
from missionplanner.cli import main
from missionplanner.runlog import read_run_log
from missionplanner.samples import block_maps, block_osm
from missionplanner.settings import DEFAULT
from tests.planner_city import synthetic_maps

VENV_BIN = Path(sys.executable).parent
# four street-level pairs across the block (corners and edges, outside both buildings)
BLOCK_PAIRS = [
    {"name": "sw-ne", "start": [60.1701, 24.9402], "goal": [60.1716, 24.9437]},
    {"name": "nw-se", "start": [60.1718, 24.9402], "goal": [60.1701, 24.9437]},
    {"name": "s-n", "start": [60.1701, 24.9420], "goal": [60.1718, 24.9420]},
    {"name": "w-e", "start": [60.1714, 24.9401], "goal": [60.1714, 24.9438, 5]},
]
FAST = DEFAULT.replace(evaluations=300)


@pytest.fixture(scope="module")
def block(tmp_path_factory):
    """The block's OSM file, map cache and maps, built once for the module."""
    folder = tmp_path_factory.mktemp("block")
    return block_osm(folder), folder, block_maps(folder)


@pytest.fixture(scope="module")
def process_client():
    """A LocalCluster of two single-threaded worker processes on loopback, closed after the module."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        yield client


def block_tasks(maps, specs=BLOCK_PAIRS):
    pairs = [Pair(p["name"], tuple(p["start"]) + (0.0,) * (3 - len(p["start"])),
                  tuple(p["goal"]) + (0.0,) * (3 - len(p["goal"]))) for p in specs]
    return tasks_for(pairs, check_pairs(maps, pairs))


def logs(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "runs").iterdir())


# --- pairs ----------------------------------------------------------------------------------------------

def test_pairs_come_from_a_json_list_a_scenarios_file_or_a_csv(tmp_path, scenarios):
    listed = tmp_path / "pairs.json"
    listed.write_text(json.dumps(BLOCK_PAIRS[:2]))
    assert [p.name for p in read_pairs(listed)] == ["sw-ne", "nw-se"]
    shared = Path(__file__).resolve().parents[2] / "shared" / "maps" / "scenarios.json"
    by_city = read_pairs(shared, city="helsinki")
    assert [p.name for p in by_city] == [q["name"] for q in scenarios["helsinki"]["pairs"]]
    # the sf entry is found from its map file's name, or by key whatever the city
    assert read_pairs(shared, city="maps/sf_downtown.osm") == read_pairs(shared, city="x.osm", pairs_key="sf_downtown")
    table = tmp_path / "pairs.csv"
    table.write_text("name,start_lat,start_lon,goal_lat,goal_lon,goal_alt\nroof,60.1701,24.9402,60.1709,24.941,30\n"
                     "street,60.1701,24.9402,60.1716,24.9437,\n")
    assert read_pairs(table) == [Pair("roof", (60.1701, 24.9402, 0.0), (60.1709, 24.941, 30.0)),
                                 Pair("street", (60.1701, 24.9402, 0.0), (60.1716, 24.9437, 0.0))]


def test_a_bad_pairs_file_is_reported_row_by_row_before_anything_is_loaded(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("name,start_lat,start_lon,goal_lat,goal_lon\n"
                   "ok,60.1701,24.9402,60.1716,24.9437\n"
                   "badlon,60.1701,240.9402,60.1716,24.9437\n"
                   "text,sixty,24.9402,60.1716,24.9437\n"
                   "ok,60.1701,24.9402,60.1716,24.9437\n"
                   "a/b,60.1701,24.9402,60.1716,24.9437\n")
    # the city does not exist: had the pairs not been checked first, that would be the error
    code = main(["batch", str(bad), "--city", str(tmp_path / "nowhere.osm"), "--out", str(tmp_path / "o"),
                 "--json", "--quiet"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 2 and doc["error"] == "PairsError"
    assert doc["message"].startswith(f"4 bad pairs in {bad}")
    for what in ("line 3 (badlon) start: longitude 240.94 is outside [-180, 180]", "line 4 (text) start",
                 "line 5: name 'ok' is used by", "line 6: name 'a/b' must be"):
        assert what in doc["message"]
    assert not (tmp_path / "o").exists()


def test_pairs_outside_the_box_are_all_listed_and_nothing_is_planned(tmp_path, block, capsys):
    osm, cache, _ = block
    pairs = tmp_path / "pairs.json"
    pairs.write_text(json.dumps([BLOCK_PAIRS[0], {"name": "far", "start": [60.1701, 24.9402], "goal": [60.18, 24.95]},
                                 {"name": "inside", "start": [60.1709, 24.9410], "goal": [60.1701, 24.9402]}]))
    code = main(["batch", str(pairs), "--city", str(osm), "--cache-dir", str(cache), "--out", str(tmp_path / "o"),
                 "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "2 of 3 pairs cannot be planned" in err and "far: goal" in err and "inside: start" in err
    assert not (tmp_path / "o").exists()


def test_generated_pairs_are_the_reproductions(block, rp):
    maps = synthetic_maps()
    ours = generate_pairs(maps, n=3, min_distance=150, seed=4)
    ref = rp.generated_scenarios(maps, n=3, min_distance=150, seed=4)
    for p, s in zip(ours, ref, strict=True):
        assert (p.start, p.goal) == (s.start_geodetic, s.goal_geodetic)
        for geo, local in ((p.start, s.start), (p.goal, s.goal)):
            assert np.allclose(maps.frame.to_local(*geo), local, atol=0.05)
    with pytest.raises(PairsError, match="found only 0 of 1 pairs"):
        generate_pairs(block[2], n=1, min_distance=1000)


def test_a_dead_workers_log_folder_is_removed_and_a_live_ones_kept(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    gone = tmp_path / f"missionplanner-batch-{dead.pid}-x1"
    mine = tmp_path / f"missionplanner-batch-{os.getpid()}-x2"
    other = tmp_path / "missionplanner-batch-notapid"
    for d in (gone, mine, other):
        d.mkdir()
        (d / "a.mcap.part").write_bytes(b"half")
    assert remove_orphans(tmp_path) == 1
    assert not gone.exists() and mine.exists() and other.exists()


def test_the_resume_key_changes_with_settings_pair_maps_and_code():
    t = BatchTask(Pair("a", (60.0, 24.0, 0.0), (60.001, 24.0, 0.0)), (0.0, 0.0, 0.0), (100.0, 0.0, 0.0))
    base = task_key(t, settings=FAST, maps_id="m", code="c")
    assert base == task_key(t, settings=FAST, maps_id="m", code="c")
    moved = BatchTask(Pair("a", (60.0, 24.0, 0.0), (60.002, 24.0, 0.0)), t.start, t.goal)
    assert len({base, task_key(t, settings=FAST.replace(evaluations=301), maps_id="m", code="c"),
                task_key(t, settings=FAST, maps_id="n", code="c"), task_key(t, settings=FAST, maps_id="m", code="d"),
                task_key(moved, settings=FAST, maps_id="m", code="c")}) == 5
    with pytest.raises(Exception, match="map settings"):
        BatchTask(t.pair, t.start, t.goal, overrides={"top": 99.0}).settings(FAST)


# --- planning on a LocalCluster of processes -------------------------------------------------------------

@pytest.mark.slow
def test_an_interrupted_batch_resumes_without_planning_anything_twice(tmp_path, block, process_client):
    _, _, maps = block
    tasks = block_tasks(maps, BLOCK_PAIRS[:3])
    out = tmp_path / "out"

    def stop(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        plan_batch(tasks, maps=maps, out=out, settings=FAST, client=process_client, on_result=stop)
    [first] = logs(out)  # the one result written before the interrupt, complete under its name
    before = (out / "runs" / first).stat()
    assert read_run_log(out / "runs" / first).status["status"] == "ok"
    seen = []
    run = plan_batch(tasks, maps=maps, out=out, settings=FAST, client=process_client, on_result=seen.append)
    assert sorted(r["name"] for r in seen) == sorted(t.name for t in tasks if f"{t.name}.mcap" != first)
    assert logs(out) == sorted(f"{t.name}.mcap" for t in tasks)  # one each, no temporary left over
    after = (out / "runs" / first).stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    assert [r["name"] for r in run.rows] == [t.name for t in tasks]
    assert {r["status"] for r in run.rows} == {"ok"} and run.counts()["resumed"] == 1
    # the resumed row is the stored one, and its selected path is back for the picture
    stored = read_log_record(out / "runs" / first)
    row = next(r for r in run.rows if f"{r['name']}.mcap" == first)
    assert stored is not None and stored["row"]["length_m"] == row["length_m"] and row["name"] in run.paths
    # other settings make other runs: nothing is taken from the logs
    again = plan_batch(tasks[:1], maps=maps, out=out, settings=FAST.replace(random_seed=7), client=process_client)
    assert again.counts()["resumed"] == 0 and again.rows[0]["status"] == "ok"


@pytest.mark.slow
def test_a_pair_that_cannot_be_planned_is_a_row_with_its_error(tmp_path, process_client):
    maps = synthetic_maps(wall=True)  # a wall up to above the box top cuts x < 196 from x > 204
    tasks = [BatchTask(Pair("cut-off", (0, 0, 0), (0, 0, 1)), (20.0, 40.0, 0.0), (380.0, 280.0, 0.0)),
             BatchTask(Pair("same-side", (0, 0, 0), (0, 0, 1)), (20.0, 40.0, 0.0), (20.0, 280.0, 0.0))]
    run = plan_batch(tasks, maps=maps, out=tmp_path, settings=FAST, client=process_client)
    cut, ok = run.rows
    assert cut["status"] == "failed" and cut["error"].startswith("PlanningError") and cut["length_m"] is None
    assert ok["status"] == "ok" and ok["length_m"] > 0
    log = read_run_log(tmp_path / "runs" / "cut-off.mcap")  # the failure has its log, as `plan` writes one
    assert log.status["status"] == "failed" and "PlanningError" in log.status["error"]
    # a failure is final: the next run does not plan it again
    assert plan_batch(tasks, maps=maps, out=tmp_path, settings=FAST, client=process_client).counts()["resumed"] == 2


@pytest.mark.slow
def test_the_command_on_a_local_cluster_writes_logs_summary_and_picture(tmp_path, block, capsys):
    osm, cache, _ = block
    pairs = tmp_path / "pairs.json"
    pairs.write_text(json.dumps(BLOCK_PAIRS[:3]))
    out = tmp_path / "out"
    code = main(["batch", str(pairs), "--city", str(osm), "--cache-dir", str(cache), "--workers", "2",
                 "--evaluations", "300", "--select", "weights:energy=1", "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert code == 0 and doc["counts"]["ok"] == 3 and doc["cluster"]["workers"] == 2
    assert doc["cluster"]["address"].startswith("tcp://127.0.0.1:")  # loopback only
    assert "cluster: tcp://127.0.0.1:" in captured.err
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in rows] == [p["name"] for p in BLOCK_PAIRS[:3]]
    for r in rows:
        log = read_run_log(Path(r["log"]))  # the format `plan` writes: settings, Pareto set, selection
        assert log.selection["method"] == "weights" and log.settings["evaluations"] == 300
        assert float(r["energy"]) == pytest.approx(min(log.pareto["F"][k][2] for k in range(len(log.pareto["F"]))
                                                       if log.pareto["feasible"][k]))
        assert int(r["pareto_size"]) == len(log.pareto["F"]) and r["status"] == "ok" and r["worker"]
    assert (out / "corridors.png").stat().st_size > 10_000


# --- an existing cluster, addressed by --scheduler, that loses a worker ---------------------------------------

def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def dask_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes (no nanny: a killed worker stays dead) on
    loopback, the workers' temporary directory ``tmp_path/wtmp``; yields (address, {worker name:
    process}, client); every process is stopped afterwards."""
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([str(VENV_BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)], **quiet)]
    workers = {}
    (tmp_path / "wtmp").mkdir()
    try:
        for name in ("wa", "wb"):
            workers[name] = subprocess.Popen(
                [str(VENV_BIN / "dask"), "worker", "--scheduler-file", str(sched_file), "--host", "127.0.0.1",
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", name],
                env=dict(os.environ, TMPDIR=str(tmp_path / "wtmp")), **quiet)
            procs.append(workers[name])
        deadline = time.monotonic() + 600
        while not sched_file.exists():  # the scheduler writes its address once it listens
            assert time.monotonic() < deadline and procs[0].poll() is None, "the dask scheduler did not start"
            time.sleep(0.05)
        with Client(scheduler_file=str(sched_file), timeout="300s") as client:
            client.wait_for_workers(2, timeout=600)
            yield client.scheduler.address, workers, client
    finally:
        for p in reversed(procs):
            _stop(p)


@pytest.mark.slow
def test_a_worker_killed_mid_pair_loses_and_duplicates_nothing(tmp_path, block, dask_cluster):
    osm, cache, _ = block
    address, workers, client = dask_cluster
    wtmp = tmp_path / "wtmp"
    names = {info["name"]: addr for addr, info in client.scheduler_info()["workers"].items()}
    pairs = tmp_path / "pairs.json"
    pairs.write_text(json.dumps(BLOCK_PAIRS))
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "missionplanner"), "batch", str(pairs), "--city", str(osm), "--cache-dir", str(cache),
           "--scheduler", address, "--evaluations", "300", "--out", str(out), "--json", "--quiet"]
    batch = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1])))
    try:
        victim = None
        deadline = time.monotonic() + 900  # a guard only: on a loaded machine start-up alone takes minutes
        by_pid = {proc.pid: n for n, proc in workers.items()}
        while victim is None:  # poll until a worker the scheduler reports busy has its log folder open
            assert batch.poll() is None, f"the batch ended before a worker was seen busy: {batch.communicate()}"
            assert time.monotonic() < deadline, "no worker was ever seen processing a pair"
            busy = {addr for addr, keys in client.processing().items()
                    if any(str(k).startswith("batch-") for k in keys)}
            writing = {by_pid.get(int(d.name.split("-")[2])) for d in wtmp.glob("missionplanner-batch-*")}
            victim = next((n for n, addr in names.items() if addr in busy and n in writing), None)
            time.sleep(0.02)
        os.kill(workers[victim].pid, signal.SIGKILL)
        stdout, stderr = batch.communicate(timeout=900)
    finally:
        _stop(batch)
    assert batch.returncode == 0, stderr
    doc = json.loads(stdout)
    assert [r["name"] for r in doc["rows"]] == [p["name"] for p in BLOCK_PAIRS]
    assert {r["status"] for r in doc["rows"]} == {"ok"}
    survivor = next(n for n in names if n != victim)
    assert names[survivor] in {r["worker"] for r in doc["rows"]}  # it took over the dead worker's pair
    assert logs(out) == sorted(f"{p['name']}.mcap" for p in BLOCK_PAIRS)  # exactly one complete log each
    for p in BLOCK_PAIRS:
        assert read_run_log(out / "runs" / f"{p['name']}.mcap").status["status"] == "ok"
    # the dead worker's half-written log went with the rerun of its pair or the batch's end
    assert not list(wtmp.glob("missionplanner-batch-*"))
    with contextlib.suppress(ProcessLookupError):
        assert workers[victim].wait(timeout=10) == -signal.SIGKILL
