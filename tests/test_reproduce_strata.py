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
    assert st["distance ≤ 1050 m"] == ["a", "b"] and st["distance > 1050 m"] == ["c", "d"]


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
