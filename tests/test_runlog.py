"""MCAP run and flight logs: schemas validate, any reader can seek, missions round-trip, damage is
reported with what survived."""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from schema_check import iter_schema_violations

from missionplanner import runlog
from missionplanner.errors import DataError, InputError
from missionplanner.geo import LocalFrame
from missionplanner.grids import GridMap, GridSpec, MapSet
from missionplanner.mission.items import MAV_CMD, MAV_FRAME, MISSION_TYPE, MissionItem, MissionPlan
from missionplanner.runlog import (
    SCHEMAS,
    TOPICS,
    FlightLogWriter,
    RunLogError,
    RunLogWriter,
    encoding,
    foxglove,
    mission_plan_from_log,
    read_flight_log,
    read_run_log,
)
from missionplanner.runlog.writer import blas_kernels
from missionplanner.settings import DEFAULT

NAN = math.nan
T0 = 1_800_000_000.0


def _frame() -> LocalFrame:
    return LocalFrame.from_bbox(west=24.935, south=60.164, east=24.953, north=60.179, top=300.0)


def _maps(frame: LocalFrame) -> MapSet:
    spec = GridSpec.from_size(size=(100.0, 80.0, 60.0), resolution=(20.0, 20.0, 20.0))
    rng = np.random.default_rng(3)
    objectives = {name: GridMap(name, spec, rng.random(spec.shape)) for name in ("risk", "radio", "energy", "noise")}
    height = GridMap("height", spec, rng.random(spec.shape[:2]) * 30)
    obstacle = GridMap("obstacle", spec, np.zeros(spec.shape[:2]))
    buildings = np.zeros(spec.shape[:2], dtype=bool)
    buildings[1:3, 1:3] = True
    return MapSet(frame=frame, spec=spec, objectives=objectives, height=height, obstacle=obstacle,
                  buildings=buildings, min_flight_height=50.0, metadata={"source": "synthetic", "hash": "abc"})


def _plan() -> MissionPlan:
    wp = MAV_CMD.NAV_WAYPOINT
    mission = [MissionItem(0, MAV_CMD.NAV_TAKEOFF, (0, 0, 0, NAN, 60.1650001, 24.9400002, 50.0)),
               MissionItem(1, MAV_CMD.DO_CHANGE_SPEED, (2, 2.5, -1, 0, 0, 0, 0), frame=MAV_FRAME.MISSION),
               MissionItem(2, wp, (0, 0, 0, NAN, 60.1701234567, 24.9451234567, 60.25)),
               MissionItem(3, wp, (0, 0, 0, NAN, 60.1745, 24.9499, 55.0)),
               MissionItem(4, MAV_CMD.NAV_LAND, (0, 0, 0, NAN, 60.175, 24.95, 0.0))]
    fence = [MissionItem(k, MAV_CMD.NAV_FENCE_POLYGON_VERTEX_INCLUSION, (4, 0, 0, 0, lat, lon, 0),
                         frame=MAV_FRAME.GLOBAL, mission_type=MISSION_TYPE.FENCE)
             for k, (lat, lon) in enumerate([(60.164, 24.935), (60.164, 24.953), (60.179, 24.953), (60.179, 24.935)])]
    rally = [MissionItem(0, MAV_CMD.NAV_RALLY_POINT, (0, 0, 0, 0, 60.165, 24.94, 30), mission_type=MISSION_TYPE.RALLY)]
    return MissionPlan(mission=mission, fence=fence, rally=rally, home=(60.165, 24.94, 12.5), firmware="ardupilot")


CITY = {"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {"kind": "building", "height": 31.5},
     "geometry": {"type": "Polygon", "coordinates": [[[24.94, 60.17], [24.941, 60.17], [24.941, 60.171], [24.94, 60.17]]]}},
    {"type": "Feature", "properties": {"kind": "street", "class": "primary"},
     "geometry": {"type": "LineString", "coordinates": [[24.936, 60.165], [24.95, 60.178]]}},
    {"type": "Feature", "properties": {"kind": "water"},
     "geometry": {"type": "Polygon", "coordinates": [[[24.936, 60.165], [24.937, 60.165], [24.937, 60.166],
                                                     [24.936, 60.165]]]}}]}


