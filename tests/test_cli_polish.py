"""What a new user meets first (issue 15): --version, one --quiet everywhere, help text without markup,
one JSON object on --json whatever happens, errors that say what to do, and SIGTERM cleaned up like
Ctrl-C."""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import tomllib

import numpy as np
import pytest
from conftest import REPO
from planner_city import GOAL, START, cli_maps, geo

import missionplanner
from ground_station import cli as gs_cli
from missionplanner import cli
from missionplanner.errors import InputError
from missionplanner.scenario import check_flight_height
from missionplanner.selection import check_selection_index
from missionplanner.settings import DEFAULT

MAPS = cli_maps()
WALLED = cli_maps(wall=True)


@pytest.fixture
def no_maps(monkeypatch):
    """Loading maps fails the test: the command must stop before that."""
    import missionplanner.maps as maps_mod

    def fail(*a, **kw):
        raise AssertionError("maps were loaded although the input could be refused before")

    monkeypatch.setattr(maps_mod, "load_or_build_maps", fail)


PLAN = ["plan", "--city", "synthetic.osm", "--start", geo(START), "--goal", geo(GOAL), "--quiet",
        "--evaluations", "200", "--population", "20"]


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


# --- help and flags -------------------------------------------------------------------------------

def test_version_on_both_commands(capsys):
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert missionplanner.__version__ == version
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"missionplanner {version}"
    assert gs_cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"ground-station {version}"


@pytest.mark.parametrize("tool", [cli, gs_cli])
def test_every_command_has_quiet_and_the_old_name_warns(tool, capsys):
    for name, sub in subcommands(tool.build_parser()).items():
        options = {o for a in sub._actions for o in a.option_strings}
        assert {"--quiet", "--json", "--no-progress"} <= options, name
        quiet = next(a for a in sub._actions if "--quiet" in a.option_strings)
        old = next(a for a in sub._actions if "--no-progress" in a.option_strings)
        assert old.dest == quiet.dest == "quiet", name
    required = {"upload": ["m.plan"], "download": ["-o", "x.plan"], "set-current": ["1"], "replay": ["r.mcap"], "explore": ["r.mcap"],
                "maps": ["--city", "x.osm"], "plan": ["--city", "x.osm"], "batch": ["pairs.json", "--city", "x.osm"]}
    for name in subcommands(tool.build_parser()):
        parser = tool.build_parser()
        args = parser.parse_args([name, *required.get(name, []), "--no-progress"])
        assert args.quiet is True
        err = capsys.readouterr().err
        assert "--no-progress is deprecated" in err and "use --quiet" in err, name
        args = parser.parse_args([name, *required.get(name, []), "--quiet"])
        assert args.quiet is True and capsys.readouterr().err == ""


def help_texts(tool) -> dict[str, str]:
    parser = tool.build_parser()
    texts = {"": parser.format_help()}
    texts.update({name: sub.format_help() for name, sub in subcommands(parser).items()})
    return texts


@pytest.mark.parametrize("tool", [cli, gs_cli])
def test_help_has_no_raw_markup_and_lists_exit_codes(tool):
    for name, text in help_texts(tool).items():
        assert "`" not in text, f"{name or 'top'} --help shows reStructuredText markup"
        assert "exit codes:" in text and "  2  bad command line" in text, name


def test_missionplanner_exit_codes_mean_what_ground_station_says():
    assert "  4  planning failed" in cli.build_parser().format_help()
    for code, meaning in cli.EXIT_CODES.items():
        assert code in gs_cli.EXIT_CODES, code
        if code in (0, 4, 130, 143):
            assert gs_cli.EXIT_CODES[code].split(" (")[0] == meaning.split(" (")[0].split(";")[0], code


def test_plan_city_help_names_every_source():
    text = subcommands(cli.build_parser())["plan"].format_help()
    assert "place:NAME" in text and "helsinki" in text and ".pbf" in text


