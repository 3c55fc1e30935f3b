"""reproduce.py's Table 2 by stratum (straight line blocked or free at z_min, shorter or longer half),
its distributions, and the --bbox / --towers options of the Paris run. No planner runs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]



def _scenario(rp, name: str, distance: float):
    return rp.Scenario(name=name, start=(0.0, 0.0, 0.0), goal=(distance, 0.0, 0.0), start_geodetic=(0, 0, 0),
                       goal_geodetic=(0, 0, 0), clearance=(10.0, 10.0), seed=1)


def test_strata_split_by_the_straight_line_and_the_median_distance(rp):
    sc = [_scenario(rp, "a", 400), _scenario(rp, "b", 900), _scenario(rp, "c", 1200), _scenario(rp, "d", 1500)]
    st = rp.strata_of(sc, line_heights={"a": 12.0, "b": 80.0, "c": 50.0, "d": 200.0}, min_flight_height=50.0)
    assert st["line blocked at z_min"] == ["b", "c", "d"]
    assert st["line free at z_min"] == ["a"]
    # four scenarios in thirds by rank: 2 + 1 + 1, each label with its distance range
    assert st["shortest third (400–900 m)"] == ["a", "b"]
    assert st["middle third (1200–1200 m)"] == ["c"] and st["longest third (1500–1500 m)"] == ["d"]


def test_length_terciles_keep_every_scenario_once_even_with_ties(rp):
    sc = [_scenario(rp, f"s{k}", 1000.0 + 10 * (k % 3)) for k in range(10)]
    thirds = rp.length_terciles(sc)
    members = [n for v in thirds.values() for n in v]
    assert sorted(members) == sorted(s.name for s in sc) and [len(v) for v in thirds.values()] == [4, 3, 3]
    assert len(rp.length_terciles(sc[:2])) == 2       # fewer scenarios than thirds: no empty third


def test_one_sided_mann_whitney_follows_the_better_direction(rp):
    hi, lo = [0.9, 0.8, 0.95, 0.85, 0.99], [0.1, 0.2, 0.15, 0.05, 0.3]
    two = rp.mann_whitney(hi, lo, higher_is_better=True)["p"]
    one = rp.mann_whitney(hi, lo, higher_is_better=True, alternative="greater")["p"]
    assert one == pytest.approx(two / 2)
    assert rp.mann_whitney(lo, hi, higher_is_better=True, alternative="greater")["p"] > 0.95
    # for a lower-is-better metric (GD) the smaller sample is the better one
    assert rp.mann_whitney(lo, hi, higher_is_better=False, alternative="greater")["p"] == pytest.approx(one)
    with pytest.raises(ValueError, match="alternative"):
        rp.mann_whitney(hi, lo, higher_is_better=True, alternative="less")


def _fig8_entry(hv: dict[int, float], distance: float, n_p: int) -> dict:
    # the raw and pair-normalised HVs ordered like the normalised ones; the population at 1000
    # evaluations ahead at n_p - 10 only
    return {"n_p": n_p, "n_min": 5, "distance": distance, "hv_norm": hv, "hv_raw": {d: 0.5 + v for d, v in hv.items()},
            "hv_pair": {d: (0.5 + v, 0.5 + hv[0]) for d, v in hv.items() if d != 0},
            "hv_at": {d: [1.0 if d == -10 else 0.5, 0.5 + v, 0.5 + v] for d, v in hv.items()},
            "evaluations": {d: 5000 for d in hv}}


def test_fig8_readings_count_each_offset_against_the_ancp_count(rp):
    scen = {"a": _fig8_entry({0: 0.2, -10: 1.0, 10: 0.0}, 1000.0, 30),
            "b": _fig8_entry({0: 1.0, -10: 0.0, 10: 0.5}, 1500.0, 50),
            "c": _fig8_entry({0: 0.0, -10: 1.0}, 1200.0, 40)}
    r = rp.fig8_readings(scen, {"short": ["a"], "all": ["a", "b", "c"]})
    assert r["offsets"] == [-10, 10]
    m10, p10 = r["per_offset"][-10], r["per_offset"][10]
    assert m10["n"] == 3 and m10["shared_wins"] == 2 and m10["raw_wins"] == 2 and m10["pair_wins"] == 2
    assert p10["n"] == 2 and p10["shared_wins"] == 0
    assert m10["at"] == {1000: 3, 2500: 2, 5000: 2} and p10["at"][1000] == 0
    assert m10["raw_ratio"] == pytest.approx(1.5 / 0.7)           # median of 1.5/0.7, 0.5/1.5, 1.5/0.5
    assert r["by_stratum"]["short"]["n"] == 1 and r["by_stratum"]["short"][-10][0] == 1.0
    assert r["by_stratum"]["all"][0][0] == pytest.approx(0.4) and r["by_stratum"]["all"]["n_p"][2] == 40
    lines = rp.fig8_readings_lines(r)
    assert any(line.startswith("| -10 | 3 | 2/3 |") for line in lines)


def test_code_version_ignores_absent_layouts_and_follows_new_ones(rp, tmp_path):
    """One planner code version for the batch command and the reproduction (the Runner's default),
    hashed by each file's path relative to the package, so that two files of one name differ."""
    import hashlib

    from missionplanner.batch.runner import planner_code_version

    assert rp.Runner.__dataclass_fields__["code"].default_factory is planner_code_version
    pkg = tmp_path / "missionplanner"
    (pkg / "objectives").mkdir(parents=True)
    (pkg / "planner.py").write_text("a = 1\n")
    (pkg / "objectives" / "noise.py").write_text("b = 2\n")
    before = planner_code_version(root=pkg)
    # what the list hashes, computed by hand: absent names add nothing
    h = hashlib.sha256()
    for f in (pkg / "planner.py", pkg / "objectives" / "noise.py"):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    assert before == h.hexdigest()[:16]
    (pkg / "planner").mkdir()
    (pkg / "planner" / "core.py").write_text("c = 3\n")
    after_pkg = planner_code_version(root=pkg)
    (pkg / "fit.py").write_text("d = 4\n")
    assert len({before, after_pkg, planner_code_version(root=pkg)}) == 3
    (pkg / "objectives" / "batch.py").write_text("e = 5\n")      # PathBatch's new home counts too
    assert planner_code_version(root=pkg) not in {before, after_pkg}
    # a file moved to another folder under its own name is another version (by name it was not)
    moved = planner_code_version(root=pkg)
    (pkg / "objectives" / "batch.py").rename(pkg / "planner" / "batch.py")
    assert planner_code_version(root=pkg) != moved


def test_table2_by_stratum_compares_hybrid_and_standard_inside_each(rp):
    hv = {"a": (1.0, 0.0), "b": (0.9, 0.1), "c": (0.2, 0.8), "d": (0.3, 0.7)}   # (hybrid, standard)
    per = {k: {"best": "x", "runs": {n: {"hv_norm": h if n.startswith("H-") else s} for n in rp.SOLVERS}}
           for k, (h, s) in hv.items()}
    t = rp.table2_by_stratum(per, {"first": ["a", "b"], "second": ["c", "d"], "none": []})
    assert t["first"]["n"] == 2 and t["first"]["H-NSGA-III"][0] == pytest.approx(0.95)
    assert t["first"]["NSGA-III"][0] == pytest.approx(0.05)
    assert t["second"]["H-RVEA"][0] == pytest.approx(0.25)
    assert t["none"]["n"] == 0 and math.isnan(t["none"]["p NSGA-III"])


def test_quartiles(rp):
    assert rp.quartiles([]) == []
    assert rp.quartiles([1, 2, 3, 4, 5]) == [1, 2, 3, 4, 5]


def test_bbox_and_towers_options(rp, tmp_path):
    args = rp.parse_args(["--bbox", "2.29,48.85,2.31,48.87"])
    assert args.bbox == (2.29, 48.85, 2.31, 48.87) and args.towers is None
    for bad in ("2.29,48.85,2.31", "2.31,48.85,2.29,48.87", "a,b,c,d"):
        with pytest.raises(SystemExit):
            rp.parse_args(["--bbox", bad])
    with pytest.raises(SystemExit):
        rp.parse_args(["--towers", str(tmp_path / "missing.csv")])
    csv = tmp_path / "t.csv"
    csv.write_text("radio,lon,lat,samples\n")
    assert rp.parse_args(["--towers", str(csv)]).towers == csv


def test_map_options_take_only_map_settings_from_the_overrides(rp):
    opts = rp.map_options({"min_flight_height": 60.0, "ancp_tau": 3.0}, bbox=[1, 2, 3, 4], towers="x.csv")
    assert opts["bbox"] == (1.0, 2.0, 3.0, 4.0) and opts["towers"] == Path("x.csv")
    assert opts["settings"].min_flight_height == 60.0
    assert opts["settings"].ancp_tau == 7.0                # a planner setting does not change the maps


def test_box_from_nw_origin_gives_the_authors_paris_box(rp):
    from missionplanner.geo import LocalFrame

    info = {"map_NW_origin_lon": 2.291197, "map_NW_origin_lat": 48.860349, "x_length": 500, "y_length": 500}
    w, s, e, n = rp.box_from_nw_origin(lon=info["map_NW_origin_lon"], lat=info["map_NW_origin_lat"],
                                       x_length=info["x_length"], y_length=info["y_length"])
    assert (w, n) == (2.291197, 48.860349)
    lx, ly, _ = LocalFrame.from_bbox(west=w, south=s, east=e, north=n).size
    # rounded outwards by less than a micro-degree (≈ 0.1 m): never smaller, so whole 4 m cells fill it
    assert 500.0 <= lx < 500.1 and 500.0 <= ly < 500.2
    assert LocalFrame.from_bbox(west=w, south=s, east=e, north=n, multiple_of=(4.0, 4.0)).size[:2] == (500.0, 500.0)
    with pytest.raises(rp.InputError):
        rp.box_from_nw_origin(lon=2.29, lat=48.86, x_length=0, y_length=500)


def test_paris_alias_reads_the_authors_extract_at_200_m(rp):
    key, source = rp.resolve_map("paris")
    assert key == "paris" and source.endswith("paris_vias/" + rp.PARIS_OSM)
    assert rp.MIN_DISTANCE["paris"] == 200.0


def _cs():
    import importlib.util

    spec = importlib.util.spec_from_file_location("compare_settings", REPO / "benchmarks" / "compare_settings.py")
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    return cs


def test_compare_settings_lines_up_scenarios_by_their_pairs_not_their_names(tmp_path):
    import json

    cs = _cs()
    a, b = tmp_path / "a", tmp_path / "b"
    for f, goal in ((a, [9.0, 9.0, 0.0]), (b, [9.0, 8.0, 0.0])):
        f.mkdir()
        f.joinpath("scenarios_sf_downtown.json").write_text(json.dumps(
            [{"name": "s00", "start": [0, 0, 0], "goal": [5, 5, 0]}, {"name": "s01", "start": [1, 1, 0], "goal": goal}]))
    assert cs.same_pairs(a, b, "sf_downtown") == {"s00"}
    assert cs.same_pairs(a, tmp_path / "none", "sf_downtown") is None
    front = {("s00", "H-X"): [[0.0, 1.0]], ("s01", "H-X"): [[1.0, 0.0]]}
    import numpy as np

    fr = {k: np.asarray(v) for k, v in front.items()}
    assert cs.compare(fr, fr, {"s00"})["H-X"]["n"] == 1


def test_compare_settings_within_and_overview_read_the_analysis(tmp_path):
    import json

    cs = _cs()
    runs = {"H-NSGA-III": 1.0, "NSGA-III": 0.0}
    analysis = {
        "per_scenario": {f"s{i}": {"best": "H-NSGA-III", "runs": {k: {"hv_norm": v} for k, v in runs.items()}}
                         for i in range(4)} | {"s9": {"best": None, "runs": {}}},
        "fig8_scenarios": {"s0": {"hv_norm": {"0": 0.2, "-10": 1.0}}, "s1": {"hv_norm": {"0": 1.0, "-10": 0.0}}}}
    w = cs.within(analysis, ["s0", "s1", "s2", "s9"])
    assert w["n"] == 3 and w["table2"] == {"H-NSGA-III": 1.0, "NSGA-III": 0.0} and w["p"]["NSGA-III"] < 0.1
    assert w["fig8"][-10] == (0.5, 1, 2) and w["fig8"][0][0] == 0.6
    assert "| -10 | 0.50 (1/2) | 0.50 (1/2) |" in cs.within_table(w, w)
    folder = tmp_path / "sf"
    folder.mkdir()
    full = dict(analysis, usable=["s0"], table2={"H-NSGA-III": {"hv_norm": [0.9, 0.1, 4]}},
                tests={"NSGA-III": {"hv_norm": {"p": 0.01}, "hv_norm_1s": {"p": 0.005}}},
                fig8={"0": [0.4, 0.1, 4]}, seeds_feasible={"s0": 3}, n_seeds={"s0": 4})
    folder.joinpath("results.json").write_text(json.dumps({"meta": {"map": "sf_downtown", "commit": "abc",
                                                                    "complete": True}, "analysis": full}))
    text = cs.overview([folder])
    assert "| H-NSGA-III | 90 % |" in text and "| p H-NSGA-III vs NSGA-III | 0.01 (0.005) |" in text
    assert "| fitted seeds feasible | 3/4 |" in text and "| Fig. 8 n_p+0 | 0.40 |" in text
    with pytest.raises(SystemExit, match="no results.json"):
        cs.overview([tmp_path / "missing"])


def test_ceiling_line_and_the_table3_summary_of_both_readings(rp):
    import importlib.util

    c = {"runs": 2, "limit": 120.0, "paths": 40, "above": 10, "runs_above": 1,
         "noise_optimum_top": [90.0, 95, 100, 105, 110], "highest": [118.0, 120, 125, 130, 135]}
    line = rp.ceiling_line(c)
    assert "10 of 40 (25 %), in 1 of 2 runs" in line and "90 / 100 / 110 m" in line
    assert "not recorded" in rp.ceiling_line({"runs": 0})
    spec = importlib.util.spec_from_file_location("noise_readings", REPO / "benchmarks" / "noise_readings.py")
    nr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(nr)
    rows = {k: {"median": [float(i), 1.0, 2.0, 3.0]} for i, k in enumerate(("energy", "risk", "radio", "noise", "knee"))}
    a = {"table3": rows, "table3_n": 2, "ceiling": c}
    meta = {"scenarios": 2, "evaluations": 5000, "seed": 1, "code": "h", "commit": "c", "date": "d", "command": "x"}
    text = nr.summary([(1.0, a), (10.0, {"table3": {}})], meta=meta)
    assert "## Δz in metres" in text and "## Δz in units of 10 m (noise_decay_length 10)" in text
    assert "No finished run." in text and "10 of 40" in text
    assert text.count("| best ") == 4 and "| knee point |" in text