def _write_full_log(path: Path) -> tuple[MissionPlan, dict]:
    frame = _frame()
    rng = np.random.default_rng(7)
    n_members, n_p = 12, 9
    cps = rng.random((n_members, n_p, 3)) * [900, 1600, 200]
    paths = [rng.random((400 + 10 * k, 3)) * [900, 1600, 200] for k in range(n_members)]
    F = rng.random((n_members, 4)) * [1e3, 50, 2e4, 5]
    G = -rng.random((n_members, 3))
    feasible = np.ones(n_members, dtype=bool)
    feasible[5] = False
    plan = _plan()
    generations = []
    with RunLogWriter(path) as log:
        log.log_settings(DEFAULT, city="helsinki", start=(60.165, 24.94), goal=(60.175, 24.95, 10.0),
                         algorithm="nsga3", seed=1, bbox=(24.935, 60.164, 24.953, 60.179), name="demo",
                         select="knee", t=T0)
        log.log_maps(_maps(frame), t=T0 + 1)
        log.log_city(CITY, t=T0 + 1)
        log.log_seeds({"risk": cps[0], "noise": cps[1]}, t=T0 + 2)
        for g in range(40):
            generations.append(rng.random((100, 4)) * 1e3)
            log.log_generation(g, 100 * (g + 1), generations[-1], n_feasible=g, niched=g < 5,
                               t=T0 + 3 + g * 0.01)
        log.log_pareto(control_points=cps, paths=paths, F=F, G=G, feasible=feasible, n_p=n_p, t=T0 + 4)
        log.log_selection(method="weights", index=3, weights={"risk": 2.0}, t=T0 + 5)
        log.log_mission(plan, t=T0 + 6)
        for k in range(60):
            frame_bytes = bytes([0xFD, 9, 0, 0, k, 255, 190, 44, 0, 0]) + bytes(range(11))
            log.log_mavlink(frame_bytes, "tx" if k % 2 else "rx", T0 + 7 + k * 0.001)
    return plan, {"F": F, "paths": paths, "cps": cps, "feasible": feasible, "generations": generations}


@pytest.fixture(scope="module")
def full_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, MissionPlan, dict]:
    path = tmp_path_factory.mktemp("runlog") / "run.mcap"
    plan, data = _write_full_log(path)
    return path, plan, data


def test_every_message_validates_against_its_channel_schema(full_log):
    path, _, _ = full_log
    seen: dict[str, int] = {}
    validators: dict[int, jsonschema.protocols.Validator] = {}
    with open(path, "rb") as f:  # the library's own reader, no code of ours
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            assert schema is not None and schema.encoding == "jsonschema"
            assert schema.name == TOPICS[channel.topic]
            if schema.id not in validators:
                body = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(body)
                cls.check_schema(body)
                validators[schema.id] = cls(body)
            obj = json.loads(message.data)
            validators[schema.id].validate(obj)
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    expected = {"/run/settings", "/run/maps", "/run/seeds", "/run/generations", "/run/pareto", "/run/selection",
                "/run/mission", "/run/status", "/mavlink", "/geo/endpoints", "/geo/waypoints", "/geo/pareto",
                "/geo/chosen", "/geo/mission", "/geo/fence", "/geo/city", "/scene/paths", "/tf"}
    assert expected <= set(seen)
    assert seen["/run/generations"] == 40 and seen["/mavlink"] == 60 and seen["/geo/endpoints"] == 2
    assert list(iter_schema_violations(path)) == []


def test_schemas_reject_wrong_messages():
    fix = jsonschema.Draft202012Validator(SCHEMAS["foxglove.LocationFix"])
    assert not fix.is_valid({"latitude": "60", "longitude": 24.0})
    assert not fix.is_valid({"latitude": 60.0, "position_covariance": [0.0] * 8})
    mission = jsonschema.Draft202012Validator(SCHEMAS["missionplanner.Mission"])
    assert not mission.is_valid({"firmware": "ardupilot", "vehicle": "copter", "home": None, "mission": [{}],
                                 "fence": [], "rally": []})


def test_summary_and_indexes_let_any_reader_seek(full_log):
    path, _, _ = full_log
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics.message_count > 100
        assert len(summary.chunk_indexes) >= 2  # chunked
        assert all(ci.message_index_length > 0 for ci in summary.chunk_indexes)  # message indexes
        assert {c.topic for c in summary.channels.values()} >= {"/run/mission", "/run/pareto"}
        # seek straight to one topic and time window
        got = list(reader.iter_messages(topics=["/run/selection"]))
        assert len(got) == 1 and json.loads(got[0][2].data)["index"] == 3
        gens = list(reader.iter_messages(topics=["/run/generations"], starting_at=int((T0 + 3.1) * 1e9)))
        assert [json.loads(m.data)["generation"] for _, _, m in gens] == list(range(10, 40))
        meta = list(reader.iter_metadata())
        assert meta[0].name == "missionplanner" and meta[0].metadata["kind"] == "run"


def test_chunks_are_lz4_compressed_and_the_library_reads_them(full_log):
    # LZ4 is the choice for speed (the package docstring): the chunks say so, and mcap's own seeking
    # reader decompresses every one of them
    path, _, _ = full_log
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {ci.compression for ci in summary.chunk_indexes} == {"lz4"}
        assert all(ci.compressed_size < ci.uncompressed_size for ci in summary.chunk_indexes)
        assert sum(1 for _ in reader.iter_messages()) == summary.statistics.message_count