def test_builder_choices_are_listed_and_match_the_builder():
    from missionplanner.mission.builder import VEHICLES
    from missionplanner.mission.items import FIRMWARES
    from missionplanner.mission.profiles import PROFILES

    assert cli.VEHICLES == VEHICLES and cli.FIRMWARES == FIRMWARES and cli.PROFILES == tuple(PROFILES)
    for name, p in PROFILES.items():  # the help spells out each preset's speeds
        assert f"{name} {p.cruise_speed:g}/{p.climb_rate:g}/{p.descent_rate:g}" in \
            re.sub(r"\s+", " ", subcommands(cli.build_parser())["plan"].format_help())
    plan = subcommands(cli.build_parser())["plan"]
    run = subcommands(gs_cli.build_parser())["run"]
    for parser in (plan, run):
        for option, choices in (("--vehicle", VEHICLES), ("--firmware", FIRMWARES), ("--profile", tuple(PROFILES))):
            action = next(a for a in parser._actions if option in a.option_strings)
            assert tuple(action.choices) == choices, option
    with pytest.raises(SystemExit):
        plan.parse_args(["--city", "x", "--profile", "fast"])


# --- one JSON object on --json ---------------------------------------------------------------------

@pytest.mark.parametrize("tool, argv", [
    (cli, ["plan", "--city", "x.osm", "--evaluations", "many", "--json"]),
    (cli, ["maps", "--json"]),
    (gs_cli, ["replay", "--json"]),
    (gs_cli, ["run", "--vehicle", "plane", "--json"]),
])
def test_usage_error_with_json_prints_an_error_object(tool, argv, capsys):
    assert tool.main(argv) == 2
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["ok"] is False and doc["exit_code"] == 2 and doc["command"] == argv[0]
    assert "error:" in doc["message"] and "usage:" in err


def test_plan_failure_with_json_prints_an_error_object(no_maps, capsys):
    assert cli.main(["plan", "--city", "x.osm", "--algorithm", "moead", "--json"]) == 2
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc == {"ok": False, "error": "InputError", "message": doc["message"], "exit_code": 2,
                   "command": "plan"}
    assert "moead" in doc["message"] and "moead" in err


