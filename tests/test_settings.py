"""Settings: choice validation and the checked ``NAME=VALUE`` overrides behind every CLI's ``--set``."""

from __future__ import annotations

import dataclasses

import pytest

from missionplanner.errors import InputError
from missionplanner.settings import DEFAULT, Settings, parse_overrides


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
    with pytest.raises(ValueError, match="ancp_reference"):
        DEFAULT.replace(ancp_reference="raw")