def test_foxglove_messages_have_foxglove_fields(full_log):
    path, plan, data = full_log
    with open(path, "rb") as f:
        msgs = {}
        for _, channel, message in make_reader(f).iter_messages():
            msgs.setdefault(channel.topic, []).append(json.loads(message.data))
    start = msgs["/geo/endpoints"][0]
    assert set(start) == {"timestamp", "frame_id", "latitude", "longitude", "altitude", "position_covariance",
                          "position_covariance_type"}
    assert start["frame_id"] == "start" and start["latitude"] == 60.165 and start["timestamp"]["sec"] == int(T0)
    chosen = json.loads(msgs["/geo/chosen"][0]["geojson"])
    line = chosen["features"][0]["geometry"]
    assert line["type"] == "LineString" and len(line["coordinates"]) == len(data["paths"][3])
    lon, lat, z = line["coordinates"][0]
    x, y, _ = _frame().to_local(lat, lon)
    assert np.allclose([x, y, z], data["paths"][3][0], atol=0.01)
    pareto = json.loads(msgs["/geo/pareto"][0]["geojson"])
    assert len(pareto["features"]) == 12
    fence = json.loads(msgs["/geo/fence"][0]["geojson"])
    assert fence["features"][0]["geometry"]["type"] == "Polygon"
    assert len(fence["features"][0]["geometry"]["coordinates"][0]) == 5
    scene = [e for m in msgs["/scene/paths"] for e in m["entities"]]
    chosen_entity = next(e for e in scene if e["id"] == "chosen")
    assert chosen_entity["frame_id"] == "local" and chosen_entity["lines"][0]["type"] == 0  # LINE_STRIP
    tf = msgs["/tf"][0]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "local")
    waypoints = msgs["/geo/waypoints"]
    assert len(waypoints) == 4  # takeoff, 2 waypoints, land; DO_CHANGE_SPEED has no position
    assert waypoints[1]["altitude"] == pytest.approx(60.25 + 12.5)


def test_the_logged_blas_kernels_follow_openblas_coretype():
    # OpenBLAS's kernels per CPU family are why one seed gives other bits on another machine (README,
    # "Reproducibility"): the log must name the family that ran, also when the user forced one
    if not (blas_kernels() or "").startswith("openblas ") or platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip(f"needs numpy on OpenBLAS on x86-64 (here: {blas_kernels()}, {platform.machine()})")
    code = "import numpy; from missionplanner.runlog.writer import blas_kernels; print(blas_kernels())"
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "OPENBLAS_CORETYPE": "Haswell"},
                         capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "openblas" and out[-1] == "Haswell", out


def test_read_back_equals_what_was_logged(full_log):
    path, plan, data = full_log
    log = read_run_log(path)
    assert log.mission == plan  # NaN params, fence, rally, home, firmware survive
    assert mission_plan_from_log(path) == plan
    assert log.mission.wire_items(0)[1].x_int == 601650001
    assert log.scenario["city"] == "helsinki" and log.scenario["start"] == [60.165, 24.94, 0.0]
    assert log.scenario["select"] == "knee" and log.scenario["name"] == "demo"
    assert log.settings["min_flight_height"] == DEFAULT.min_flight_height
    with open(path, "rb") as f:
        raw = json.loads(next(iter(make_reader(f).iter_messages(topics=["/run/settings"])))[2].data)
    assert raw["versions"]["pymoo"] and raw["versions"]["python"].count(".") == 2
    # whatever BLAS numpy loaded: OpenBLAS in the locked wheels for Linux x86-64, Accelerate on macOS arm64
    assert raw["versions"]["blas"] == blas_kernels() and raw["versions"]["blas"]
    if sys.platform == "linux" and platform.machine() == "x86_64":
        assert raw["versions"]["blas"].startswith("openblas ")
    assert log.settings["resolution"] == list(DEFAULT.resolution)
    assert log.maps["counts"]["building_cells"] == 4 and log.maps["spec"]["shape"] == [6, 5, 4]
    assert [s["name"] for s in log.seeds] == ["risk", "noise"]
    assert len(log.generations) == 40 and log.generations[-1]["evaluations"] == 4000
    for g, (entry, F) in enumerate(zip(log.generations, data["generations"], strict=True)):
        assert (entry["generation"], entry["evaluations"], entry["n_feasible"], entry["niched"]) == (
            g, 100 * (g + 1), g, g < 5)
        np.testing.assert_allclose(entry["F"], F, rtol=5e-6)  # logged to 6 significant digits
    assert log.selection == {**log.selection, "method": "weights", "index": 3, "weights": {"risk": 2.0}}
    assert log.chosen_index == 3
    assert list(log.chosen_objectives.values()) == pytest.approx(data["F"][3].tolist(), rel=1e-12)
    assert np.allclose(log.chosen_path, data["paths"][3], atol=5e-4)
    assert log.pareto["feasible"] == data["feasible"].tolist()
    assert np.allclose(log.pareto["control_points"], data["cps"], atol=5e-5)
    assert len(log.mavlink) == 60 and log.mavlink[0].direction == "rx" and log.mavlink[1].direction == "tx"
    assert log.mavlink[0].msg == "MISSION_COUNT" and log.mavlink[0].msgid == 44 and len(log.mavlink[0].data) == 21
    assert log.mavlink[5].t == pytest.approx(T0 + 7.005)
    assert log.status["status"] == "ok" and log.track is None