def test_plan_success_json_says_ok(synthetic, capsys):
    assert cli.main([*PLAN, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is True and doc["command"] == "plan" and doc["pareto"]


def test_maps_json_is_one_object_and_text_goes_to_stderr(tmp_path, capsys):
    from test_city import write_city

    city = write_city(tmp_path / "three.osm")
    png = tmp_path / "maps.png"
    argv = ["maps", "--city", str(city), "--top", "100", "--cache-dir", str(tmp_path / "c"), "--quiet",
            "--json", "--plot", str(png)]
    assert cli.main(argv) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)  # the whole of stdout
    assert doc["ok"] is True and doc["command"] == "maps"
    assert doc["counts"]["buildings"] == 3 and doc["shape"][2] == 11
    assert set(doc["objectives"]) == {"risk", "radio", "noise"}
    assert doc["cache"].startswith("miss") and doc["plot"] == str(png) and png.is_file()
    assert "city " in err  # the city summary, off stdout
    assert cli.main(argv) == 0
    assert json.loads(capsys.readouterr().out)["cache"].startswith("hit")
    rc = cli.main(["maps", "--city", str(tmp_path / "missing.osm"), "--json", "--quiet"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == doc["exit_code"] != 0 and doc["ok"] is False


# --- exit codes and messages -----------------------------------------------------------------------

def _infeasible(monkeypatch):
    """plan_path as it is, with every Pareto path then marked as breaking the obstacle map."""
    import dataclasses

    import missionplanner.planner as planner

    real = planner.plan_path

    def plan_path(*a, **kw):
        r = real(*a, **kw)
        G = np.zeros_like(r.G)
        G[:, 2] = 3.0
        return dataclasses.replace(r, G=G, feasible=np.zeros(len(r), dtype=bool))

    monkeypatch.setattr(planner, "plan_path", plan_path)


def test_no_feasible_path_exits_4_with_the_reason_and_keeps_the_log(synthetic, monkeypatch, capsys, tmp_path):
    from missionplanner.runlog import read_run_log

    _infeasible(monkeypatch)
    log = tmp_path / "r.mcap"
    png = tmp_path / "r.png"
    assert cli.main([*PLAN, "--json", "--run-log", str(log), "--plot", str(png)]) == 4
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is False and doc["error"] == "PlanningError" and doc["exit_code"] == 4
    assert "no feasible path" in doc["message"] and "drifts into a building" in doc["message"]
    run = read_run_log(log)
    assert run.status["status"] == "failed" and len(run.pareto["F"]) > 0  # the infeasible set is kept
    assert png.is_file() and not list(tmp_path.rglob("*.part"))


def test_run_job_refuses_an_infeasible_set_too(monkeypatch, tmp_path):
    import missionplanner.maps as maps_mod
    from ground_station.job import run_job
    from missionplanner.errors import PlanningError

    monkeypatch.setattr(maps_mod, "load_or_build_maps", lambda source, **kw: MAPS)
    _infeasible(monkeypatch)
    with pytest.raises(PlanningError, match="no feasible path"):
        run_job(city="synthetic.osm", start=geo(START), goal=geo(GOAL), evaluations=200, population=20,
                dry_run=True, runs_dir=tmp_path, flights_dir=tmp_path, cache_dir=tmp_path / "c")


def test_box_below_the_minimum_flight_height(no_maps, capsys):
    assert cli.main(["plan", "--city", "x.osm", "--top", "40", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not higher than the minimum flight height 50 m" in err and "enclosed" not in err
    with pytest.raises(InputError, match="minimum flight height"):
        check_flight_height(DEFAULT.replace(top=50.0))
    check_flight_height(DEFAULT.replace(top=60.0))


def test_index_beyond_any_pareto_set_is_refused_before_planning(no_maps, capsys):
    assert cli.main(["plan", "--city", "x.osm", "--select", "index:999", "--evaluations", "500", "--quiet"]) == 2
    assert "fewer than 500 paths" in capsys.readouterr().err
    from missionplanner.selection import parse_selection

    rule = parse_selection("index:99")
    check_selection_index(rule, DEFAULT.replace(evaluations=100, population=100))  # index 99 may exist
    with pytest.raises(InputError):
        check_selection_index(parse_selection("index:100"), DEFAULT.replace(evaluations=100, population=20))
    with pytest.raises(InputError, match="final population"):
        check_selection_index(rule, DEFAULT.replace(pareto_archive=False, population=50))


def test_duplicate_weights_are_refused(no_maps, capsys):
    assert cli.main(["plan", "--city", "x.osm", "--select", "weights:risk=2,noise=1,risk=3", "--quiet"]) == 2
    assert "'risk' is given twice" in capsys.readouterr().err


def test_swapped_lat_lon_gets_a_hint():
    from missionplanner.scenario import check_point, parse_point

    lat, lon, _ = (float(v) for v in MAPS.frame.to_geodetic(*GOAL))
    with pytest.raises(InputError, match=r"swapped\? .* lies in the box"):
        check_point(MAPS, (lon, lat, 0.0), what="goal")
    with pytest.raises(InputError) as far:  # a point that is simply elsewhere gets no such hint
        check_point(MAPS, (lat + 1.0, lon, 0.0), what="goal")
    assert "swapped" not in str(far.value)
    with pytest.raises(InputError, match=r"swapped\? LAT comes first"):
        parse_point("-122.39412,37.78541", what="start")


def test_goal_in_a_building_taller_than_the_box_gets_advice_that_can_be_followed():
    from missionplanner.scenario import check_point

    lat, lon, _ = (float(v) for v in WALLED.frame.to_geodetic(200.0, 100.0, 0.0))  # in the 160 m wall
    with pytest.raises(InputError) as wall:
        check_point(WALLED, (lat, lon, 0.0), what="goal")
    assert "--top above 160" in str(wall.value) and "give ALT ≥ 160 for a rooftop" not in str(wall.value)
    lat, lon, _ = (float(v) for v in MAPS.frame.to_geodetic(100.0, 60.0, 0.0))  # a 90 m block, box 150 m
    with pytest.raises(InputError, match="give ALT ≥ 90 for a rooftop take-off"):
        check_point(MAPS, (lat, lon, 0.0), what="goal")


def test_tiny_budget_says_so_without_pymoo_noise(synthetic, capsys):
    assert cli.main([*PLAN[:-4], "--evaluations", "1", "--no-run-log"]) == 0
    out, err = capsys.readouterr()
    assert "WARNING: pop_size" not in out + err
    assert "--evaluations 1 is below the population" in out


def test_eta_over_an_hour_warns_once():
    clock = iter([0.0, 10.0, 20.0, 30.0]).__next__
    seen: list[dict] = []
    said: list[str] = []
    eta = cli.EtaWarning(100_000, seen.append, clock=clock, warn=said.append)
    for done in (100, 200, 300, 400):  # 10 s per 100 evaluations: ~2.8 h to go
        eta({"evaluations": done})
    assert len(seen) == 4 and len(said) == 1 and "2.8 h" in said[0]
    quick: list[str] = []
    short = cli.EtaWarning(1000, clock=iter([0.0, 1.0, 2.0]).__next__, warn=quick.append)
    for done in (100, 200, 300):
        short({"evaluations": done})
    assert quick == []


def test_sigterm_during_a_plan_finishes_the_log_like_ctrl_c(synthetic, monkeypatch, capsys, tmp_path):
    import missionplanner.planner as planner
    from missionplanner.runlog import read_run_log

    def killed(*a, **kw):
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):  # the handler runs between bytecodes, within the first iterations
            pass
        raise AssertionError("SIGTERM was not turned into an exception")

    monkeypatch.setattr(planner, "plan_path", killed)
    before = signal.getsignal(signal.SIGTERM)
    log = tmp_path / "r.mcap"
    assert cli.main([*PLAN, "--run-log", str(log)]) == 143
    assert "terminated" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*.part")) and read_run_log(log).status["status"] == "failed"
    assert signal.getsignal(signal.SIGTERM) == before  # the handler is the command's only


def test_mcap_part_files_are_git_ignored():
    assert "*.mcap.part" in (REPO / ".gitignore").read_text().splitlines()


# --- maps summary -------------------------------------------------------------------------------------

def test_maps_summary_counts_the_box_against_the_file_and_warns_about_towers():
    import dataclasses

    maps = dataclasses.replace(MAPS, metadata={
        "city": "synthetic", "counts": {"buildings": 5, "obstacles": 0, "max_height": 326.0},
        "city_report": {"buildings": 5, "obstacles": 8, "height_rules": {}}})
    text = cli.summarize_maps(maps)
    assert "5 buildings" in text and "5 of 5" not in text
    assert "0 of 8 tall obstacles" in text
    assert "WARNING: the tallest obstacle in the box (326 m) is higher than the box top (150 m)" in text
    assert "WARNING" not in cli.summarize_maps(dataclasses.replace(maps, metadata={"counts": {"max_height": 140}}))


def test_city_summary_drops_empty_parentheses():
    class City:
        def summary(self) -> str:
            return "city x: 1 buildings\n  0 streets, 0 railways, 0 areas ()"

    text = cli.city_summary(City())
    assert "()" not in text and "0 areas" in text and "whole file" in text


# --- the benchmark smoke run --------------------------------------------------------------------------

def test_quick_reproduction_never_writes_the_committed_summary():
    sys.path.insert(0, str(REPO / "benchmarks"))
    import reproduce

    assert reproduce.parse_args(["--quick"]).out == REPO / "benchmarks" / "results" / "quick"
    assert reproduce.parse_args([]).out == REPO / "benchmarks" / "results"
    assert reproduce.parse_args(["--quick", "--out", "x"]).out.name == "x"


# --- pictures -----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_run():
    from missionplanner.planner import plan_path

    return plan_path(MAPS, start=START, goal=GOAL, settings=DEFAULT.replace(evaluations=200, population=20))


def test_plan_picture(small_run, monkeypatch, tmp_path):
    import dataclasses

    from missionplanner import plotting
    from missionplanner.maps import pack_mask
    from missionplanner.objectives.registry import OBJECTIVE_TERMS
    from missionplanner.plotting import STREET_RGB, WATER_RGB

    figures = []
    monkeypatch.setattr(plotting, "save_figure", lambda fig, path, **kw: figures.append(fig) or path)
    street = np.zeros(MAPS.buildings.shape, dtype=bool)
    street[:, 5:8] = True
    water = np.zeros_like(street)
    water[80:90, 70:75] = True
    maps = dataclasses.replace(MAPS, metadata={"underlay": {"streets": pack_mask(street),
                                                            "water": pack_mask(water)}})
    plotting.plot_plan(small_run, maps, tmp_path / "p.png", selected=0, title="synthetic: a pair")
    fig = figures[0]
    ax_pc, ax_prof, _text, ax_top = fig.axes[:4]
    assert fig._suptitle.get_text() == "synthetic: a pair"
    ticks = [t.get_text() for t in ax_pc.get_xticklabels()]
    for term, tick in zip(OBJECTIVE_TERMS, ticks, strict=True):  # every objective with its unit
        assert tick.startswith(f"{term.name} ({term.unit})")
    # seeds and the selection are drawn over the Pareto lines
    lines = [ln for ln in ax_pc.get_lines() if len(ln.get_xdata())]
    pareto = [ln.get_zorder() for ln in lines if ln.get_label().startswith("_")]
    on_top = [ln.get_zorder() for ln in lines if not ln.get_label().startswith("_")]
    assert pareto and len(on_top) >= 2 and min(on_top) > max(pareto)
    # altitude profiles: each path from 0 to 1 of its own length, so the landings coincide (no barcode)
    profiles = [ln.get_xdata() for ln in ax_prof.get_lines() if len(ln.get_xdata()) > 2]
    assert len(profiles) == len(small_run)
    assert all(float(x[0]) == 0.0 and abs(float(x[-1]) - 1.0) < 1e-12 for x in profiles)
    # top view: streets and water drawn under the paths, latitude and longitude on the other axes
    image = ax_top.images[0].get_array()
    assert np.allclose(image[6, 3], STREET_RGB) and np.allclose(image[72, 85], WATER_RGB)
    labels = [a.get_xlabel() for a in ax_top.child_axes] + [a.get_ylabel() for a in ax_top.child_axes]
    assert "longitude (°)" in labels and "latitude (°)" in labels


def test_plan_picture_is_written(small_run, tmp_path):
    from missionplanner.plotting import plot_plan

    png = plot_plan(small_run, MAPS, tmp_path / "p.png", selected=None)
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 20_000


def test_geodetic_axes_read_the_frame():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from missionplanner.plotting import add_geodetic_axes

    fig, ax = plt.subplots()
    ax.set_xlim(0, MAPS.frame.size[0])
    ax.set_ylim(0, MAPS.frame.size[1])
    add_geodetic_axes(ax, MAPS.frame)
    fig.canvas.draw()  # secondary axes take their limits when drawn
    lon_axis = next(a for a in ax.child_axes if a.get_xlabel() == "longitude (°)")
    lat_axis = next(a for a in ax.child_axes if a.get_ylabel() == "latitude (°)")
    lx, ly, _ = MAPS.frame.size
    _, w, _ = MAPS.frame.to_geodetic(0.0, ly / 2)
    _, e, _ = MAPS.frame.to_geodetic(lx, ly / 2)
    s, _, _ = MAPS.frame.to_geodetic(lx / 2, 0.0)
    n, _, _ = MAPS.frame.to_geodetic(lx / 2, ly)
    assert np.allclose(lon_axis.get_xlim(), (w, e), atol=1e-9, rtol=0)
    assert np.allclose(lat_axis.get_ylim(), (s, n), atol=1e-9, rtol=0)
    assert e - w > 0.005 and n - s > 0.002  # 400 × 320 m at 60° N
    plt.close(fig)


def test_mask_packing_round_trip_and_bad_input():
    from missionplanner.maps import pack_mask, unpack_mask
    from missionplanner.plotting import underlay

    rng = np.random.default_rng(3)
    mask = rng.random((37, 23)) < 0.3
    doc = json.loads(json.dumps(pack_mask(mask)))  # it travels as JSON
    assert np.array_equal(unpack_mask(doc), mask)
    assert unpack_mask({"shape": [2, 2], "bits": "not base64!"}) is None
    assert unpack_mask(None) is None and underlay({}) == {}
    assert set(underlay({"underlay": {"water": doc, "streets": {"shape": [1]}}})) == {"water"}
    with pytest.raises(ValueError):
        pack_mask(np.zeros(4, dtype=bool))


def test_colour_scale_follows_the_data():
    from matplotlib.colors import BoundaryNorm

    from missionplanner.plotting import colour_norm

    x, y = np.meshgrid(np.linspace(0, 1000, 200), np.linspace(0, 1600, 300), indexing="ij")
    r = np.hypot(x - 640, y - 100)
    radio = 98.4 - 100.0 / (0.01 * r + 1.0) ** 2  # one tower: nearly the whole box near the top value
    norm, deciles = colour_norm(radio)
    assert deciles and isinstance(norm, BoundaryNorm) and len(norm.boundaries) == 11
    # a linear scale would give 80 % of the box less than a third of the colours; deciles give each a tenth
    share = np.histogram(norm(radio.ravel()), bins=10, range=(0, 255))[0] / radio.size
    assert share.max() < 0.2
    norm, deciles = colour_norm(x)  # evenly spread values stay linear
    assert not deciles and (norm.vmin, norm.vmax) == (0.0, 1000.0)
    assert not colour_norm(np.full((3, 3), 2.0))[1]


def test_simulated_vehicle_says_where_each_flight_log_goes(tmp_path, capsys):
    import threading

    from test_ground_station_cli import free_udp_port, the_plan

    from missionplanner.mission.files import write_plan_file

    port = free_udp_port()
    log = tmp_path / "flight.mcap"
    result = {}

    def serve():  # in a thread: the SIGTERM handler is the main thread's only, and must not fail here
        result["code"] = gs_cli.main(["vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--time-scale", "500",
                                      "--log", str(log), "--exit-after-flight", "--duration", "20", "--quiet"])

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    plan = write_plan_file(the_plan(), tmp_path / "m.plan")
    assert gs_cli.main(["upload", str(plan), "--connect", f"udpout:127.0.0.1:{port}", "--start", "--quiet",
                        "--heartbeat-timeout", "3", "--retries", "10"]) == 0
    t.join(25)
    assert result.get("code") == 0 and log.exists()
    err = capsys.readouterr().err
    assert f"flight logs go to {log}" in err and f"flight 1 ended: track written to {log}" in err


@pytest.mark.parametrize("tool, argv", [(cli, ["maps", "--city", "x.osm", "--json"]),
                                        (gs_cli, ["replay", "r.mcap", "--json"])])
def test_a_closed_stdout_is_exit_141_without_a_traceback(tool, argv, monkeypatch, capsys):
    import missionplanner.cli as mp_cli
    from ground_station.cli import replay

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")  # what print() raises once `| head` has exited

    monkeypatch.setattr(mp_cli, "run_maps", closed)
    monkeypatch.setattr(replay, "cmd_replay", closed)
    assert tool.main(argv) == 141
    assert "Traceback" not in capsys.readouterr().err
    assert 141 in cli.EXIT_CODES and 141 in gs_cli.EXIT_CODES


@pytest.mark.parametrize("exc, code, said", [(KeyboardInterrupt(), 130, "interrupted"),
                                             (cli.Terminated(), 143, "terminated")])
def test_ground_station_reports_an_interrupt_like_missionplanner(monkeypatch, capsys, tmp_path, exc, code, said):
    def stopped(args):
        raise exc

    monkeypatch.setattr(gs_cli.mission, "cmd_download", stopped)
    assert gs_cli.main(["download", "-o", str(tmp_path / "x.plan"), "--json"]) == code
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["exit_code"] == code and doc["command"] == "download" and doc["ok"] is False
    assert f"ground-station download: {said}" in err
    assert not (tmp_path / "x.plan").exists()
