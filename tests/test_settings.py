"""Settings: choice validation and the checked ``NAME=VALUE`` overrides behind every CLI's ``--set``."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from missionplanner.errors import InputError
from missionplanner.maps import MAP_SETTINGS, cache_key, map_settings
from missionplanner.settings import (
    AREAS,
    DEFAULT,
    MapSettings,
    PlannerSettings,
    Settings,
    area_of,
    parse_overrides,
    settings_table,
)


def test_every_kind_of_setting_can_be_overridden():
    got = parse_overrides([
        "niching=false", "soft_constraints=on", "population=60", "ancp_tau=5", "resolution=[5, 5, 10]",
        "street_widths=[[\"primary\", 14]]", "sensitive_tags=[\"building=school\"]", "mission_ceiling=90",
        "risk_sensitive_value=null", "noise_high_value=None", "ancp_normalisation=none", "algorithm=rvea"])
    assert got == {"niching": False, "soft_constraints": True, "population": 60, "ancp_tau": 5.0,
                   "resolution": (5.0, 5.0, 10.0), "street_widths": (("primary", 14.0),),
                   "sensitive_tags": ("building=school",), "mission_ceiling": 90.0, "risk_sensitive_value": None,
                   "noise_high_value": None, "ancp_normalisation": "none", "algorithm": "rvea"}
    s = DEFAULT.replace(**got)
    assert isinstance(s, Settings) and s.population == 60 and type(s.ancp_tau) is float
    # every field's own default, written back as JSON, parses to itself
    import json

    for f in dataclasses.fields(Settings):
        text = "null" if f.default is None else json.dumps(f.default)
        assert parse_overrides([f"{f.name}={text}"]) == {f.name: f.default}, f.name


@pytest.mark.parametrize("item,match", [
    ("nichng=false", "did you mean niching"),
    ("zzz=1", "settings table"),
    ("population", "NAME=VALUE"),
    ("=3", "NAME=VALUE"),
    ("population=2.5", "whole number"),
    ("population=true", "whole number"),
    ("ancp_tau=fast", "a number"),
    ("niching=maybe", "true or false"),
    ("resolution=[1, 2]", "3 values"),
    ("resolution=4", "JSON list"),
    ("street_widths=[[\"primary\"]]", "2-element lists"),
    ("ancp_normalisation=mean", "choose one of none, vias, length"),
])
def test_bad_overrides_say_what_is_wrong(item, match):
    with pytest.raises(InputError, match=match):
        parse_overrides([item])


def test_choice_settings_are_validated():
    # InputError is also a ValueError, as the Python API raised before
    with pytest.raises(InputError, match="ancp_reference"):
        DEFAULT.replace(ancp_reference="raw")
    with pytest.raises(InputError, match="choose one of pm, grid_gaussian"):
        PlannerSettings(mutation="gauss")


# --- settings composed per area ------------------------------------------------------------------

def test_the_map_cache_key_did_not_change_with_the_areas():
    """Keys computed before the settings were split into areas: unchanged settings reuse old caches.
    (A new MAPS_VERSION changes them on purpose; then pin the new values.)"""
    assert cache_key(source_hash="0" * 64, bbox=None, settings=DEFAULT) == "cfe8465a36fa293f9718"
    assert cache_key(source_hash="ab" * 32, bbox=(24.94, 60.17, 24.95, 60.18),
                     settings=DEFAULT.replace(top=200.0)) == "df3ef3f1ee7f1d1af134"
    # and a map setting still changes it, a planner setting still does not
    assert cache_key(source_hash="0" * 64, bbox=None, settings=DEFAULT.replace(radio_mu=0.02)) != "cfe8465a36fa293f9718"
    assert cache_key(source_hash="0" * 64, bbox=None, settings=DEFAULT.replace(population=7)) == "cfe8465a36fa293f9718"


def test_the_maps_area_is_exactly_what_the_map_cache_depends_on():
    assert tuple(f.name for f in dataclasses.fields(MapSettings)) == MAP_SETTINGS
    assert map_settings(DEFAULT) == map_settings(MapSettings())


def test_the_areas_partition_the_flat_settings_in_order():
    flat = [f.name for f in dataclasses.fields(Settings)]
    by_area = [f.name for cls in AREAS.values() for f in dataclasses.fields(cls)]
    assert flat == by_area and len(set(flat)) == len(flat)
    assert {area_of(n) for n in flat} == set(AREAS)
    assert all(isinstance(DEFAULT, cls) for cls in AREAS.values())
    # each area alone has the same defaults as the whole
    for cls in AREAS.values():
        assert cls().as_dict() == {f.name: getattr(DEFAULT, f.name) for f in dataclasses.fields(cls)}


def test_flat_names_keep_working_for_construction_replace_hash_and_pickle():
    s = Settings(top=200.0, population=60, item_timeout=0.5, vehicle_capacity=10)
    r = DEFAULT.replace(top=200.0, population=60, item_timeout=0.5, vehicle_capacity=10)
    assert type(r) is Settings and s == r and hash(s) == hash(r) and s != DEFAULT
    assert (s.top, s.population, s.item_timeout, s.vehicle_capacity) == (200.0, 60, 0.5, 10)
    back = pickle.loads(pickle.dumps(s))
    assert back == s and hash(back) == hash(s) and type(back) is Settings
    assert s.as_dict() == dict(DEFAULT.as_dict(), top=200.0, population=60, item_timeout=0.5, vehicle_capacity=10)
    assert MapSettings(top=200.0).replace(top=100.0) == MapSettings(top=100.0)
    with pytest.raises(TypeError):
        DEFAULT.replace(no_such_setting=1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.top = 1.0  # type: ignore[misc]


def test_the_settings_table_names_each_setting_once_with_its_area():
    rows = settings_table().splitlines()
    assert rows[0] == "| setting | area | default | unit | source | meaning |"
    names = [r.split("|")[1].strip().strip("`") for r in rows[2:]]
    assert names == [f.name for f in dataclasses.fields(Settings)]
    assert all(r.split("|")[2].strip() == area_of(n) for r, n in zip(rows[2:], names, strict=True))
