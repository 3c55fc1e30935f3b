"""The vehicle-facing API (`ground_station.upload`, `download`, `verify`) against the simulated vehicles,
in-process on a virtual clock; the ``ground-station`` command's use of it is in test_ground_station_cli.py."""

from __future__ import annotations

import math

import pytest

import ground_station
import ground_station.transfer
from ground_station.link import FaultyLink, VirtualClock, memory_pair
from ground_station.protocol import HeartbeatTimeout, VerifyError
from ground_station.transfer import mission_types, open_client
from ground_station.vehicle import SimVehicle
from missionplanner.errors import DataError, InputError
from missionplanner.mission.files import read_mission_file, write_plan_file, write_waypoints_file
from missionplanner.mission.items import MissionItem, MissionPlan
from missionplanner.settings import DEFAULT

HOME = (47.397742, 8.545594, 488.0)
NAN = math.nan


def the_plan(n: int = 6) -> MissionPlan:
    items = [MissionItem(seq=0, command=22, params=(0, 0, 0, NAN, 0, 0, 30))]
    items += [MissionItem(seq=k, command=16, params=(0, 0, 0, NAN, HOME[0] + k * 1e-4, HOME[1], 30 + k))
              for k in range(1, n - 1)]
    items.append(MissionItem(seq=n - 1, command=21, params=(0, 0, 0, NAN, 0, 0, 0)))
    rally = [MissionItem(seq=0, command=5100, frame=3, mission_type=2, params=(0, 0, 0, 0, HOME[0], HOME[1], 20))]
    return MissionPlan(mission=items, rally=rally, home=HOME)


@pytest.fixture(params=["ardupilot", "px4"])
def pair(request):
    gcs_end, vehicle_end = memory_pair(clock=VirtualClock(), latency=DEFAULT.link_latency)
    with SimVehicle(vehicle_end, firmware=request.param, home=HOME, log=False) as vehicle:
        yield gcs_end, vehicle


def test_the_package_exports_the_api():
    assert ground_station.upload is ground_station.transfer.upload
    assert set(ground_station.__all__) == {"upload", "download", "verify"}


def test_upload_sends_every_part_numbered_for_the_firmware_and_verifies(pair, tmp_path):
    link, vehicle = pair
    ardu = vehicle.firmware == "ardupilot"
    result = ground_station.upload(write_plan_file(the_plan(), tmp_path / "m.plan"), connect=link, verify=True)
    assert result.verified and not result.started and result.vehicle["firmware"] == vehicle.firmware
    assert {t: r.count for t, r in result.transfers.items()} == {0: 6 + ardu, 2: 1}
    assert len(vehicle.stored(0)) == 6 + ardu and len(vehicle.stored(2)) == 1
    assert result.summary.startswith(f"uploaded mission {6 + ardu}, rally 1 to {vehicle.firmware} in ")
    doc = result.as_dict()
    assert doc["file"].endswith("m.plan") and [t["mission_type_name"] for t in doc["transfers"]] == ["mission", "rally"]
    # the caller's link stays open: the same link serves the next call
    assert ground_station.verify(the_plan(), connect=link, mission_type="rally").keys() == {2}


def test_upload_of_one_type_leaves_the_others(pair):
    link, vehicle = pair
    result = ground_station.upload(the_plan(), connect=link, mission_type="rally")
    assert list(result.transfers) == [2] and result.file is None
    assert len(vehicle.stored(0)) == (vehicle.firmware == "ardupilot")  # ArduPilot's mission always holds home
    assert len(vehicle.stored(2)) == 1


def test_verify_names_the_differences(pair):
    link, _ = pair
    ground_station.upload(the_plan(), connect=link)
    moved = the_plan()
    moved.mission[2] = MissionItem(seq=2, command=16, params=(0, 0, 0, NAN, HOME[0] + 0.01, HOME[1], 32))
    with pytest.raises(VerifyError) as err:
        ground_station.verify(moved, connect=link, mission_type="mission")
    assert len(err.value.differences) == 1 and " x " in f" {err.value.differences[0]} "


