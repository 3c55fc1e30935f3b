"""The paper-reproduction benchmark's bookkeeping (benchmarks/reproduce.py) on synthetic data: front
normalisation, normalised HV, GD/IGD against the best front, the statistics, scenario generation and
scenario files. No planner runs: fast."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]



def _front(rng: np.random.Generator, n: int, shift: float, scale: float = 1.0) -> np.ndarray:
    """Points on a 4-D simplex-like front, shifted away from the ideal by ``shift``."""
    w = rng.random((n, 4))
    w /= w.sum(axis=1, keepdims=True)
    return scale * (w + shift)


def _six_fronts() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    return {"best": _front(rng, 30, 0.0, 100.0), "b": _front(rng, 30, 0.1, 100.0),
            "c": _front(rng, 20, 0.3, 100.0), "d": _front(rng, 10, 0.6, 100.0),
            "worst": _front(rng, 5, 1.0, 100.0), "empty": np.empty((0, 4))}


def test_normalisation_spans_the_union_of_the_six_fronts(rp):
    fronts = _six_fronts()
    m = rp.scenario_metrics(fronts)
    union = np.vstack([f for f in fronts.values() if len(f)])
    np.testing.assert_allclose(m["ideal"], union.min(axis=0))
    np.testing.assert_allclose(m["nadir"], union.max(axis=0))
    # the normalisation is shared: scaling all objectives by one factor changes nothing
    m2 = rp.scenario_metrics({k: 7.0 * v for k, v in fronts.items()})
    for k in fronts:
        assert m2["runs"][k]["hv"] == pytest.approx(m["runs"][k]["hv"])
        if len(fronts[k]):
            assert m2["runs"][k]["gd"] == pytest.approx(m["runs"][k]["gd"])


def test_normalised_hv_best_one_worst_zero_in_unit_interval(rp):
    m = rp.scenario_metrics(_six_fronts())
    hv = {k: v["hv_norm"] for k, v in m["runs"].items()}
    assert m["best"] == "best"
    assert hv["best"] == 1.0
    assert hv["empty"] == 0.0  # an all-infeasible run: HV 0, the worst
    assert all(0.0 <= v <= 1.0 for v in hv.values())
    # nested fronts: the order of the shifts is the order of the HVs
    assert hv["best"] > hv["b"] > hv["c"] > hv["d"] > hv["worst"] >= hv["empty"]
    raw = {k: v["hv"] for k, v in m["runs"].items()}
    assert raw["empty"] == 0.0 and raw["best"] <= 1.1 ** 4


def test_without_an_empty_front_the_worst_front_scores_zero(rp):
    fronts = {k: v for k, v in _six_fronts().items() if k != "empty"}
    m = rp.scenario_metrics(fronts)
    assert m["runs"]["worst"]["hv_norm"] == 0.0
    assert m["runs"]["best"]["hv_norm"] == 1.0


def test_gd_igd_against_the_best_front(rp):
    ideal_pt = np.array([[0.0, 0.0, 0.0, 0.0]])
    far = np.array([[1.0, 1.0, 1.0, 1.0]])
    corner = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    m = rp.scenario_metrics({"best": ideal_pt, "far": far, "corner": corner, "none": np.empty((0, 4))})
    runs = m["runs"]
    assert m["best"] == "best"
    assert runs["best"]["gd"] == 0.0 and runs["best"]["igd"] == 0.0
    # normalised by ideal 0 / nadir 1: distances are plain Euclidean ones to the single point 0
    assert runs["far"]["gd"] == pytest.approx(2.0)
    assert runs["far"]["igd"] == pytest.approx(2.0)
    assert runs["corner"]["gd"] == pytest.approx(1.0)  # mean of the two distances 1
    assert runs["corner"]["igd"] == pytest.approx(1.0)  # the reference point's nearest member
    assert math.isnan(runs["none"]["gd"]) and math.isnan(runs["none"]["igd"])
    assert runs["none"]["hv"] == 0.0


def test_no_feasible_front_at_all_is_flagged(rp):
    m = rp.scenario_metrics({"a": np.empty((0, 4)), "b": np.empty((0, 4))})
    assert m["best"] is None
    assert all(math.isnan(r["hv_norm"]) for r in m["runs"].values())


def test_feasible_front_keeps_only_feasible_non_dominated(rp):
    F = np.array([[1.0, 1, 1, 1], [0.5, 0.5, 0.5, 0.5], [2, 0, 0, 0], [3, 3, 3, 3]])
    feas = np.array([True, False, True, True])
    out = rp.feasible_front(F, feas)
    assert sorted(map(tuple, out.tolist())) == [(1.0, 1, 1, 1), (2, 0, 0, 0)]
    assert rp.feasible_front(F, np.zeros(4, bool)).shape == (0, 4)


def test_mann_whitney_counts_missing_as_worst(rp):
    good = [1.0, 0.9, 0.95, 0.99, 0.97]
    bad = [math.nan, 0.1, math.nan, 0.2, 0.0]
    t = rp.mann_whitney(good, bad, higher_is_better=True)
    assert t["p"] < 0.05 and t["U"] == 25.0
    gd = rp.mann_whitney([0.01, 0.02, 0.0, 0.03, 0.01], [math.nan] * 5, higher_is_better=False)
    assert gd["p"] < 0.05 and gd["U"] == 0.0
    same = rp.mann_whitney([0.5, 0.5], [0.5, 0.5], higher_is_better=True)
    assert same["p"] == 1.0


def test_hv_trace_and_normalised_traces(rp):
    hist = [{"evaluations": 100, "F": np.array([[1.0, 1, 1, 1]]), "feasible": np.array([False])},
            {"evaluations": 200, "F": np.array([[1.0, 1, 1, 1]]), "feasible": np.array([True])},
            {"evaluations": 300, "F": np.array([[0.0, 0, 0, 0]]), "feasible": np.array([True])}]
    ev, hv = rp.hv_trace(hist, ideal=[0, 0, 0, 0], nadir=[1, 1, 1, 1])
    np.testing.assert_allclose(ev, [100, 200, 300])
    np.testing.assert_allclose(hv, [0.0, 0.1 ** 4, 1.1 ** 4])
    norm = rp.normalised_traces({"a": (ev, hv)})
    np.testing.assert_allclose(norm["a"][1], [0.0, 0.1 ** 4 / 1.1 ** 4, 1.0])
    grid = np.array([50.0, 100, 250, 300, 400])
    np.testing.assert_allclose(rp.step_on_grid(ev, hv, grid), [0.0, 0.0, 0.1 ** 4, 1.1 ** 4, 1.1 ** 4])
    assert rp.first_feasible(hist) == 200.0
    assert math.isnan(rp.first_feasible(hist[:1]))


def test_evaluations_saved_sign(rp):
    grid = np.array([100.0, 200, 300, 400, 500])
    on = np.array([0.2, 0.8, 1.0, 1.0, 1.0])
    off = np.array([0.1, 0.3, 0.5, 0.7, 0.8])
    assert rp.evaluations_saved(on, off, grid) == 300.0  # on reaches 0.8 at 200
    assert rp.evaluations_saved(off, on, grid) == -300.0


def test_ancp_counts_skip_invalid(rp):
    assert rp.ancp_counts(30, n_min=5) == {-10: 20, -5: 25, 5: 35, 10: 40}
    assert rp.ancp_counts(12, n_min=5) == {-5: 7, 5: 17, 10: 22}


def test_knee_deviations(rp):
    F = np.array([[1.0, 10, 10, 10], [10, 1, 10, 10], [10, 10, 1, 10], [10, 10, 10, 1], [2, 2, 2, 2]])
    dev = rp.knee_deviations(F)
    np.testing.assert_allclose(dev["knee"], [100.0] * 4)
    np.testing.assert_allclose(dev["risk"], [0, 900, 900, 900])
    for j, name in enumerate(("risk", "radio", "energy", "noise")):
        assert dev[name][j] == 0.0


# --- scenarios ------------------------------------------------------------------------------------

def _city() -> np.ndarray:
    """A 101 × 101 node mask at 10 m: a grid of 60 m blocks with 40 m streets."""
    i = np.arange(101)
    block = (i % 10) < 6
    return block[:, None] & block[None, :]


def _city_maps(mask: np.ndarray | None = None):
    """What the scenario generator reads of a map set: the footprint mask of `_city` at 10 m cells
    and a local frame over its 1000 × 1000 m."""
    from types import SimpleNamespace

    from missionplanner.geo import LocalFrame

    b = _city() if mask is None else mask
    frame = LocalFrame.from_bbox(west=24.90, south=60.16, east=24.918, north=60.169)
    return SimpleNamespace(buildings=b, frame=frame, spec=SimpleNamespace(resolution=(10.0, 10.0, 10.0)))


def test_generated_scenarios_respect_buildings_distance_and_box(rp):
    from scipy.ndimage import distance_transform_edt

    maps = _city_maps()
    b = maps.buildings
    sc = rp.generated_scenarios(maps, n=25, min_distance=400.0, seed=5)
    assert len(sc) == 25 and [s.name for s in sc[:2]] == ["s00", "s01"] and sc[3].seed == 5003
    dist = distance_transform_edt(~b, sampling=(10.0, 10.0)) - 5.0  # node-centred mask: edge half a cell out
    for s in sc:
        assert s.start[2] == 0.0 and s.goal[2] == 0.0 and s.distance >= 400.0
        for p, c, geo in ((s.start, s.clearance[0], s.start_geodetic), (s.goal, s.clearance[1], s.goal_geodetic)):
            i, j = int(p[0] // 10), int(p[1] // 10)
            assert (p[0], p[1]) == (10.0 * i, 10.0 * j)  # exactly a grid node
            assert not b[i, j]
            assert dist[i, j] >= 12.0 and c >= 12.0
            assert 100.0 <= p[0] <= 900.0 and 100.0 <= p[1] <= 900.0  # inner 80 % of 1000 m
            assert np.allclose(maps.frame.to_local(*geo)[:2], p[:2], atol=0.05)
    again = rp.generated_scenarios(maps, n=25, min_distance=400.0, seed=5)
    assert [(s.start, s.goal) for s in again] == [(s.start, s.goal) for s in sc]
    other = rp.generated_scenarios(maps, n=25, min_distance=400.0, seed=6)
    assert [(s.start, s.goal) for s in other] != [(s.start, s.goal) for s in sc]


def test_generated_scenarios_impossible_requests_fail_clearly(rp):
    with pytest.raises(rp.ScenarioError, match="apart"):
        rp.generated_scenarios(_city_maps(), n=2, min_distance=5000.0, seed=1)
    with pytest.raises(rp.ScenarioError, match="clearance|from buildings"):
        rp.generated_scenarios(_city_maps(np.ones((50, 50), bool)), n=1, min_distance=10.0, seed=1)
    with pytest.raises(rp.ScenarioError, match="at least 1"):
        rp.generated_scenarios(_city_maps(), n=0, min_distance=10.0, seed=1)


def test_generated_scenarios_on_a_map_set_are_outside_buildings(rp):
    sys.path.insert(0, str(REPO / "tests"))
    from planner_city import synthetic_maps

    maps = synthetic_maps()
    sc = rp.generated_scenarios(maps, n=3, min_distance=150.0, seed=2)
    from missionplanner.scenario import check_point

    for s in sc:
        assert s.distance >= 150.0
        for p, q in ((s.start_geodetic, s.start), (s.goal_geodetic, s.goal)):
            np.testing.assert_allclose(check_point(maps, p, what="x"), q, atol=0.05)


def test_line_max_height_sees_the_tower_block(rp):
    sys.path.insert(0, str(REPO / "tests"))
    from planner_city import GOAL, START, synthetic_maps

    maps = synthetic_maps()
    s = rp.Scenario(name="x", start=tuple(START), goal=tuple(GOAL), start_geodetic=(0, 0, 0),
                    goal_geodetic=(0, 0, 0), clearance=(0, 0), seed=0)
    assert rp.line_max_height(maps, s) == pytest.approx(140.0)  # the tower block between them
    low = rp.Scenario(name="y", start=(20.0, 10.0, 0.0), goal=(380.0, 10.0, 0.0), start_geodetic=(0, 0, 0),
                      goal_geodetic=(0, 0, 0), clearance=(0, 0), seed=0)
    assert rp.line_max_height(maps, low) == 0.0


def test_scenario_file_reads_the_shared_format(rp, tmp_path):
    data = {"sf_downtown": {"pairs": [{"name": "a", "start": [37.79, -122.40], "goal": [37.80, -122.39, 5]}]},
            "helsinki": {"pairs": [{"start": [60.17, 24.94], "goal": [60.172, 24.95]}]}}
    f = tmp_path / "s.json"
    f.write_text(json.dumps(data))
    sf = rp.read_scenario_file(f, map_key="sf_downtown")
    assert sf == [{"name": "a", "start": (37.79, -122.40, 0.0), "goal": (37.80, -122.39, 5.0)}]
    assert rp.read_scenario_file(f, map_key="helsinki")[0]["name"] == "pair0"
    f2 = tmp_path / "flat.json"
    f2.write_text(json.dumps({"pairs": data["helsinki"]["pairs"]}))
    assert len(rp.read_scenario_file(f2, map_key="anything")) == 1


@pytest.mark.parametrize("content, match", [
    (None, "does not exist"),
    ("{not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
    ('{"paris": {"pairs": []}}', "no pairs for map 'sf_downtown'.*paris"),
    ('{"pairs": []}', "non-empty list"),
    ('{"pairs": [{"start": [1, 2]}]}', "'start' and 'goal'"),
    ('{"pairs": [{"start": [1], "goal": [1, 2]}]}', "start must be"),
    ('{"pairs": [{"start": [91, 2], "goal": [1, 2]}]}', "not a latitude"),
    ('{"pairs": [{"start": [1, 2], "goal": [1, 2, -3]}]}', "altitude"),
])
def test_bad_scenario_files(rp, tmp_path, content, match):
    f = tmp_path / "bad.json"
    if content is not None:
        f.write_text(content)
    with pytest.raises(rp.ScenarioError, match=match):
        rp.read_scenario_file(f, map_key="sf_downtown")


def test_scenario_file_point_inside_a_building_is_refused(rp):
    sys.path.insert(0, str(REPO / "tests"))
    from planner_city import synthetic_maps

    maps = synthetic_maps()
    lat, lon, _ = maps.frame.to_geodetic(200.0, 160.0, 0.0)  # the tower block in the middle
    glat, glon, _ = maps.frame.to_geodetic(380.0, 280.0, 0.0)
    pairs = [{"name": "in", "start": (float(lat), float(lon), 0.0), "goal": (float(glat), float(glon), 0.0)}]
    with pytest.raises(rp.ScenarioError, match="inside a building"):
        rp.file_scenarios(maps, pairs, seed=1, where="file x")


def test_cli_bad_input_exit_codes(rp, tmp_path, capsys):
    assert rp.main(["--map", "nowhere-city", "--out", str(tmp_path)]) == 2
    assert "use sf, helsinki" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert rp.main(["--scenario-file", str(bad), "--out", str(tmp_path)]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        rp.main(["--workers", "0"])
    assert e.value.code != 0
    assert not (tmp_path / "REPORT.md").exists()


@pytest.fixture
def thread_client():
    """An in-process Dask cluster of one worker thread (the runs are tiny)."""
    from distributed import Client

    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address="127.0.0.1:0") as client:
        yield client


def test_failed_run_is_reported_not_raised(rp, tmp_path, thread_client):
    sys.path.insert(0, str(REPO / "tests"))
    from planner_city import synthetic_maps

    s = rp.Scenario(name="out", start=(-500.0, 0.0, 0.0), goal=(100.0, 100.0, 0.0), start_geodetic=(0, 0, 0),
                    goal_geodetic=(0, 0, 0), clearance=(0, 0), seed=0)
    runner = rp.Runner(source="synthetic", cache_dir=tmp_path, store=tmp_path / "store", evaluations=200,
                       workers=1, maps=synthetic_maps(), client=thread_client, only=("H-NSGA-III",),
                       log=lambda m: None)
    [res] = runner.run([s])
    assert res["error"].startswith("InputError") and "outside the box" in res["error"]


@pytest.mark.slow
def test_runs_go_through_the_batch_and_come_back_from_their_logs(rp, tmp_path, thread_client):
    """A run planned by the batch runner, then read back from its stored log (what --report-only
    does): the same fronts, histories and seeds, nothing planned the second time."""
    sys.path.insert(0, str(REPO / "tests"))
    from planner_city import GOAL, START, synthetic_maps

    maps = synthetic_maps()
    geo = [tuple(float(v) for v in maps.frame.to_geodetic(*p)) for p in (START, GOAL)]
    s = rp.Scenario(name="x", start=tuple(map(float, START)), goal=tuple(map(float, GOAL)),
                    start_geodetic=geo[0], goal_geodetic=geo[1], clearance=(0, 0), seed=3)
    seen: list[str] = []
    kw = {"source": "synthetic", "cache_dir": tmp_path, "store": tmp_path / "store", "evaluations": 200,
          "workers": 1, "maps": maps, "client": thread_client, "only": ("H-NSGA-III", "NSGA-III"),
          "log": seen.append}
    fresh = rp.Runner(**kw).run([s])
    assert [r["label"] for r in fresh] == ["H-NSGA-III", "NSGA-III"]
    assert not any(r["error"] or r["cached"] for r in fresh)
    assert sorted(p.name for p in (tmp_path / "store" / "runs").iterdir()) == ["x-H-NSGA-III.mcap", "x-NSGA-III.mcap"]
    stored = rp.Runner(**dict(kw, client=None), execute=False).run([s])
    assert all(r["cached"] for r in stored)
    for a, b in zip(fresh, stored, strict=True):
        for k in ("F", "feasible", "seed_F", "seed_G", "top"):
            np.testing.assert_array_equal(a[k], b[k])
        assert [h["evaluations"] for h in a["history"]] == [h["evaluations"] for h in b["history"]]
        for ha, hb in zip(a["history"], b["history"], strict=True):
            np.testing.assert_array_equal(ha["F"], hb["F"])
            np.testing.assert_array_equal(ha["feasible"], hb["feasible"])
        assert (a["n_control"], a["n_min"], a["niching_info"]) == (b["n_control"], b["n_min"], b["niching_info"])
    assert fresh[0]["seed_F"].shape[1] == 4 and len(fresh[0]["history"]) >= 2
    from missionplanner.runlog.writer import blas_kernels

    assert [r["blas"] for r in stored] == [blas_kernels()] * 2 and rp.blas_counts(stored) == {blas_kernels(): 2}
    fronts = rp.stored_fronts(tmp_path / "store")  # what compare_settings.py reads
    assert sorted(fronts) == [("x", "H-NSGA-III"), ("x", "NSGA-III")]
    np.testing.assert_array_equal(fronts[("x", "H-NSGA-III")], fresh[0]["F"][fresh[0]["feasible"]])
    # the analysis takes them as it took the pickled runs
    a = rp.analyse([s], stored, evaluations=200)
    assert a["n_p"] == {"x": fresh[0]["n_control"]} and not a["errors"]


def test_report_only_without_stored_runs_leaves_the_summary_alone(rp, tmp_path, synthetic, capsys):
    city = tmp_path / "walled.osm"
    city.write_text("<osm/>")
    out = tmp_path / "out"
    out.mkdir()
    (out / "SUMMARY.md").write_text("the committed summary\n")
    assert rp.main(["--map", str(city), "--scenarios", "1", "--min-distance", "150", "--out", str(out),
                    "--report-only"]) == 1
    assert "found no stored run" in capsys.readouterr().err
    assert (out / "SUMMARY.md").read_text() == "the committed summary\n"
    assert not (out / "REPORT.md").exists()


def test_conflicting_options_exit_nonzero(rp):
    with pytest.raises(SystemExit) as e:
        rp.main(["--fresh", "--report-only"])
    assert e.value.code != 0
    with pytest.raises(SystemExit) as e:
        rp.main(["--scenarios", "3", "--scenario-file", "x.json"])
    assert e.value.code != 0


def test_setting_overrides_reach_the_runs(rp):
    args = rp.parse_args(["--set", "ancp_normalisation=none", "--set", "pareto_archive=false"])
    assert args.overrides == {"ancp_normalisation": "none", "pareto_archive": False}
    with pytest.raises(SystemExit) as e:
        rp.parse_args(["--set", "no_such_setting=1"])
    assert e.value.code == 2


def test_compare_settings_pools_both_folders():
    spec = importlib.util.spec_from_file_location("compare_settings", REPO / "benchmarks" / "compare_settings.py")
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    good = np.array([[0.0, 0.0], [0.2, -0.1]])
    bad = np.array([[1.0, 1.0]])
    a = {(f"s{i}", "H-X"): good + i for i in range(6)} | {(f"s{i}", "n_p+5"): bad for i in range(6)}
    b = {(f"s{i}", "H-X"): bad + i for i in range(6)} | {(f"s{i}", "n_p+5"): good for i in range(6)}
    out = cs.compare(a, b)
    assert set(out) == {"H-X"}  # Fig. 8 offsets are not comparable across settings
    r = out["H-X"]
    assert r["n"] == 6 and r["a_better"] == 6 and (r["a"] > r["b"]).all() and r["p"] < 0.05


def test_compare_settings_rejects_folders_that_are_not_benchmarks(tmp_path):
    spec = importlib.util.spec_from_file_location("compare_settings", REPO / "benchmarks" / "compare_settings.py")
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    out = tmp_path / "cmp.md"
    with pytest.raises(SystemExit, match="no results.json"):
        cs.main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)])
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "results.json").write_text(json.dumps({"meta": {"map": "sf_downtown"}}))
    with pytest.raises(SystemExit, match="no stored runs"):
        cs.main([str(empty), str(empty), "--out", str(out)])
    assert not out.exists()  # nothing half-written


def test_the_report_says_when_its_runs_mix_cpu_families(rp):
    # one random seed gives one result per BLAS kernel family (README, "Reproducibility")
    from repro.report import blas_line

    runs = [{"blas": "openblas 0.3.31 SkylakeX"}] * 3 + [{"blas": "openblas 0.3.31 Haswell"}, {"blas": None},
                                                          {"error": "InputError: x", "blas": "openblas 0.3.31 Zen"}]
    counts = rp.blas_counts(runs)
    assert counts == {"openblas 0.3.31 SkylakeX": 3, "openblas 0.3.31 Haswell": 1, "not recorded": 1}
    line = blas_line(counts)
    assert "**mixed**" in line and line.index("SkylakeX") < line.index("Haswell") and "Zen" not in line
    assert blas_line({"openblas 0.3.31 SkylakeX": 3}) == "BLAS kernels: `openblas 0.3.31 SkylakeX` (3 runs)."
    assert blas_line({}) == ""
