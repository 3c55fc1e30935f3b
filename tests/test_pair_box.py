"""Issue 20: maps of the box around a start–goal pair (``plan --pair-margin M``) instead of the whole box."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from conftest import REPO
from planner_city import GOAL, START, cli_maps, geo

from missionplanner import cli
from missionplanner.errors import InputError
from missionplanner.geo import LocalFrame
from missionplanner.maps import build_maps, load_or_build_maps, pair_bbox
from missionplanner.settings import DEFAULT

A, B = (47.3710, 8.5410), (47.3750, 8.5460)


def _frame(box):
    w, s, e, n = box
    return LocalFrame.from_bbox(west=w, south=s, east=e, north=n, top=100.0)


@pytest.mark.parametrize("margin", [0.0, 50.0, 400.0])
def test_the_box_holds_the_pair_with_at_least_the_margin(margin):
    box = pair_bbox(A, B, margin=margin)
    frame = _frame(box)
    lx, ly, _ = frame.size
    for lat, lon in (A, B):
        x, y, _ = frame.to_local(np.array([lat]), np.array([lon]))
        # the transverse Mercator frame bends the degree box by millimetres (the maps add a pad)
        assert min(x[0], y[0], lx - x[0], ly - y[0]) >= margin - 0.05
    # and not much more than the margin (the conservative degree length costs under 1 %)
    x, y, _ = frame.to_local(np.array([A[0]]), np.array([A[1]]))
    assert min(x[0], y[0]) <= margin * 1.01 + 0.05


def test_the_box_is_cut_to_the_outer_box_and_points_must_be_inside():
    outer = (8.540, 47.370, 8.550, 47.380)
    w, s, e, n = pair_bbox(A, B, margin=5000.0, outer=outer)
    assert (w, s, e, n) == outer
    w, s, e, n = pair_bbox(A, B, margin=100.0, outer=outer)
    assert outer[0] <= w < A[1] and e < outer[2] and s < A[0] and n < outer[3]
    with pytest.raises(InputError, match="goal .* outside the box"):
        pair_bbox(A, (47.39, 8.546), margin=100.0, outer=outer)


@pytest.mark.parametrize("margin, match", [(-1.0, "≥ 0"), (float("nan"), "finite"), (float("inf"), "finite"),
                                           ("wide", "number")])
def test_bad_margin(margin, match):
    with pytest.raises(InputError, match=match):
        pair_bbox(A, B, margin=margin)


@pytest.mark.parametrize("start, match", [((95.0, 8.54), "lat/lon range"), (("x", "y"), "not a lat,lon"),
                                          ((float("nan"), 8.5), "lat/lon range")])
def test_bad_points(start, match):
    with pytest.raises(InputError, match=match):
        pair_bbox(start, B, margin=10.0)


def test_pair_needs_its_margin_and_the_margin_its_pair(tmp_path):
    with pytest.raises(InputError, match="both the pair"):
        load_or_build_maps("x.osm", pair=(A, B), cache_dir=tmp_path)
    with pytest.raises(InputError, match="both the pair"):
        load_or_build_maps("x.osm", pair_margin=10.0, cache_dir=tmp_path)
    with pytest.raises(InputError, match="two lat,lon points"):
        load_or_build_maps("x.osm", pair=(A, B, A), pair_margin=10.0, cache_dir=tmp_path)


@pytest.fixture(scope="module")
def grid_city(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("bench_scale", REPO / "benchmarks" / "bench_scale.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_scale", mod)
    spec.loader.exec_module(mod)
    d = tmp_path_factory.mktemp("grid_city")
    osm, towers, _ = mod.write_city(1.0, d, seed=5)
    start, goal = ((float(v) for v in t.split(",")[:2]) for t in mod.diagonal_pair(0.5))
    return osm, towers, tuple(start), tuple(goal)


def test_maps_around_the_pair_cover_less_and_are_cached_apart(grid_city, tmp_path):
    osm, towers, start, goal = grid_city
    settings = DEFAULT.replace(top=200.0)
    cache = tmp_path / "cache"
    whole = load_or_build_maps(osm, towers=towers, settings=settings, cache_dir=cache)
    near = load_or_build_maps(osm, towers=towers, settings=settings, cache_dir=cache, pair=(start, goal),
                              pair_margin=150.0)
    assert near.metadata["cache"].startswith("miss") and near.metadata["pair_margin"] == 150.0
    assert np.prod(near.spec.shape) < 0.6 * np.prod(whole.spec.shape)
    assert len([p for p in cache.iterdir() if not p.name.startswith(".")]) == 2
    again = load_or_build_maps(osm, towers=towers, settings=settings, cache_dir=cache, pair=(start, goal),
                               pair_margin=150.0)
    assert again.metadata["cache"].startswith("hit") and again.spec == near.spec
    # inside the whole box; both points at least the margin from every edge the whole box does not cut
    w, s_, e, n = near.frame.bbox
    ww, ws, we, wn = whole.frame.bbox
    assert ww - 1e-4 <= w and ws - 1e-4 <= s_ and e < we and n < wn
    lx, ly, _ = near.frame.size
    for lat, lon in (start, goal):
        x, y, _ = near.frame.to_local(np.array([lat]), np.array([lon]))
        assert min(lx - x[0], ly - y[0]) >= 150.0 and min(x[0], y[0]) >= 0.0
    # build_maps takes the same options
    from missionplanner.city import load_city

    direct = build_maps(load_city(osm, towers=towers), settings=settings, pair=(start, goal), pair_margin=150.0)
    assert direct.spec == near.spec
    np.testing.assert_array_equal(direct.objectives["risk"].data, near.objectives["risk"].data)


# --- the command ---------------------------------------------------------------------------------------

PLAN = ["plan", "--city", "synthetic.osm", "--start", geo(START), "--goal", geo(GOAL), "--quiet",
        "--evaluations", "40", "--population", "20", "--no-run-log"]


@pytest.fixture
def spy_maps(monkeypatch):
    """load_or_build_maps records its keyword arguments and returns the synthetic maps."""
    import missionplanner.maps as maps_mod

    seen: dict = {}
    maps = cli_maps()

    def fake(source, **kw):
        seen.update(kw)
        return maps

    monkeypatch.setattr(maps_mod, "load_or_build_maps", fake)
    return seen


def test_plan_passes_the_pair_and_margin(spy_maps, capsys):
    assert cli.main([*PLAN, "--pair-margin", "300"]) == 0, capsys.readouterr().err
    (slat, slon, _), (glat, glon, _) = spy_maps["pair"]
    assert spy_maps["pair_margin"] == 300.0
    assert [round(v, 6) for v in (slat, slon, glat, glon)] == [round(float(v), 6) for v in
                                                                (*geo(START).split(",")[:2], *geo(GOAL).split(",")[:2])]


def test_plan_without_the_option_builds_the_whole_box(spy_maps, capsys):
    assert cli.main(PLAN) == 0, capsys.readouterr().err
    assert "pair" not in spy_maps and "pair_margin" not in spy_maps


def test_plan_pair_margin_bad_input(spy_maps, capsys):
    assert cli.main(["plan", "--city", "synthetic.osm", "--start", geo(START), "--pair-margin", "100",
                     "--quiet"]) == 2
    assert "give both --start and --goal" in capsys.readouterr().err
    assert cli.main([*PLAN, "--pair-margin", "wide"]) == 2
    assert "--pair-margin" in capsys.readouterr().err
    help_text = next(a for a in cli.build_parser()._subparsers._group_actions[0].choices["plan"]._actions
                     if "--pair-margin" in a.option_strings).help
    assert "gives up" in help_text and "whole box" in help_text