def test_generation_values_are_compact(tmp_path):
    path = tmp_path / "g.mcap"
    with RunLogWriter(path) as log:
        log.log_generation(0, 100, [[1.234567891, 12345.678912, 1e-9 / 3, np.nan]])
    gen = read_run_log(path).generations[0]
    assert gen["F"] == [[1.23457, 12345.7, 3.33333e-10, None]]


def test_default_path_is_timestamped_under_sim_logs(tmp_path):
    from datetime import UTC, datetime
    p = runlog.default_run_log_path("soma to/embarcadero", now=datetime(2026, 1, 2, 3, 4, 5, 6000, tzinfo=UTC))
    assert p == Path("sim_logs/runs/20260102T030405006Z_soma-to-embarcadero.mcap")
    with RunLogWriter(scenario="x", root=tmp_path / "runs") as log:
        log.log_selection(method="index", index=0)
    (written,) = (tmp_path / "runs").glob("*_x.mcap")
    assert read_run_log(written).selection["method"] == "index"


def test_unfinished_writer_leaves_no_file_under_the_final_name(tmp_path):
    path = tmp_path / "crash.mcap"
    log = RunLogWriter(path)
    log.log_selection(method="knee", index=1)
    assert not path.exists() and (tmp_path / "crash.mcap.part").exists()
    log.close()
    assert path.exists() and not (tmp_path / "crash.mcap.part").exists()


def test_failed_run_is_logged_as_failed(tmp_path):
    path = tmp_path / "failed.mcap"
    with pytest.raises(RuntimeError), RunLogWriter(path) as log:
        log.log_selection(method="knee", index=0)
        raise RuntimeError("planner blew up")
    log = read_run_log(path)
    assert log.status["status"] == "failed" and "planner blew up" in log.status["error"]
    assert log.selection["index"] == 0 and log.mission is None


