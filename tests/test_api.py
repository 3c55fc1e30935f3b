"""The public API (`missionplanner.plan`, `select`, `mission_from_path`): each is the library call it
wraps, with the user-facing conveniences it adds, and ``import missionplanner`` stays light."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from planner_city import GOAL, START, cli_maps, geo

import missionplanner
from missionplanner import planner, selection
from missionplanner.errors import InputError
from missionplanner.mission import builder
from missionplanner.scenario import resolve_endpoints
from missionplanner.settings import DEFAULT

MAPS = cli_maps()
SMALL = DEFAULT.replace(population=12, evaluations=60, random_seed=5)


@pytest.fixture(scope="module")
def result() -> planner.PlanResult:
    return missionplanner.plan(MAPS, start=geo(START), goal=geo(GOAL), settings=SMALL)


def test_the_package_exports_the_api_without_importing_it() -> None:
    # the CLI imports missionplanner for its version: the planner's imports must wait for the first use
    code = ("import sys, missionplanner as mp; loaded = sorted(m for m in sys.modules if m.startswith('missionplanner.'));"
            "print(loaded, 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['missionplanner.lazy'] False"  # the first-use importer, standard library only
    assert missionplanner.plan is planner.plan
    assert missionplanner.select is selection.select
    assert missionplanner.mission_from_path is builder.mission_from_path
    assert {"plan", "select", "mission_from_path"} <= set(dir(missionplanner)) & set(missionplanner.__all__)
    with pytest.raises(AttributeError, match="no attribute 'plot'"):
        missionplanner.plot  # noqa: B018


def test_plan_is_plan_path_between_the_resolved_points(result: planner.PlanResult) -> None:
    ends = resolve_endpoints(MAPS, start=geo(START), goal=geo(GOAL))
    direct = planner.plan_path(MAPS, start=ends.start, goal=ends.goal, settings=SMALL)
    np.testing.assert_array_equal(result.start, ends.start)
    np.testing.assert_array_equal(result.F, direct.F)  # same seed, same points: the same run
    np.testing.assert_array_equal(result.control, direct.control)
    # a (lat, lon, alt) tuple is the same point as its text (printed to 1e-8 degrees, about 1 mm)
    lat, lon, alt = MAPS.frame.to_geodetic(*START)
    again = resolve_endpoints(MAPS, start=(float(lat), float(lon), float(alt)), goal=geo(GOAL))
    np.testing.assert_allclose(again.start, START, atol=1e-6)
    np.testing.assert_allclose(again.start, ends.start, atol=2e-3)


@pytest.mark.parametrize("start, goal, match", [
    ("60.0,24.0", geo(GOAL), "outside"),                 # far outside the box
    (geo(START), geo(START), "same point"),
    ("sixty,24", geo(GOAL), "start"),
])
def test_plan_refuses_bad_points(start: str, goal: str, match: str) -> None:
    with pytest.raises(InputError, match=match):
        missionplanner.plan(MAPS, start=start, goal=goal, settings=SMALL)


def test_select_takes_a_result_and_its_feasible_flags(result: planner.PlanResult) -> None:
    for rule in ("knee", "weights:energy=1", "index:0"):
        assert missionplanner.select(result, rule=rule) == selection.select(result.F, rule, feasible=result.feasible)
    assert missionplanner.select(result) == missionplanner.select(result, rule="knee")
    # an infeasible member is never the knee of a set with feasible members
    flags = np.zeros(len(result), dtype=bool)
    flags[-1] = True
    assert selection.select(result.F, "knee", feasible=flags) == len(result) - 1
    with pytest.raises(InputError, match="out of range"):
        missionplanner.select(result, rule=f"index:{len(result)}")


def test_mission_from_path_starts_where_the_path_does(result: planner.PlanResult) -> None:
    i = missionplanner.select(result)
    path = result.points[i]
    build = missionplanner.mission_from_path(path, maps=MAPS, firmware="px4")
    same = builder.build_mission(path, maps=MAPS, start_alt=float(path[0, 2]), firmware="px4")
    assert build.plan.mission == same.plan.mission and build.report.warnings == same.report.warnings
    roof = path.copy()
    roof[:, 2] += 5.0  # the same path from 5 m up: build_mission needs to be told, mission_from_path reads it
    with pytest.raises(InputError, match="starts at z 5"):
        builder.build_mission(roof, maps=MAPS, settings=DEFAULT.replace(mission_ceiling=1000.0))
    lifted = missionplanner.mission_from_path(roof, maps=MAPS, settings=DEFAULT.replace(mission_ceiling=1000.0))
    assert lifted.waypoints[0].tolist() == roof[0].tolist()


def test_mission_from_path_reports_a_bad_path() -> None:
    with pytest.raises(InputError, match="K, 3"):
        missionplanner.mission_from_path([[0.0, 1.0]], maps=MAPS)
    with pytest.raises(InputError, match="K, 3"):
        missionplanner.mission_from_path("not a path", maps=MAPS)  # type: ignore[arg-type]
