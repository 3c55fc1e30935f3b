"""``missionplanner plan``: JSON output, picture, export, and every bad input with its exit code.

The map loader is replaced by the synthetic city (fast); one slow test runs the real SF extract.
Every assertion holds for any planning run (structure, flags, bookkeeping), never one run's outcome.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from planner_city import GOAL, START, cli_maps, geo

from missionplanner import cli

MAPS = cli_maps()
WALLED = cli_maps(wall=True)


def run(capsys, *args):
    code = cli.main(["plan", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


BASE = ["--city", "synthetic.osm", "--start", geo(START), "--goal", geo(GOAL), "--quiet",
        "--evaluations", "200", "--population", "20"]


def test_json_is_one_object(synthetic, capsys, tmp_path):
    png = tmp_path / "run.png"
    code, out, err = run(capsys, *BASE, "--json", "--plot", str(png), "--select", "weights:risk=2,noise=1")
    assert code == 0, err
    doc = json.loads(out)      # exactly one object, nothing else on stdout
    assert doc["objectives"] == ["risk", "radio", "energy", "noise"]
    assert doc["evaluations"] == 200 and doc["n_p"] >= 5
    assert 0 <= doc["selected"] < len(doc["pareto"])
    m = doc["pareto"][doc["selected"]]
    assert set(m) >= {"F", "G", "feasible", "energy_wh", "flight_time_s"}
    assert set(doc["timings"]) >= {"seeds", "ancp", "evolution", "evaluation", "total"}
    assert png.stat().st_size > 10_000


def test_set_reaches_the_planner(synthetic, capsys):
    code, out, err = run(capsys, *BASE, "--json", "--set", "niching=false", "--set", "algorithm=rvea")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["algorithm"] == "rvea" and doc["niching"]["enabled"] is False


def test_map_options_reach_the_loader(synthetic, capsys, tmp_path):
    towers = tmp_path / "towers.csv"
    towers.write_text("radio,mcc,net,area,cell,unit,lon,lat,range,samples\n")
    cache = tmp_path / "my-cache"
    w, s, e, n = MAPS.frame.bbox
    bbox = f"{w:.6f},{s:.6f},{e:.6f},{n:.6f}"
    code, out, err = run(capsys, *BASE, "--bbox", bbox, "--towers", str(towers), "--cache-dir", str(cache),
                         "--top", "140", "--resolution", "5,5,10", "--set", "min_flight_height=45", "--json")
    assert code == 0, err
    [(source, kw)] = synthetic
    assert source == "synthetic.osm"
    assert kw["bbox"] == pytest.approx(tuple(float(v) for v in bbox.split(",")))
    assert kw["towers"] == towers and kw["cache_dir"] == cache
    settings = kw["settings"]
    assert settings.top == 140 and settings.resolution == (5.0, 5.0, 10.0)
    assert settings.min_flight_height == 45 and settings.evaluations == 200
    assert kw["progress"] is False  # --quiet
    # the planner got the same settings the maps were asked for
    assert json.loads(out)["settings"]["min_flight_height"] == 45


def test_text_report(synthetic, capsys):
    code, out, _ = run(capsys, *BASE, "--select", "index:0")
    assert code == 0
    assert "Pareto paths" in out and "selected #0 by index:0" in out


def test_export_mission(synthetic, capsys, tmp_path):
    target = tmp_path / "mission.plan"
    code, _, err = run(capsys, *BASE, "--export", str(target))
    assert code == 0, err
    doc = json.loads(target.read_text())
    assert doc["fileType"] == "Plan" and doc["mission"]["items"]


@pytest.mark.parametrize("extra, code, match", [
    (["--algorithm", "moead"], 2, "--algorithm 'moead'"),
    (["--evaluations", "0"], 2, "at least 1 evaluation"),
    (["--select", "weights:safety=1"], 2, "unknown objective 'safety'"),
    (["--select", "best"], 2, "unknown selection"),
    (["--plot", "run.jpg"], 2, "expected a .png"),
    (["--export", "m.kmz"], 2, "--export"),
    (["--set", "algorithm=moead"], 2, "--algorithm 'moead'"),
    (["--set", "populaton=30"], 2, "did you mean population"),
])
def test_bad_options(synthetic, capsys, extra, code, match):
    rc, out, err = run(capsys, *BASE, *extra)
    assert rc == code and match in err and out == ""


def test_start_outside_the_box(synthetic, capsys):
    w, s, e, n = MAPS.frame.bbox
    rc, _, err = run(capsys, "--city", "synthetic.osm", "--start", f"{s - 0.01},{w}", "--goal", geo(GOAL),
                     "--quiet")
    assert rc == 2 and "outside the planning box" in err


def test_start_inside_a_building(synthetic, capsys):
    rc, _, err = run(capsys, "--city", "synthetic.osm", "--start", geo(np.array([200.0, 160, 0])),
                     "--goal", geo(GOAL), "--quiet")
    assert rc == 2 and "below its roof" in err


def test_equal_points(synthetic, capsys):
    rc, _, err = run(capsys, "--city", "synthetic.osm", "--start", geo(START), "--goal", geo(START), "--quiet")
    assert rc == 2 and "same point" in err


def test_cut_off(synthetic, capsys):
    rc, _, err = run(capsys, "--city", "walled.osm", "--start", geo(START, WALLED), "--goal",
                     geo(GOAL, WALLED), "--quiet", "--evaluations", "100")
    assert rc == 4 and "cut off" in err


def test_no_default_pair(synthetic, capsys):
    rc, _, err = run(capsys, "--city", "synthetic.osm", "--quiet")
    assert rc == 2 and "no default start/goal" in err


@pytest.mark.slow
def test_sf_default_pair_json(sf_osm, capsys, tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    log = tmp_path_factory.mktemp("log") / "run.mcap"  # not into the checkout's sim_logs
    rc, out, err = run(capsys, "--city", str(sf_osm), "--json", "--quiet", "--evaluations", "300",
                       "--cache-dir", str(cache), "--run-log", str(log))
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["endpoints"]["name"] == "soma-to-embarcadero"
    assert doc["evaluations"] == 300 and 0 <= doc["selected"] < len(doc["pareto"])
    # whether 300 evaluations find a feasible path is the run's outcome; the flags' meaning is not
    for m in doc["pareto"]:
        assert m["feasible"] == all(g <= 1e-9 for g in m["G"])
    # the archive keeps every feasible path evaluated, the seeds included
    if any(all(g <= 1e-9 for g in seed["G"]) for seed in doc["seeds"]):
        assert any(m["feasible"] for m in doc["pareto"])


def test_json_stays_clean_with_tiny_niches(synthetic, capsys):
    # niches of 2 paths make pymoo warn about its reference directions; stdout must stay pure JSON
    code, out, _ = run(capsys, "--city", "synthetic.osm", "--start", geo(START), "--goal", geo(GOAL),
                       "--quiet", "--evaluations", "40", "--population", "8", "--json")
    assert code == 0
    assert json.loads(out)["evaluations"] == 40


def test_every_plan_writes_a_run_log(synthetic, capsys, tmp_path):
    from missionplanner.mission.files import read_mission_file
    from missionplanner.runlog import read_run_log

    log = tmp_path / "run.mcap"
    code, out, _ = run(capsys, *BASE, "--json", "--run-log", str(log), "--export", str(tmp_path / "m.plan"))
    assert code == 0
    doc = json.loads(out)
    assert doc["run_log"] == str(log)
    run_log = read_run_log(log)
    assert run_log.selection["index"] == doc["selected"]
    assert len(run_log.pareto["F"]) == len(doc["pareto"]) and run_log.generations
    assert run_log.mission.mission == read_mission_file(tmp_path / "m.plan").mission


def test_default_run_log_and_opt_out(synthetic, capsys, tmp_path):
    assert run(capsys, *BASE)[0] == 0
    assert len(list((tmp_path / "sim_logs" / "runs").glob("*.mcap"))) == 1
    assert run(capsys, *BASE, "--no-run-log")[0] == 0
    assert len(list((tmp_path / "sim_logs" / "runs").glob("*.mcap"))) == 1
    code, _, err = run(capsys, *BASE, "--run-log", "run.txt")
    assert code == 2 and "--run-log" in err
