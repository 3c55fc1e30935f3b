"""Path → mission: vertical legs, waypoint reduction with constraint re-check, rate limits, firmware
conventions, fence and rally, export — on a synthetic city with real geodesy."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from missionplanner.errors import InputError, PlanningError
from missionplanner.geo import LocalFrame
from missionplanner.grids import GridMap, GridSpec, MapSet
from missionplanner.mission.builder import build_mission, check_rate_limits, export_mission, px4_feasibility
from missionplanner.mission.files import read_mission_file
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MISSION_TYPE, MissionItem, MissionPlan
from missionplanner.mission.profiles import PROFILES, VehicleProfile, vehicle_profile
from missionplanner.settings import DEFAULT

Z_MIN = 50.0
NAN = float("nan")
# footprints (x0, x1, y0, y1) and heights of the synthetic city's buildings
TOWER = (180, 260, 160, 240, 80.0)  # taller than the cruise: the path goes around it
LOW = (284, 316, 104, 136, 30.0)  # under the path: flown over
FAR = (40, 80, 300, 340, 60.0)  # away from the path


@pytest.fixture(scope="module")
def maps() -> MapSet:
    frame = LocalFrame.from_bbox(west=2.290, south=48.860, east=2.296, north=48.8638, top=300.0,
                                 multiple_of=(4.0, 4.0))
    spec = GridSpec.from_size(size=frame.size, resolution=(4.0, 4.0, 10.0))
    x, y = spec.axis(0)[:, None], spec.axis(1)[None, :]
    height = np.zeros(spec.shape[:2], dtype=np.float32)
    for x0, x1, y0, y1, h in (TOWER, LOW, FAR):
        height[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = h
    zeros = GridMap("obstacle", spec, np.zeros(spec.shape[:2], dtype=np.float32))
    return MapSet(frame=frame, spec=spec, objectives={}, height=GridMap("height", spec, height),
                  obstacle=zeros, buildings=height > 0, min_flight_height=Z_MIN)


def equidistant(points: np.ndarray, spacing: float = 2.0) -> np.ndarray:
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    t = np.linspace(0.0, s[-1], int(np.ceil(s[-1] / spacing)) + 1)
    return np.column_stack([np.interp(t, s, points[:, i]) for i in range(3)])


def city_path(*, start=(60.0, 60.0), goal=(380.0, 340.0), peak: float = 90.0, start_alt: float = 0.0,
              cruise_z=None) -> np.ndarray:
    """Vertical climb, a curved cruise around the tower (climbing to ``peak`` and descending again, with a
    NURBS-like 0.3 m dip under z_min where the climb blends into the cruise), vertical descent."""
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    p0, c, p2 = np.array(start), np.array([goal[0], start[1]]), np.array(goal)
    xy = (1 - t) ** 2 * p0 + 2 * t * (1 - t) * c + t ** 2 * p2
    tt = t[:, 0]
    if cruise_z is None:
        z = (Z_MIN - 0.3 + 0.3 * np.clip(tt / 0.1, 0, 1) + (peak - Z_MIN) * np.clip((tt - 0.25) / 0.2, 0, 1)
             - (peak - 55.0) * np.clip((tt - 0.7) / 0.2, 0, 1))
    else:
        z = np.full_like(tt, cruise_z)
    cruise = np.column_stack([xy, z])
    up = np.array([[start[0], start[1], start_alt], [start[0], start[1], cruise[0, 2]]])
    down = np.array([[goal[0], goal[1], cruise[-1, 2]], [goal[0], goal[1], 0.0]])
    return equidistant(np.vstack([up, cruise[1:-1], down]))


def nav_items(plan: MissionPlan) -> list[MissionItem]:
    return [it for it in plan.mission if it.command != MAV_CMD.DO_CHANGE_SPEED]


@pytest.fixture(scope="module")
def path() -> np.ndarray:
    return city_path()


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("vehicle", ["copter", "vtol"])
def test_takeoff_first_landing_last_and_seq(maps: MapSet, path: np.ndarray, firmware: str, vehicle: str) -> None:
    build = build_mission(path, maps=maps, firmware=firmware, vehicle=vehicle)
    plan = build.plan
    takeoff = MAV_CMD.NAV_VTOL_TAKEOFF if vehicle == "vtol" else MAV_CMD.NAV_TAKEOFF
    land = MAV_CMD.NAV_VTOL_LAND if vehicle == "vtol" else MAV_CMD.NAV_LAND
    assert plan.mission[0].command == takeoff and plan.mission[-1].command == land
    assert [it.seq for it in plan.mission] == list(range(len(plan.mission)))
    wire = plan.wire_items()
    if firmware == "ardupilot":
        assert wire[0].seq == 0 and wire[0].command == MAV_CMD.NAV_WAYPOINT and wire[0].frame == MAV_FRAME.GLOBAL
        assert wire[1].seq == 1 and wire[1].command == takeoff and len(wire) == len(plan.mission) + 1
    else:
        assert wire[0].seq == 0 and wire[0].command == takeoff and len(wire) == len(plan.mission)
    assert wire[-1].command == land and [it.seq for it in wire] == list(range(len(wire)))
    # take-off straight over the start, to the first cruise altitude (relative to home = start)
    lat, lon, _ = maps.frame.to_geodetic(path[0, 0], path[0, 1])
    first = plan.mission[0]
    assert (first.lat, first.lon) == pytest.approx((float(lat), float(lon)), abs=1e-9)
    assert first.frame == MAV_FRAME.GLOBAL_RELATIVE_ALT and first.alt == pytest.approx(Z_MIN)
    # the last waypoint is straight above the goal: the landing is a vertical descent
    above, landing = nav_items(plan)[-2:]
    assert (above.lat, above.lon) == (landing.lat, landing.lon) and landing.alt == pytest.approx(0.0)
    assert above.alt >= Z_MIN and first.x_int == round(float(lat) * 1e7)
    assert plan.home[:2] == pytest.approx((float(lat), float(lon)))
    # only PX4 missions get a PX4 report; this one passes PX4's mission checks (take-off first, landing
    # last, first waypoint at home, no speed types 2/3), so all it flags are the paper profile's vertical
    # rates, slower than PX4's MPC_* defaults
    if firmware == "px4":
        assert build.report.px4_flags
        assert all(f.startswith("vertical legs fly at MPC_") for f in build.report.px4_flags)
    else:
        assert build.report.px4_flags == []


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_every_leg_within_climb_and_descent_limits(maps: MapSet, path: np.ndarray, firmware: str,
                                                   profile: str) -> None:
    build = build_mission(path, maps=maps, firmware=firmware, profile=profile)
    prof = PROFILES[profile]
    legs = check_rate_limits(build.plan, profile=prof)
    assert legs == build.report.legs and all(leg.ok for leg in legs)
    assert [leg.kind for leg in legs][0] == "takeoff" and legs[-1].kind == "land"
    # independent re-derivation in local metres: ground speed from the DO items, as each firmware applies them
    w = build.waypoints
    cruise = [leg for leg in legs if leg.kind == "cruise"]
    assert len(cruise) == len(w) - 3
    for leg, a, b in zip(cruise, w[1:-2], w[2:-1], strict=True):
        h, dz = float(np.hypot(*(b - a)[:2])), float(b[2] - a[2])
        assert leg.horizontal == pytest.approx(h, abs=0.05) and leg.vertical == pytest.approx(dz, abs=1e-6)
        if h > 1e-3 and dz != 0:
            assert leg.ground_speed * abs(dz) / h <= prof.vertical_limit(dz) * (1 + 1e-9)
            assert leg.ground_speed <= prof.cruise_speed
    # the climb to the peak is too steep for cruise speed under every preset: at least one slowed leg
    assert build.report.slowed_legs >= 1
    speeds = [it for it in build.plan.mission if it.command == MAV_CMD.DO_CHANGE_SPEED]
    types = {int(it.params[0]) for it in speeds}
    assert types == ({1, 2, 3} if firmware == "ardupilot" else {1})
    if firmware == "ardupilot":
        assert {int(it.params[0]): it.params[1] for it in speeds[:2]} == {2: prof.climb_rate, 3: prof.descent_rate}


def test_do_change_speed_placement_follows_firmware(maps: MapSet, path: np.ndarray) -> None:
    # ArduPilot runs DO items as soon as the preceding NAV item becomes active, PX4 after reaching it
    for firmware, offset in (("ardupilot", 1), ("px4", -1)):
        build = build_mission(path, maps=maps, firmware=firmware, profile="paper")
        legs = build.report.legs
        slow = next(leg for leg in legs if leg.kind == "cruise" and leg.ground_speed < 14.0)
        do = build.plan.mission[slow.end_seq + offset]
        assert do.command == MAV_CMD.DO_CHANGE_SPEED and do.params[:2] == (1.0, slow.ground_speed)


def _leg_samples(a: np.ndarray, b: np.ndarray, step: float = 0.25) -> np.ndarray:
    n = int(np.ceil(np.linalg.norm(b - a) / step)) + 1
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def test_reduced_legs_pass_constraint_recheck_and_tolerance(maps: MapSet, path: np.ndarray) -> None:
    build = build_mission(path, maps=maps)
    w = build.waypoints
    assert build.report.waypoint_count == len(w) - 1 < len(path) / 20  # few waypoints for 1000+ points
    for a, b in zip(w[1:-2], w[2:-1], strict=True):  # every leg but the vertical take-off and landing
        s = _leg_samples(a, b, 0.05)
        assert (s[:, 2] >= Z_MIN - 1e-9).all()
        assert (s[:, 2] >= maps.height.sample(s) - 1e-9).all()
        assert (s[:, 2] <= maps.frame.size[2]).all()
    # deviation: every dense point within the tolerance of the flown polyline (brute force)
    flown = np.vstack([_leg_samples(a, b, 0.05) for a, b in zip(w[:-1], w[1:], strict=True)])
    d = np.array([np.min(np.linalg.norm(flown - q, axis=1)) for q in path])
    assert d.max() <= DEFAULT.waypoint_tolerance + 0.05
    assert build.report.max_deviation == pytest.approx(d.max(), abs=0.05)
    assert build.report.max_deviation <= DEFAULT.waypoint_tolerance
    # the 0.3 m dip under z_min near the start was lifted, not kept
    assert min(it.alt for it in nav_items(build.plan)[1:-1]) >= Z_MIN - 1e-9


def test_tighter_tolerance_needs_more_waypoints(maps: MapSet, path: np.ndarray) -> None:
    loose = build_mission(path, maps=maps, settings=DEFAULT.replace(waypoint_tolerance=5.0))
    tight = build_mission(path, maps=maps, settings=DEFAULT.replace(waypoint_tolerance=0.5))
    assert tight.report.waypoint_count > loose.report.waypoint_count
    assert tight.report.max_deviation <= 0.5 and loose.report.max_deviation <= 5.0


def test_steep_leg_is_split_into_vertical_and_level(maps: MapSet) -> None:
    # a 30 m step up over 1 m: at 2 m/s climb it would need 0.07 m/s ground speed, below min_leg_speed
    pts = np.array([[60, 60, 0], [60, 60, 50], [300, 60, 50], [301, 60, 80], [380, 60, 80], [380, 340, 80],
                    [380, 340, 0]], dtype=float)
    build = build_mission(equidistant(pts, 2.0), maps=maps, settings=DEFAULT.replace(waypoint_tolerance=1.0))
    assert build.report.split_legs >= 1 and all(leg.ok for leg in build.report.legs)
    vertical = [leg for leg in build.report.legs if leg.kind == "cruise" and leg.horizontal < 1e-3]
    assert vertical and all(math.isnan(leg.ground_speed) for leg in vertical)
    cruise = [leg for leg in build.report.legs if leg.kind == "cruise" and leg.horizontal >= 1e-3]
    assert all(leg.ground_speed >= DEFAULT.min_leg_speed for leg in cruise)


def test_amsl_frame_and_rooftop_start(maps: MapSet) -> None:
    # start on the 60 m roof of FAR, which is above z_min: a short take-off climb, then cruise
    path = city_path(start=(60.0, 320.0), goal=(380.0, 340.0), start_alt=60.0, cruise_z=70.0)
    build = build_mission(path, maps=maps, start_alt=60.0, home_amsl=35.0, altitude_frame="amsl")
    items = nav_items(build.plan)
    assert all(it.frame == MAV_FRAME.GLOBAL for it in items)
    assert items[0].alt == pytest.approx(35.0 + 70.0 - 60.0) and items[-1].alt == pytest.approx(35.0 - 60.0)
    assert build.plan.home[2] == 35.0 and not any("AMSL unknown" in w for w in build.report.warnings)
    assert all(leg.ok for leg in build.report.legs)
    rel = build_mission(path, maps=maps, start_alt=60.0)
    assert nav_items(rel.plan)[0].alt == pytest.approx(10.0) and nav_items(rel.plan)[-1].alt == pytest.approx(-60.0)


def test_fence_and_rally(maps: MapSet, path: np.ndarray) -> None:
    build = build_mission(path, maps=maps, settings=DEFAULT.replace(fence_exclusions=3))
    fence, rally = build.plan.fence, build.plan.rally
    assert all(it.mission_type == MISSION_TYPE.FENCE for it in fence)
    inclusion = [it for it in fence if it.command == MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION]
    exclusion = [it for it in fence if it.command == MAV_CMD.NAV_FENCE_POLYGON_VERTEX_EXCLUSION]
    assert len(inclusion) == 4 and all(it.params[0] == 4 for it in fence)
    west, south, east, north = maps.frame.bbox
    assert min(it.lon for it in inclusion) == pytest.approx(west) and max(it.lat for it in inclusion) == pytest.approx(north)
    # the building under the path cannot be fenced off; the far one is; none contains the flown path
    assert 4 <= len(exclusion) <= 8 and len(exclusion) % 4 == 0
    x, y, _ = maps.frame.to_local([it.lat for it in exclusion], [it.lon for it in exclusion])
    boxes = [(x[k:k + 4].min(), x[k:k + 4].max(), y[k:k + 4].min(), y[k:k + 4].max()) for k in range(0, len(x), 4)]
    assert any(b[0] < FAR[0] and b[1] > FAR[1] and b[2] < FAR[2] and b[3] > FAR[3] for b in boxes)
    assert not any(b[0] < LOW[0] and b[1] > LOW[1] for b in boxes)
    w = build.waypoints
    flown = np.vstack([_leg_samples(a, b, 1.0) for a, b in zip(w[:-1], w[1:], strict=True)])
    for x0, x1, y0, y1 in boxes:
        assert not ((flown[:, 0] >= x0) & (flown[:, 0] <= x1) & (flown[:, 1] >= y0) & (flown[:, 1] <= y1)).any()
    assert [it.command for it in rally] == [MAV_CMD.NAV_RALLY_POINT] * 2
    assert all(it.mission_type == MISSION_TYPE.RALLY for it in rally)
    first, last = nav_items(build.plan)[0], nav_items(build.plan)[-1]
    assert (rally[0].lat, rally[0].lon) == (first.lat, first.lon) and (rally[1].lat, rally[1].lon) == (last.lat, last.lon)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("suffix", [".plan", ".waypoints", ".geojson"])
def test_exported_files_read_back_to_the_same_items(maps: MapSet, path: np.ndarray, tmp_path: Path,
                                                    firmware: str, suffix: str) -> None:
    plan = build_mission(path, maps=maps, firmware=firmware, settings=DEFAULT.replace(fence_exclusions=2)).plan
    out = export_mission(plan, tmp_path / f"mission{suffix}")
    back = read_mission_file(out, firmware=firmware)
    assert back.mission == plan.mission and back.home == plan.home
    assert back.wire_items() == plan.wire_items()
    if suffix != ".waypoints":  # WPL holds the mission only
        assert back == plan


def test_legal_ceiling_warning_and_ceiling_error(maps: MapSet) -> None:
    high = city_path(peak=150.0)
    build = build_mission(high, maps=maps)
    assert any("legal limit" in w for w in build.report.warnings) and build.report.max_height > 120
    assert not any("legal limit" in w for w in build_mission(city_path(), maps=maps).report.warnings)
    with pytest.raises(PlanningError, match="ceiling 100 m at lat"):
        build_mission(high, maps=maps, settings=DEFAULT.replace(mission_ceiling=100.0))


def test_px4_feasibility_flags(maps: MapSet, path: np.ndarray) -> None:
    build = build_mission(path, maps=maps, firmware="px4", profile="paper")
    flags = build.report.px4_flags
    # the paper's 1 m/s descent is slower than PX4's default MPC_Z_V_AUTO_DN 1.5 m/s
    assert any("MPC_Z_V_AUTO_DN" in f for f in flags) and not any("take-off" in f for f in flags)
    # the px4 preset is PX4's own defaults: nothing to set
    assert build_mission(path, maps=maps, firmware="px4", profile="px4").report.px4_flags == []
    plan = build.plan
    far_home = (plan.home[0] + 0.02, plan.home[1])  # the vehicle sits ~2.2 km away
    assert any("MIS_DIST_1WP" in f for f in px4_feasibility(plan, home=far_home))
    cut = MissionPlan(mission=plan.mission[1:-1], home=plan.home, firmware="px4")
    flags = px4_feasibility(cut)
    assert any("no take-off" in f for f in flags) and any("no landing" in f for f in flags)
    ardu = build_mission(path, maps=maps, firmware="ardupilot").plan
    assert any("types 2/3" in f for f in px4_feasibility(ardu))


def test_rate_check_catches_a_too_fast_leg(maps: MapSet, path: np.ndarray) -> None:
    plan = build_mission(path, maps=maps, firmware="px4").plan
    # drop every speed change: the steep climb would then be flown at full cruise speed
    fast = MissionPlan(mission=[it for it in plan.mission if it.command != MAV_CMD.DO_CHANGE_SPEED],
                       home=plan.home, firmware="px4", cruise_speed=14.0)
    bad = [leg for leg in check_rate_limits(fast, profile="paper") if not leg.ok]
    assert bad and all(leg.vertical_rate > leg.limit for leg in bad)


def test_rate_check_models_when_each_firmware_applies_do_items() -> None:
    # home, take-off to 10 m, a level leg, then a climbing leg of 100 m horizontally and 20 m up, with one
    # DO_CHANGE_SPEED 8 m/s between the two waypoints
    lat, lon = 48.86, 2.29
    dlat = 100.0 / 111_200.0  # ~100 m north per step
    wp = [MissionItem(seq=0, command=MAV_CMD.NAV_TAKEOFF, params=(0, 0, 0, NAN, lat, lon, 10)),
          MissionItem(seq=1, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, lat + dlat, lon, 10)),
          MissionItem(seq=2, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION, params=(1, 8, -1, 0, 0, 0, 0)),
          MissionItem(seq=3, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, lat + 2 * dlat, lon, 30)),
          MissionItem(seq=4, command=MAV_CMD.NAV_LAND, params=(0, 0, 0, 0, lat + 2 * dlat, lon, 0))]
    slow = VehicleProfile("custom", 20.0, 2.0, 20.0)
    ardu = check_rate_limits(MissionPlan(mission=wp, home=(lat, lon, 0.0), firmware="ardupilot", cruise_speed=20.0),
                             profile=slow)
    px4 = check_rate_limits(MissionPlan(mission=wp, home=(lat, lon, 0.0), firmware="px4", cruise_speed=20.0),
                            profile=slow)
    # ArduPilot starts the DO right when waypoint 1 becomes active: the level leg flies at 8 and so does
    # the climb (1.6 m/s, ok); PX4 runs it after waypoint 1 is reached: the climb at 8 m/s too, same
    assert [leg.ground_speed for leg in ardu[1:3]] == [8.0, 8.0] and all(leg.ok for leg in ardu)
    assert [leg.ground_speed for leg in px4[1:3]] == [20.0, 8.0] and all(leg.ok for leg in px4)
    # move the DO after waypoint 3: ArduPilot applies it to the climb into 3, PX4 only to the landing
    late = [wp[0], wp[1], wp[3], wp[2], wp[4]]
    ardu = check_rate_limits(MissionPlan(mission=late, home=(lat, lon, 0.0), firmware="ardupilot",
                                         cruise_speed=20.0), profile=slow)
    px4 = check_rate_limits(MissionPlan(mission=late, home=(lat, lon, 0.0), firmware="px4", cruise_speed=20.0),
                            profile=slow)
    assert ardu[2].ground_speed == 8.0 and ardu[2].ok
    assert px4[2].ground_speed == 20.0 and not px4[2].ok and px4[2].vertical_rate == pytest.approx(4.0, rel=0.01)
    # an ArduPilot climb rate set above the profile makes the vertical take-off too fast
    fast = [wp[0], MissionItem(seq=1, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION,
                               params=(2, 5, -1, 0, 0, 0, 0))] + wp[1:]
    legs = check_rate_limits(MissionPlan(mission=fast, home=(lat, lon, 0.0), firmware="ardupilot"), profile=slow)
    assert legs[0].kind == "takeoff" and legs[0].vertical_rate == 5.0 and not legs[0].ok


# --- bad input -----------------------------------------------------------------------------------

def test_unreducible_path_says_where(maps: MapSet) -> None:
    around = city_path(cruise_z=55.0)  # at 55 m around the 80 m tower: fine
    straight = equidistant(np.array([[60, 60, 0], [60, 60, 55], [380, 340, 55], [380, 340, 0]], dtype=float))
    assert build_mission(around, maps=maps).report.waypoint_count > 2
    with pytest.raises(PlanningError, match=r"25\.0 m inside a building \(height map 80\.0 m\) outside the vertical "
                                           r".* at lat 48\.\d+, lon 2\.\d+, z 55\.0 m"):
        build_mission(straight, maps=maps)


def _over_tower(z: float) -> np.ndarray:
    return equidistant(np.array([[60, 200, 0], [60, 200, 50], [140, 200, z], [300, 200, z], [380, 200, 60],
                                 [380, 200, 0]], dtype=float))


def test_grazing_path_is_lifted_within_tolerance(maps: MapSet) -> None:
    # 0.4 m inside the 80 m tower (a planner sample between two of its checks): raised, not refused
    build = build_mission(_over_tower(79.6), maps=maps)
    assert any("raised by up to 0.40 m" in w for w in build.report.warnings)
    w = build.waypoints
    for a, b in zip(w[1:-2], w[2:-1], strict=True):
        s = _leg_samples(a, b, 0.1)
        assert (s[:, 2] >= maps.height.sample(s) - 1e-9).all()
    assert build.report.max_deviation <= DEFAULT.waypoint_tolerance
    with pytest.raises(PlanningError, match=r"3\.0 m inside a building \(height map 80\.0 m\)"):
        build_mission(_over_tower(77.0), maps=maps)


def test_path_below_min_height_outside_vertical_legs(maps: MapSet) -> None:
    low = equidistant(np.array([[60, 60, 0], [60, 60, 50], [300, 60, 50], [320, 60, 40], [380, 60, 50],
                                [380, 340, 50], [380, 340, 0]], dtype=float))
    with pytest.raises(PlanningError, match="below the minimum flight height 50 m outside the vertical"):
        build_mission(low, maps=maps)


def test_bad_profiles() -> None:
    with pytest.raises(InputError, match="climb_rate must be a positive"):
        vehicle_profile("paper", climb_rate=0.0)
    with pytest.raises(InputError, match="descent_rate"):
        VehicleProfile("custom", 5.0, 2.0, -1.0)
    with pytest.raises(InputError, match="cruise_speed"):
        vehicle_profile("px4", cruise_speed=float("nan"))
    with pytest.raises(InputError, match="unknown vehicle profile 'dji'; presets are paper, arducopter, px4"):
        vehicle_profile("dji")
    assert vehicle_profile("arducopter", descent_rate=0.8) == VehicleProfile("arducopter+custom", 10.0, 2.5, 0.8)


def test_bad_build_arguments(maps: MapSet, path: np.ndarray) -> None:
    with pytest.raises(InputError, match="unknown vehicle profile"):
        build_mission(path, maps=maps, profile="fast")
    with pytest.raises(InputError, match="positive"):
        build_mission(path, maps=maps, profile=vehicle_profile("paper", descent_rate=-2))
    with pytest.raises(InputError, match="home_amsl"):
        build_mission(path, maps=maps, altitude_frame="amsl")
    with pytest.raises(InputError, match="vehicle"):
        build_mission(path, maps=maps, vehicle="plane")
    with pytest.raises(InputError, match="firmware"):
        build_mission(path, maps=maps, firmware="inav")
    with pytest.raises(InputError, match="outside the box"):
        build_mission(path + [1000.0, 0.0, 0.0], maps=maps)
    with pytest.raises(InputError, match="shape"):
        build_mission(path[:, :2], maps=maps)
    with pytest.raises(InputError, match="start altitude"):
        build_mission(path, maps=maps, start_alt=20.0)


def test_start_inside_a_building(maps: MapSet) -> None:
    inside = city_path(start=(220.0, 200.0))  # the 80 m tower, but start_alt 0
    with pytest.raises(PlanningError, match="start is inside a building"):
        build_mission(inside, maps=maps)


# --- found by mutation testing (benchmarks/mutation.py) ---------------------------------------------

@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (2, 3), elements=st.floats(-60, 60)), st.sampled_from([0.5, 2.0, 7.0]),
       st.tuples(st.sampled_from([1.0, 4.0]), st.sampled_from([1.0, 5.0])))
def test_leg_samples_are_dense_and_catch_every_grid_line(ends, spacing, resolution):
    from missionplanner.mission.builder import leg_samples

    a, b = ends
    s = leg_samples(a, b, spacing=spacing, resolution=resolution)[0]
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-6:                   # (nearly) a point: every sample is (nearly) that point
        np.testing.assert_allclose(s, np.broadcast_to(a, s.shape), atol=2e-6)
        return
    # on the segment, both ends included
    t = (s - a) @ d / length ** 2
    np.testing.assert_allclose(a + t[:, None] * d, s, atol=1e-9)
    assert t.min() == pytest.approx(0.0, abs=1e-12) and t.max() == pytest.approx(1.0, abs=1e-12)
    # no gap longer than the spacing (midpoints halve it)
    gaps = np.diff(np.sort(t)) * length
    assert gaps.max(initial=0.0) <= spacing / 2 + 1e-9
    # every grid line of the 2-D maps strictly between the ends is a sample (a roof edge is not missed)
    for axis, res in zip((0, 1), resolution, strict=True):
        lo, hi = sorted((a[axis], b[axis]))
        for k in range(int(np.floor(lo / res)) + 1, int(np.ceil(hi / res))):
            assert np.any(np.isclose(s[:, axis], k * res, atol=1e-9)), (axis, k * res)


@pytest.mark.parametrize("margin", [0.0, 3.0])
def test_exclusion_boxes_are_footprints_grown_by_the_margin(maps: MapSet, margin: float) -> None:
    # a straight cruise over LOW with no waypoint above it: the leg between the waypoints crosses
    # it, so it cannot be fenced off; TOWER and FAR can, each as its node-centred cells plus margin
    y = 120.0
    cruise = np.array([[60.0, y, 60.0], [380.0, y, 60.0]])
    line = equidistant(np.vstack([[60.0, y, 0.0], cruise, [380.0, y, 0.0]]))
    build = build_mission(line, maps=maps, settings=DEFAULT.replace(fence_exclusions=3,
                                                                    fence_exclusion_margin=margin))
    assert not any(LOW[0] <= w[0] <= LOW[1] and LOW[2] <= w[1] <= LOW[3] for w in build.waypoints)
    exclusion = [it for it in build.plan.fence if it.command == MAV_CMD.NAV_FENCE_POLYGON_VERTEX_EXCLUSION]
    x, yy, _ = maps.frame.to_local([it.lat for it in exclusion], [it.lon for it in exclusion])
    boxes = sorted((round(float(x[k:k + 4].min()), 3), round(float(yy[k:k + 4].min()), 3),
                    round(float(x[k:k + 4].max()), 3), round(float(yy[k:k + 4].max()), 3))
                   for k in range(0, len(x), 4))
    half = 2.0   # half a 4 m cell: the footprint's outer nodes cover their cells
    want = sorted((x0 - half - margin, y0 - half - margin, x1 + half + margin, y1 + half + margin)
                  for x0, x1, y0, y1, _ in (TOWER, FAR))
    np.testing.assert_allclose(boxes, want, atol=1e-3)


def test_rate_legs_chain_from_home_and_px4_applies_a_leading_speed_item() -> None:
    lat, lon = 48.86, 2.29
    dlat = 100.0 / 111_200.0
    # a DO_CHANGE_SPEED before the first NAV item: PX4 runs it before that item, so every leg flies at 6
    wp = [MissionItem(seq=0, command=MAV_CMD.DO_CHANGE_SPEED, frame=MAV_FRAME.MISSION, params=(1, 6, -1, 0, 0, 0, 0)),
          MissionItem(seq=1, command=MAV_CMD.NAV_TAKEOFF, params=(0, 0, 0, NAN, lat, lon, 10)),
          MissionItem(seq=2, command=MAV_CMD.NAV_WAYPOINT, params=(0, 0, 0, NAN, lat + dlat, lon, 20)),
          MissionItem(seq=3, command=MAV_CMD.NAV_LAND, params=(0, 0, 0, 0, lat + dlat, lon, 0))]
    legs = check_rate_limits(MissionPlan(mission=wp, home=(lat, lon, 0.0), firmware="px4", cruise_speed=20.0),
                             profile="paper")
    # the first leg starts at home (seq −1); each next one where the last ended
    assert [(leg.start_seq, leg.end_seq) for leg in legs] == [(-1, 1), (1, 2), (2, 3)]
    assert legs[1].ground_speed == 6.0
    assert legs[1].vertical_rate == pytest.approx(6.0 * 10 / legs[1].horizontal)


def test_a_two_point_path_is_valid_input(maps: MapSet) -> None:
    # K ≥ 2 points is the documented input: a two-point path may not be flyable, but it is not refused as input
    two = np.array([[60.0, 60.0, 0.0], [60.0, 60.0, 60.0]])
    try:
        build_mission(two, maps=maps)
    except PlanningError:
        pass
    with pytest.raises(InputError):
        build_mission(two[:1], maps=maps)


@pytest.mark.parametrize("axis", [0, 1])
def test_a_path_leaving_the_box_on_either_axis_is_refused(maps: MapSet, axis: int) -> None:
    p = city_path()
    p[len(p) // 2, axis] = maps.frame.size[axis] + 5.0      # one point beyond the far edge
    with pytest.raises(InputError):
        build_mission(p, maps=maps)
    p[len(p) // 2, axis] = -5.0
    with pytest.raises(InputError):
        build_mission(p, maps=maps)


def test_a_leg_exactly_at_the_slowest_allowed_speed_is_flown_as_is(maps: MapSet) -> None:
    # 5.075 m across and 9.99 m up: with the paper's 2 m/s climb the leg may be flown at 1.005 m/s,
    # 1.00 at the wire's cm/s resolution, which is exactly the slowest leg speed allowed here: the leg
    # stays one leg (slowed), where "too steep" would need a corner 4.5 m off the path and fail
    x0, y0 = 60.0, 60.0
    path = np.array([[x0, y0, 0.0], [x0, y0, 60.0], [x0 + 5.075, y0, 69.99], [x0 + 5.075, y0, 0.0]])
    build = build_mission(path, maps=maps, settings=DEFAULT.replace(min_leg_speed=1.0))
    assert build.report.split_legs == 0
    cruise = [leg for leg in build.report.legs if leg.kind == "cruise"]
    assert len(cruise) == 1 and cruise[0].ground_speed == pytest.approx(1.0) and cruise[0].ok
    # the take-off column ends where the path leaves it, 60 m: its minimum climb counts from the ground
    assert nav_items(build.plan)[0].alt == pytest.approx(60.0)


def test_a_mission_item_needs_seven_params() -> None:
    # bad input, reported as the project's InputError; still a ValueError for callers that catch that
    with pytest.raises(InputError, match="mission item 3: need 7 params, got 6") as err:
        MissionItem(seq=3, command=MAV_CMD.NAV_WAYPOINT, params=(0.0,) * 6)
    assert isinstance(err.value, ValueError)