def test_download_writes_what_the_vehicle_holds(pair, tmp_path):
    link, vehicle = pair
    ground_station.upload(the_plan(), connect=link)
    got = ground_station.download(tmp_path / "back.plan", connect=link)
    assert [i.command for i in got.plan.mission] == [22, 16, 16, 16, 16, 21] and len(got.plan.rally) == 1
    assert got.plan.home is not None and got.file == str(tmp_path / "back.plan")
    where = [(i.command, i.lat, i.lon, i.alt) for i in got.plan.mission]
    assert [(i.command, i.lat, i.lon, i.alt) for i in read_mission_file(tmp_path / "back.plan").mission] == where
    doc = got.as_dict()
    assert (doc["mission"], doc["fence"], doc["rally"]) == (6, 0, 1)
    # a .waypoints file holds only the mission, so only the mission is downloaded
    only = ground_station.download(tmp_path / "back.waypoints", connect=link)
    assert only.plan.rally == [] and len(only.plan.mission) == 6
    assert ground_station.download(connect=link, mission_type="rally").plan.mission == []


def test_upload_over_a_lossy_link_verifies():
    gcs_end, vehicle_end = memory_pair(clock=VirtualClock(), latency=DEFAULT.link_latency)
    lossy = FaultyLink(vehicle_end, drop=0.2, duplicate=0.1, reorder=0.1, seed=3)
    with SimVehicle(lossy, firmware="px4", home=HOME, log=False):
        result = ground_station.upload(the_plan(30), connect=gcs_end, verify=True)
    assert result.verified and result.transfers[0].count == 30


@pytest.mark.parametrize("kwargs, message", [
    ({"mission_type": "geofence"}, "use mission, fence, rally or all"),
    ({"mission_type": "fence"}, "no fence items to upload"),
])
def test_bad_upload_arguments_fail_before_any_link_opens(kwargs, message):
    # the connection string would fail (exit 10) if it were opened
    with pytest.raises(InputError, match=message):
        ground_station.upload(the_plan(), connect="udpout:127.0.0.1:99999", **kwargs)


def test_bad_files_fail_before_any_link_opens(tmp_path):
    with pytest.raises(InputError, match="upload takes a .plan or .waypoints"):
        ground_station.upload(tmp_path / "m.kml", connect="udpout:127.0.0.1:99999")
    with pytest.raises(InputError, match="unknown mission file type"):
        ground_station.download(tmp_path / "m.kmz", connect="udpout:127.0.0.1:99999")
    with pytest.raises(InputError, match="does not exist"):
        ground_station.download(tmp_path / "no" / "m.plan", connect="udpout:127.0.0.1:99999")
    with pytest.raises(InputError, match="use mission, fence, rally or all"):
        ground_station.download(connect="udpout:127.0.0.1:99999", mission_type="everything")
    # a waypoint without a latitude would go to 0°N: the file is corrupt, nothing is sent
    bad = the_plan()
    bad.mission[1] = MissionItem(seq=1, command=16, params=(0, 0, 0, NAN, NAN, HOME[1], 31))
    path = write_waypoints_file(bad, tmp_path / "bad.waypoints")
    with pytest.raises(DataError, match="mission item 2 .*latitude is missing"):
        ground_station.upload(path, connect="udpout:127.0.0.1:99999")


def test_no_heartbeat_times_out_and_the_callers_link_stays_open():
    gcs_end, vehicle_end = memory_pair(clock=VirtualClock())
    with pytest.raises(HeartbeatTimeout), open_client(gcs_end, settings=DEFAULT.replace(heartbeat_timeout=0.5)):
        pass
    # the caller's link is the caller's to close: once a vehicle answers, the same link uploads
    with SimVehicle(vehicle_end, firmware="px4", home=HOME, log=False):
        assert ground_station.upload(the_plan(), connect=gcs_end, mission_type="mission").transfers[0].count == 6
    assert mission_types("all") == [0, 1, 2] and mission_types("fence") == [1]