def _flip_middle(data: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(data)
    at = int(rng.integers(len(b) // 4, 3 * len(b) // 4))
    for k in range(8):
        b[at + k] ^= 0xFF
    return bytes(b)


def test_corrupt_file_raises_clear_error_with_what_was_recovered(full_log, tmp_path):
    path, _, _ = full_log
    data = path.read_bytes()
    rng = np.random.default_rng(11)
    for trial in range(8):
        bad = tmp_path / f"corrupt{trial}.mcap"
        bad.write_bytes(_flip_middle(data, rng))
        with pytest.raises(RunLogError) as info:
            read_run_log(bad)
        err = info.value
        assert isinstance(err, DataError) and err.exit_code == DataError.exit_code
        text = str(err)
        assert str(bad) in text and "corrupt" in text and "Recovered" in text and "Lost:" in text
        assert 0 < sum(err.counts.values()) < sum(read_run_log(path).topics.values())
        assert err.recovered is not None and err.recovered.topics == err.counts
        # the settings sit in the first chunk, before the damage in the middle
        assert err.recovered.scenario.get("city") == "helsinki"


def test_truncated_file_raises_clear_error(full_log, tmp_path):
    path, _, _ = full_log
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 3):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(RunLogError, match="truncated") as info:
            read_run_log(bad)
        assert info.value.recovered.scenario["city"] == "helsinki"
    short = tmp_path / "short.mcap"
    short.write_bytes(data[:5])
    with pytest.raises(RunLogError, match="Recovered 0 messages: nothing"):
        read_run_log(short)


def test_not_a_log_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such log file"):
        read_run_log(tmp_path / "absent.mcap")
    text = tmp_path / "text.mcap"
    text.write_text("hello, I am not an MCAP file " * 10)
    with pytest.raises(DataError, match="not an MCAP file"):
        read_run_log(text)
    with pytest.raises(DataError, match="holds no mission"):
        p = tmp_path / "nomission.mcap"
        with RunLogWriter(p) as log:
            log.log_selection(method="knee", index=0)
        mission_plan_from_log(p)


def test_malformed_message_on_a_known_topic_is_a_data_error(tmp_path):
    path = tmp_path / "bad.mcap"
    with RunLogWriter(path) as log:
        log.write("/run/mission", "missionplanner.Mission", {"firmware": "px4"})
    with pytest.raises(DataError, match="/run/mission is malformed"):
        read_run_log(path)


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(InputError, match="must end in .mcap"):
        RunLogWriter(tmp_path / "x.log")
    with RunLogWriter(tmp_path / "w.mcap") as log:
        with pytest.raises(InputError, match="carries missionplanner.Mission"):
            log.write("/run/mission", "foxglove.GeoJSON", {"geojson": "{}"})
        with pytest.raises(InputError, match="unknown schema"):
            log.write("/custom", "my.Thing", {"a": 1})
        log.write("/custom", "my.Thing", {"a": np.float32(1.5), "b": np.arange(3)}, schema={"type": "object"})
        with pytest.raises(InputError, match="direction"):
            log.log_mavlink(b"\xfd", "up")
        with pytest.raises(InputError, match="start must be"):
            log.log_settings(DEFAULT, city="x", start=(1.0,), goal=(1, 2), algorithm="nsga3", seed=1)
        with pytest.raises(InputError, match="sizes differ"):
            log.log_pareto(control_points=np.zeros((2, 5, 3)), paths=[np.zeros((4, 3))], F=np.zeros((2, 4)),
                           G=np.zeros((2, 3)), feasible=[True, True])
        log.log_pareto(control_points=np.zeros((1, 5, 3)), paths=[np.zeros((4, 3))], F=np.zeros((1, 4)),
                       G=np.zeros((1, 3)), feasible=[True])
        with pytest.raises(InputError, match="outside the Pareto set"):
            log.log_selection(method="index", index=1)
    assert read_run_log(tmp_path / "w.mcap").topics["/custom"] == 1


def test_flight_log_round_trip(tmp_path):
    path = tmp_path / "flight.mcap"
    plan = _plan()
    with FlightLogWriter(path) as log:
        log.log_home(60.165, 24.94, 12.5, T0)
        log.log_mission(plan, T0)
        for k in range(50):
            log.log_fix(60.165 + k * 1e-5, 24.94, 12.5 + k, T0 + k * 0.1)
            if k % 10 == 0:
                log.log_mission_current(k // 10, T0 + k * 0.1)
                log.log_mission_reached(k // 10, T0 + k * 0.1 + 0.05)
    track = read_flight_log(path)
    assert len(track.t) == 50 and track.duration == pytest.approx(4.9)
    assert track.home == (60.165, 24.94, 12.5)
    assert track.relative_alt[-1] == pytest.approx(49.0)
    assert [s for _, s in track.reached] == [0, 1, 2, 3, 4] and [s for _, s in track.current] == [0, 1, 2, 3, 4]
    assert track.mission == plan and mission_plan_from_log(path) == plan
    assert list(iter_schema_violations(path)) == []
    with open(path, "rb") as f:
        meta = next(iter(make_reader(f).iter_metadata()))
    assert meta.metadata["kind"] == "flight"
    with pytest.raises(DataError, match="not a flight log"):
        p = tmp_path / "empty.mcap"
        with RunLogWriter(p) as run:
            run.log_selection(method="knee", index=0)
        read_flight_log(p)


def test_a_datagram_with_several_frames_is_logged_frame_by_frame(tmp_path):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(mav)
    count = mavlink.MAVLink_mission_count_message(255, 190, 5, 0).pack(mav)
    path = tmp_path / "m.mcap"
    with RunLogWriter(path) as log:
        log.log_mavlink(heartbeat + count, "rx", T0)
        log.log_mavlink(b"\x00\x01garbage", "rx", T0 + 1)
    frames = read_run_log(path).mavlink
    assert [(f.msg, f.msgid, f.data) for f in frames[:2]] == [("HEARTBEAT", 0, heartbeat), ("MISSION_COUNT", 44, count)]
    assert frames[2].data == b"\x00\x01garbage" and frames[2].msgid == -1
    parsed = mavlink.MAVLink(None).parse_buffer(frames[1].data)
    assert parsed[0].get_type() == "MISSION_COUNT" and parsed[0].count == 5


def test_an_intact_foreign_log_is_not_called_corrupt(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("other.Fix", "jsonschema", b"{}")
        cid = w.register_channel("/vehicle/location", "json", sid)
        w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    with pytest.raises(DataError, match="not a log of this project's format: topic /vehicle/location") as info:
        read_run_log(path)
    assert not isinstance(info.value, RunLogError)


def test_a_streaming_reader_validates_every_crc(full_log):
    from mcap.reader import NonSeekingReader

    path, _, _ = full_log
    with open(path, "rb") as f:  # as from a pipe: no seeking, data-section and chunk CRCs checked
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False))
    with open(path, "rb") as f:
        assert n == make_reader(f).get_summary().statistics.message_count


def _footer(data: bytes) -> tuple[int, int]:
    """(summary start, summary CRC) from the footer, as the MCAP spec lays it out."""
    import struct

    summary_start, _, crc = struct.unpack_from("<QQI", data, len(data) - 8 - 20)
    return summary_start, crc


def _read_damaged(tmp_path: Path, data: bytes, name: str) -> RunLogError:
    bad = tmp_path / f"{name}.mcap"
    bad.write_bytes(data)
    with pytest.raises(RunLogError) as info:
        read_run_log(bad)
    return info.value


def test_a_changed_byte_outside_any_chunk_fails_the_data_section_crc(full_log, tmp_path):
    # the header's library string parses whatever it says: only the data-section CRC (the library's
    # stream reader checks it) tells the file was changed
    path, _, _ = full_log
    data = bytearray(path.read_bytes())
    at = data.index(b"missionplanner ")
    data[at] ^= 0x20  # "Missionplanner": still a valid string
    err = _read_damaged(tmp_path, bytes(data), "data_crc")
    assert "crc validation failed in DataEnd" in str(err) and "data section CRC mismatch" in str(err)
    assert sum(err.counts.values()) == sum(read_run_log(path).topics.values())  # nothing lost, all flagged


def test_a_wrong_chunk_crc_is_caught(full_log, tmp_path):
    path, _, _ = full_log
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        first = min(ci.chunk_start_offset for ci in make_reader(f).get_summary().chunk_indexes)
    # chunk record: opcode 1, length 8, start time 8, end time 8, uncompressed size 8, uncompressed CRC 4
    data[first + 9 + 24] ^= 0x01
    err = _read_damaged(tmp_path, bytes(data), "chunk_crc")
    assert "crc validation failed in Chunk" in str(err)
    assert "Lost:" in str(err)  # the salvage reader drops that chunk and says what it held


def test_a_changed_summary_fails_the_summary_crc(full_log, tmp_path):
    # the summary repeats the schemas; a changed letter in a description still parses, and neither of
    # the library's readers checks the summary CRC: ours does
    path, _, _ = full_log
    data = bytearray(path.read_bytes())
    summary_start, crc = _footer(bytes(data))
    assert crc != 0
    at = data.rindex(b"Latitude in degrees")
    assert at > summary_start
    data[at] ^= 0x20
    err = _read_damaged(tmp_path, bytes(data), "summary_crc")
    assert "summary section CRC mismatch" in str(err)


def test_a_file_without_data_end_is_damaged(full_log, tmp_path):
    # an unknown opcode is skipped by any reader, and with it the data-section CRC it would carry
    path, _, _ = full_log
    data = bytearray(path.read_bytes())
    summary_start, _ = _footer(bytes(data))
    data_end = summary_start - 13  # DataEnd: opcode 1, length 8, CRC 4
    assert data[data_end] == 0x0F
    data[data_end] = 0x7F
    err = _read_damaged(tmp_path, bytes(data), "no_data_end")
    assert "no DataEnd record" in str(err)


def test_sig_rounds_exactly_as_the_string_formatting():
    # the vectorised rounding must give the very numbers float(f"{v:.6g}") gives, halves and extremes included
    rng = np.random.default_rng(5)
    values = np.concatenate([
        rng.random(20000) * 10.0 ** rng.integers(-30, 30, 20000) * rng.choice([-1, 1], 20000),
        np.round(rng.random(20000) * 1e6) / 10 + 0.05,  # ties at the sixth digit, as written in decimal
        np.nextafter(10.0 ** np.arange(-25, 25), 0), 10.0 ** np.arange(-25, 25),
        [0.0, -0.0, 999999.5, 99999.95, 1234565.0, 5e-324, 1.7976931348623157e308, np.nan, np.inf, -np.inf]])
    got = encoding._sig(values)
    want = [float(f"{v:.6g}") if math.isfinite(v) else None for v in values.tolist()]
    assert [None if not math.isfinite(v) else v for v in got.tolist()] == want
    assert [math.copysign(1, v) for v in got[:4].tolist()] == [math.copysign(1, v) for v in want[:4]]
    assert encoding._sig([[1.0, 2.0], [3.0, 4.0]]).shape == (2, 2)


def test_messages_hold_what_the_standard_library_would_have_written():
    from dataclasses import dataclass

    @dataclass
    class Item:
        a: int
        _cache: int = 0

    class Named:
        def as_dict(self) -> dict:
            return {"n": np.int16(3)}

    strided = np.arange(12.0).reshape(3, 4)[:, ::2]
    msg = {"f64": np.array([1.5, np.nan, np.inf, 1e-5, 0.1 + 0.2]), "i": np.arange(3, dtype=np.int32),
           "b": np.array([True, False]), "strided": strided, "zero_d": np.array(2.5), "big": np.longdouble(0.5),
           "scalars": [np.float64(np.nan), np.int64(-7), np.bool_(True), float("inf")], "tuple": (1, 2),
           "set": {4}, "path": Path("a/b"), "bytes": b"\x00\xff", "enum": MAV_CMD.NAV_WAYPOINT,
           "dataclass": Item(1, 2), "named": Named(), 7: "int key", "text": "Töölö"}
    got = json.loads(encoding._dumps(msg))
    assert got == {"f64": [1.5, None, None, 1e-5, 0.30000000000000004], "i": [0, 1, 2], "b": [True, False],
                   "strided": [[0.0, 2.0], [4.0, 6.0], [8.0, 10.0]], "zero_d": 2.5, "big": 0.5,
                   "scalars": [None, -7, True, None], "tuple": [1, 2], "set": [4], "path": "a/b",
                   "bytes": "AP8=", "enum": 16, "dataclass": {"a": 1}, "named": {"n": 3}, "7": "int key",
                   "text": "Töölö"}
    with pytest.raises(InputError, match="cannot be written as JSON"):
        encoding._dumps({"seed": 2 ** 70})


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.array([[1.0, -2.5, 3e-4]]),
                                    np.array([[0.1 + 0.2, np.nan, -0.0], [1e16, 123456.789, np.inf]])])
def test_scene_points_are_the_json_of_one_object_per_point(points):
    # the scene's points are written without a Python dict per point: the same JSON as the dicts give
    line = foxglove._line(points, (1.0, 0.0, 0.0))
    expected = [{"x": x, "y": y, "z": z} for x, y, z in np.round(points, 3).tolist()]
    assert json.loads(encoding._dumps({"points": line["points"]}))["points"] == json.loads(
        json.dumps(expected).replace("NaN", "null").replace("Infinity", "null"))


def test_scene_points_must_be_three_dimensional():
    for bad in (np.zeros((4, 2)), np.zeros(3), np.zeros((2, 3, 1))):
        with pytest.raises(InputError, match=r"\(N, 3\) array of points"):
            foxglove._line(bad, (1.0, 0.0, 0.0))


# --- /geo/city: the box's buildings, streets, water and parks ------------------------------------------

def test_the_city_layer_reads_back(full_log):
    path, _, _ = full_log
    run = read_run_log(path)
    assert run.city == CITY and run.topics["/geo/city"] == 1
    with open(path, "rb") as f:  # what Foxglove gets: a GeoJSON string in the message's geojson field
        msg = next(m for _, c, m in make_reader(f).iter_messages(topics=["/geo/city"]))
    assert json.loads(json.loads(msg.data)["geojson"]) == CITY


def test_a_log_without_the_city_reads_as_none(tmp_path):
    with RunLogWriter(tmp_path / "old.mcap") as log:
        log.log_selection(method="knee", index=0)
    assert read_run_log(tmp_path / "old.mcap").city is None


def test_a_malformed_city_message_is_a_data_error(tmp_path):
    path = tmp_path / "bad.mcap"
    with RunLogWriter(path) as log:
        log.write("/geo/city", "foxglove.GeoJSON", {"geojson": "[1, 2"})
    with pytest.raises(DataError, match="/geo/city"):
        read_run_log(path)


def test_log_city_refuses_what_it_cannot_draw(tmp_path):
    from missionplanner.city import load_city
    from missionplanner.samples import block_osm

    with RunLogWriter(tmp_path / "r.mcap") as log:
        with pytest.raises(InputError, match="FeatureCollection"):
            log.log_city({"type": "Feature"})
        with pytest.raises(InputError, match="frame"):
            log.log_city(load_city(block_osm(tmp_path)))


@pytest.fixture(scope="module")
def block(tmp_path_factory):
    from missionplanner.city import load_city
    from missionplanner.maps import load_or_build_maps
    from missionplanner.samples import block_osm

    folder = tmp_path_factory.mktemp("block")
    osm = block_osm(folder)
    return osm, load_city(osm), load_or_build_maps(osm, cache_dir=folder / "cache")


def test_city_features_of_a_city_model(block, tmp_path):
    from missionplanner.runlog.city import city_features

    osm, city, maps = block
    with RunLogWriter(tmp_path / "r.mcap", frame=maps.frame) as log:
        log.log_city(city)
    layer = read_run_log(tmp_path / "r.mcap").city
    assert layer == city_features(city, maps.frame)
    kinds = [(f["properties"]["kind"], f["properties"].get("height"), f["properties"].get("class"))
             for f in layer["features"]]
    assert kinds == [("building", 30.0, None), ("building", 12.0, None), ("street", None, "residential")]
    coords = np.array([c for f in layer["features"] if f["geometry"]["type"] == "Polygon"
                       for c in f["geometry"]["coordinates"][0]])
    np.testing.assert_array_equal(coords, np.round(coords, 6))           # rounded to 1e-6 degrees
    w, s_, e, n = layer["bbox"]
    assert (w <= coords[:, 0]).all() and (coords[:, 0] <= e).all() and (s_ <= coords[:, 1]).all()


def test_city_layer_json_passes_the_cached_bytes_through(block, tmp_path):
    import orjson

    from missionplanner.runlog.city import city_features, city_layer, city_layer_file, city_layer_json

    osm, city, maps = block
    expected = city_features(city, maps.frame)
    built = city_layer_json(osm, maps=maps, city=city)
    assert orjson.loads(built) == expected
    city_layer(osm, maps=maps)                                     # writes the file beside the maps
    cached = city_layer_file(maps)
    assert cached is not None and city_layer_json(osm, maps=maps) == cached.read_bytes()
    with RunLogWriter(tmp_path / "r.mcap", frame=maps.frame) as log:
        log.log_city(cached.read_bytes())
    assert read_run_log(tmp_path / "r.mcap").city == expected
    # a truncated file is not passed through: the layer is made again
    cached.write_bytes(cached.read_bytes()[:-10])
    assert orjson.loads(city_layer_json(osm, maps=maps)) == expected


def test_log_city_of_json_text_checks_it(tmp_path):
    with RunLogWriter(tmp_path / "r.mcap") as log:
        log.log_city(b'{"features": [], "type": "FeatureCollection"}')   # other key order: parsed, accepted
        with pytest.raises(InputError, match="not JSON"):
            log.log_city(b'{"type":"FeatureCollection","features":[')
        with pytest.raises(InputError, match="FeatureCollection"):
            log.log_city(b'[1, 2]')
    assert read_run_log(tmp_path / "r.mcap").city == {"type": "FeatureCollection", "features": []}


def test_lines_and_areas_are_cut_to_the_box(block):
    import geopandas as gpd
    from shapely.geometry import LineString, Polygon

    from missionplanner.runlog.city import city_features

    _, city, maps = block
    w, s, e, n = maps.frame.bbox
    far = LineString([(w - 0.05, s + 0.0005), (e + 0.05, s + 0.0005)])
    lake = Polygon([(w - 0.05, s - 0.05), (e + 0.05, s - 0.05), (e + 0.05, s + 0.0003), (w - 0.05, s + 0.0003)])
    park_far_away = Polygon([(e + 1, n + 1), (e + 1.01, n + 1), (e + 1.01, n + 1.01)])
    streets = gpd.GeoDataFrame({"highway": ["primary"], "osm_id": [1]}, geometry=[far], crs=city.streets.crs)
    areas = gpd.GeoDataFrame({"kind": ["water", "park", "residential"], "tag": ["", "", ""], "osm_id": [2, 3, 4]},
                             geometry=[lake, park_far_away, lake], crs=city.streets.crs)
    import dataclasses

    layer = city_features(dataclasses.replace(city, streets=streets, areas=areas), maps.frame)
    by_kind = {f["properties"]["kind"]: f for f in layer["features"] if f["properties"]["kind"] != "building"}
    assert set(by_kind) == {"street", "water"}          # residential land is not drawn, the far park not there
    xs = [c[0] for c in by_kind["street"]["geometry"]["coordinates"]]
    assert min(xs) >= round(w, 6) - 1e-6 and max(xs) <= round(e, 6) + 1e-6
    ring = np.array(by_kind["water"]["geometry"]["coordinates"][0])
    assert ring[:, 1].min() >= round(s, 6) - 1e-6


def test_city_layer_is_cached_beside_the_maps(block):
    from missionplanner.runlog.city import city_layer, city_layer_file

    osm, city, maps = block
    cached = city_layer_file(maps)
    assert cached is not None and cached.parent == Path(maps.metadata["cache"].split()[-1]).parent
    cached.unlink(missing_ok=True)
    layer = city_layer(osm, maps=maps)                 # loads the city once, writes the file
    assert cached.is_file() and layer["features"]
    assert city_layer(None, maps=maps) == layer        # no source needed any more
    assert city_layer(osm, maps=maps, city=city) == layer
    assert city_layer("nowhere.osm", maps=dataclasses_replace_metadata(maps)) is None


def dataclasses_replace_metadata(maps):
    import dataclasses

    return dataclasses.replace(maps, metadata={})


def test_plan_logs_the_city(tmp_path):
    from missionplanner import cli
    from missionplanner.samples import block_osm

    osm = block_osm(tmp_path)
    code = cli.main(["plan", "--city", str(osm), "--start", "60.1701,24.9402", "--goal", "60.1716,24.9437",
                     "--evaluations", "60", "--population", "20", "--quiet", "--cache-dir", str(tmp_path / "c"),
                     "--run-log", str(tmp_path / "run.mcap")])
    assert code == 0
    run = read_run_log(tmp_path / "run.mcap")
    assert sorted(f["properties"].get("height", 0) for f in run.city["features"]) == [0, 12.0, 30.0]
    # a second run on the cached maps reads the layer from beside the cache, the same layer
    code = cli.main(["plan", "--city", str(osm), "--start", "60.1701,24.9402", "--goal", "60.1716,24.9437",
                     "--evaluations", "60", "--population", "20", "--quiet", "--cache-dir", str(tmp_path / "c"),
                     "--run-log", str(tmp_path / "again.mcap")])
    assert code == 0 and read_run_log(tmp_path / "again.mcap").city == run.city


def test_a_batch_log_has_the_city(block, tmp_path):
    from missionplanner.batch.pairs import Pair, check_pairs
    from missionplanner.batch.runner import BatchTask, plan_one
    from missionplanner.runlog.city import city_layer

    osm, city, maps = block
    pair = Pair("a", (60.1701, 24.9402, 0), (60.1716, 24.9437, 0))
    (s, g), = check_pairs(maps, [pair])
    layer = city_layer(osm, maps=maps, city=city)
    res = plan_one(maps, BatchTask(pair, tuple(s), tuple(g)), DEFAULT.replace(evaluations=40, population=20),
                   resume_key="k", city=str(osm), city_layer=layer)
    (tmp_path / "a.mcap").write_bytes(res["log"])
    assert read_run_log(tmp_path / "a.mcap").city == layer
