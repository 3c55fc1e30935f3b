"""Global defaults: every constant of the pipeline, with its unit and where it comes from.

A run uses a `Settings` value; change one with ``DEFAULT.replace(min_flight_height=60)``, or from
command-line ``NAME=VALUE`` strings with `parse_overrides` (the CLIs' ``--set``). ``settings_table()``
renders the table that the README shows, so the documentation cannot drift from the code.

The settings come in areas, one frozen dataclass each (`AREAS`): `MapSettings` (what the maps and
their cache depend on), `EnergySettings` (eq. 5 and the vehicle's speeds), `PlannerSettings`,
`MissionSettings`, `LinkSettings` (the ground station's MAVLink timings) and `VehicleSettings` (the
simulated vehicle). `Settings` inherits all of them, so its names stay flat (``settings.top``,
``Settings(top=200)``, ``--set top=200``) and a function that needs one area can ask for it by type: a
`Settings` is a `MapSettings`.

Sources: "paper" is Hohmann et al., IEEE OJ-ITS 2023 (equation or table); "ours" marks a choice the
paper leaves open, documented here and settable.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Self

from missionplanner.errors import InputError


def _s(default: Any, unit: str, source: str, doc: str) -> Any:
    """A settings field with its unit, source and one-line meaning as metadata."""
    if isinstance(default, (list, dict, set)):
        raise TypeError("settings defaults must be immutable")
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc})


@dataclass(frozen=True)
class _Area:
    """What every area, and `Settings`, can do: check its choices, copy itself with changes, give
    plain values."""

    def __post_init__(self) -> None:
        names = self.__dataclass_fields__  # a dict: no list of fields built per copy
        for name, allowed in _CHOICES.items():
            if name in names and getattr(self, name) not in allowed:
                raise InputError(f"setting {name}={getattr(self, name)!r}: choose one of {', '.join(allowed)}")

    def replace(self, **changes: Any) -> Self:
        """A copy with some values changed; unknown names raise ``TypeError``."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """Plain values, for logs and JSON."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class MapSettings(_Area):
    """Grids, city model, risk, noise and radio maps: everything the maps, and so their cache key
    (`missionplanner.maps.map_settings`), depend on."""

    # --- space and grids -------------------------------------------------------------------
    resolution: tuple[float, float, float] = _s(
        (4.0, 4.0, 10.0), "m", "paper Table 1", "cell size x, y, z of the evolutionary maps")
    top: float = _s(300.0, "m", "paper Table 1", "height of the planning box above ground")
    min_flight_height: float = _s(50.0, "m", "paper Table 1", "z_f,min: lowest cruise height")

    # --- city model ------------------------------------------------------------------------
    level_height: float = _s(3.0, "m", "ours (as VIAS)", "height of one building:levels")
    default_building_height: float = _s(
        10.0, "m", "ours (as VIAS)", "height of a building without height or levels")
    default_obstacle_height: float = _s(
        30.0, "m", "ours", "height of a man_made tower/mast/chimney without a height tag")
    point_obstacle_radius: float = _s(
        5.0, "m", "ours", "obstacles mapped as a point (masts, buildings without an outline) cover this radius")
    tower_radio: tuple[str, ...] = _s(("LTE",), "-", "paper V-A1 (4G masts)", "OpenCelliD radio types kept")
    tower_min_samples: int = _s(50, "samples", "ours (as VIAS)", "OpenCelliD rows with fewer are dropped")
    sensitive_tags: tuple[str, ...] = _s(
        ("building=school", "building=university", "building=college", "building=kindergarten",
         "amenity=school", "amenity=university", "amenity=college", "amenity=kindergarten",
         "building=hospital", "amenity=hospital", "healthcare=hospital",
         "building=military", "building=barracks", "building=bunker", "military=*", "landuse=military",
         "building=train_station", "railway=station", "railway=halt",
         "building=church", "building=cathedral", "building=chapel", "building=mosque",
         "building=synagogue", "building=temple", "building=shrine", "building=religious",
         "building=monastery", "amenity=place_of_worship", "amenity=monastery"),
        "key=value", "paper III-C1 (tags ours)",
        "tags that make a building sensitive (education, hospital, military, railway, worship), on the "
        "building, on a point inside it or on an area around it; clinics are not hospitals, "
        "public_transport=station and building=transportation (bus, ferry) are not railway")
    obstacle_kinds: tuple[str, ...] = _s(
        ("tower", "mast", "chimney", "communications_tower", "water_tower", "silo", "flare"), "man_made",
        "ours", "man_made values mapped as tall obstacles (height map, obstacle map)")
    max_building_height: float = _s(
        1000.0, "m", "ours", "height tags above this are typos: the next height rule is used")

    # --- risk map (III-C1) ------------------------------------------------------------------
    risk_low_value: float = _s(
        0.0, "cells", "ours", "risk over water (the paper's 'low-risk value'), before the shift")
    risk_sensitive_value: float | None = _s(
        None, "cells", "ours", "risk over sensitive buildings; None = the risk map's maximum")

    # --- noise map (III-C3) -----------------------------------------------------------------
    noise_low_value: float = _s(0.0, "cells", "ours", "noise over water and industrial land (minimum)")
    noise_high_value: float | None = _s(
        None, "cells", "ours", "noise over parks and residential land; None = the noise map's maximum")
    noise_street_classes: tuple[str, ...] = _s(
        ("motorway", "motorway_link", "trunk", "trunk_link", "primary", "primary_link", "secondary",
         "secondary_link", "tertiary", "tertiary_link", "unclassified", "residential", "living_street",
         "busway"), "highway", "ours (paper III-C3: traffic noise masks the drone)",
        "streets of the noise map: roads with motor traffic, not footways, cycleways or service roads")
    street_widths: tuple[tuple[str, float], ...] = _s(
        (("motorway", 20.0), ("trunk", 16.0), ("primary", 14.0), ("secondary", 12.0), ("tertiary", 10.0),
         ("busway", 8.0), ("residential", 8.0), ("unclassified", 8.0), ("living_street", 6.0)),
        "m", "ours", "carriageway width by highway class (links as their class) for the street mask")
    default_street_width: float = _s(6.0, "m", "ours", "width of a street class not in street_widths")
    noise_decay_length: float = _s(
        1.0, "m", "paper eq. 6 (delta z in metres)", "unit of delta z in eq. 6; 1 m is the paper as written")

    # --- radio map (III-C4, eq. 7) ----------------------------------------------------------
    radio_d0: float = _s(-100.0, "-", "paper eq. 7", "D_0: disturbance at a tower")
    radio_mu: float = _s(0.01, "1/m", "paper Table 1", "mu: distance scaling of eq. 7")
    radio_tower_height: float = _s(80.0, "m", "paper Table 1", "z_R: antenna height of every tower")


@dataclass(frozen=True)
class EnergySettings(_Area):
    """The energy objective (eq. 5) and the speeds it assumes, which the mission and the simulated
    flight use too."""

    mass: float = _s(1.2, "kg", "paper Table 1", "m: vehicle mass")
    energy_per_metre: float = _s(9.12, "J/m", "paper Table 1", "c_E: energy per metre of level flight")
    cruise_speed: float = _s(14.0, "m/s", "paper III-C2", "v_xy: horizontal cruise speed")
    climb_speed: float = _s(2.0, "m/s", "paper III-C2", "v_z,up: climb speed")
    descent_speed: float = _s(1.0, "m/s", "paper III-C2", "v_z,down: descent speed")
    climb_factor: float = _s(10.0, "-", "paper eq. 5", "weight of climbed metres")
    descent_factor: float = _s(15.0, "-", "paper eq. 5", "weight of descended metres")


@dataclass(frozen=True)
class PlannerSettings(_Area):
    """Seeds, constraints, path sampling and the evolution (III-D, IV, V-A)."""

    dijkstra_resolution: tuple[float, float, float] = _s(
        (10.0, 10.0, 10.0), "m", "paper Table 1", "cell size x, y, z of the seed Dijkstra grid")

    # --- constraints (eq. 8) ----------------------------------------------------------------
    penalty_xi: float = _s(1e6, "-", "paper eq. 8 (value ours)", "xi: soft-constraint penalty weight")
    soft_constraints: bool = _s(True, "-", "paper eq. 8", "optimise eq. 8; False = pymoo's own handling")
    locked_weight: float = _s(100.0, "-", "paper III-D1", "weight of the locked take-off/landing points")
    height_sampling: str = _s(
        "nearest", "-", "ours (paper III-D2 open)",
        "g2/g3 read the height map at the nearest node ('nearest': full roof inside a footprint) or 'bilinear'")
    sample_spacing: float = _s(
        0.5, "cells", "ours (as VIAS)", "largest path-sample spacing, in finest map cells")
    dense_points_per_span: int = _s(
        96, "points", "ours", "curve points per knot span behind the arc-length resampling")

    # --- planner (IV, V-A) ------------------------------------------------------------------
    algorithm: str = _s("nsga3", "-", "paper V-A2", "nsga3, rvea or smsemoa")
    population: int = _s(100, "paths", "paper Table 1", "N_pop")
    evaluations: int = _s(5000, "evaluations", "paper V-B1", "evaluation budget of one run")
    sbx_eta: float = _s(20.0, "-", "paper Table 1", "SBX crowding degree eta_X")
    sbx_prob: float = _s(0.9, "-", "paper Table 1", "SBX crossover probability p_X")
    mutation: str = _s(
        "pm", "-", "paper Table 1",
        "'pm': polynomial mutation (step scaled to the box); 'grid_gaussian': Gaussian, sigma = one map cell "
        "(the authors' code)")
    pm_eta: float = _s(20.0, "-", "paper Table 1", "polynomial mutation crowding degree eta_mut")
    pm_prob: float | None = _s(None, "-", "paper Table 1", "mutation probability; None = 1/dim(z)")
    smoothing_passes: int = _s(3, "-", "paper IV-B", "passes of the [1 2 1]/4 kernel over a seed")
    ancp_tau: float = _s(7.0, "Dijkstra cells^2", "paper Table 1",
                         "tau_ANCP: eq. 13 threshold ('none'; m^2 per m of seed with 'length')")
    ancp_normalisation: str = _s(
        "none", "-", "paper eq. 13 as printed",
        "'none': eq. 13's sum in Dijkstra cells^2 vs tau; 'vias': the authors' code (unsquared, per metre, "
        "its own search); 'length': eq. 13 in m^2 per metre of seed (an earlier mixed reading)")
    ancp_vias_threshold: float = _s(
        1.0, "m/m", "authors' code (VIAS approximation_error_threshold)",
        "ancp_normalisation='vias': summed unsquared Chamfer distance per metre of seed; +0.1 per failed search")
    ancp_max_points: int = _s(60, "control points", "ours", "ANCP gives up above this many")
    ancp_reference: str = _s(
        "smoothed", "-", "ours (paper IV-B open)",
        "eq. 13 against the smoothed seed nodes (the fit's target) or 'grid' (raw Dijkstra nodes)")
    pareto_archive: bool = _s(
        True, "-", "ours", "Pareto set from every feasible path evaluated, not only the final population")
    niching: bool = _s(True, "-", "paper IV-C", "evolve one niche per seed until each is feasible")
    hybrid_straight_line: bool = _s(
        False, "-", "ours (as VIAS)",
        "the hybrid's initial paths are the seeds plus the straight line (its own niche), as the authors' code")
    niche_stall_generations: int = _s(
        0, "generations", "ours (as VIAS)",
        "merge the niches anyway once a single one has stayed infeasible this long; 0 = wait (paper IV-C)")
    seed_mutation_sigma: float = _s(
        1.0, "Dijkstra cells", "ours",
        "std of the perturbation that fills a niche around its seed (and the standard run's lines)")
    random_seed: int = _s(1, "-", "ours", "seed of every random choice of a run")


@dataclass(frozen=True)
class MissionSettings(_Area):
    """From a path to a mission: waypoint reduction, ceilings, speeds, the fence (issue 5)."""

    waypoint_tolerance: float = _s(2.0, "m", "ours", "largest 3-D deviation of a mission leg from the path")
    legal_ceiling: float = _s(120.0, "m", "EU/US drone rules", "warn above this height above ground")
    mission_ceiling: float | None = _s(
        None, "m", "ours", "no mission point may be higher above ground; None = the top of the box")
    takeoff_min_climb: float = _s(
        2.0, "m", "ours", "smallest take-off climb (a rooftop start still needs a NAV_TAKEOFF target)")
    min_leg_speed: float = _s(
        0.5, "m/s", "ours (ArduCopter WPNAV_SPEED >= 0.2)", "slowest commanded ground speed; steeper legs "
        "are split into a vertical and a level part")
    px4_max_first_waypoint_distance: float = _s(
        900.0, "m", "PX4 MIS_DIST_1WP default", "flag a first waypoint farther from home (PX4 rejects it)")
    fence_exclusions: int = _s(0, "buildings", "ours", "tallest buildings fenced off as exclusion polygons")
    fence_exclusion_margin: float = _s(
        2.0, "m", "ours", "margin around an exclusion building's footprint box; the path must clear it")



@dataclass(frozen=True)
class LinkSettings(_Area):
    """The ground station's side of the MAVLink mission protocol: timeouts, retries, deadlines."""

    item_timeout: float = _s(0.25, "s", "MAVLink mission protocol", "wait for one item/request")
    transfer_timeout: float = _s(1.5, "s", "MAVLink mission protocol", "silence that ends a transfer")
    max_retries: int = _s(5, "-", "MAVLink mission protocol", "re-sends of one message")
    heartbeat_timeout: float = _s(5.0, "s", "ours", "wait for the vehicle's first heartbeat")
    transfer_deadline: float = _s(
        60.0, "s", "ours", "overall bound of one upload/download (vehicles may drop a transfer without ACK)")
    transfer_seconds_per_item: float = _s(
        0.5, "s/item", "ours", "the overall deadline grows by this per item (a stall costs retry periods)")
    link_latency: float = _s(
        0.03, "s", "ours (a telemetry radio)", "one-way delay of the virtual-clock links of tests and benchmarks")
    transfer_attempts: int = _s(
        3, "-", "ours", "whole upload/download restarts after a stalled transfer (vehicle keeps its old one)")


@dataclass(frozen=True)
class VehicleSettings(_Area):
    """The simulated autopilots (ArduPilot-like, PX4-like); the client reads their request periods
    as its silence floor."""

    vehicle_upload_timeout: float = _s(
        8.0, "s", "ArduPilot upload_timeout_ms", "simulated ArduPilot cancels a stalled upload after this")
    vehicle_capacity: int = _s(700, "items", "ours", "items per mission_type the simulated vehicle stores")
    ardupilot_request_period: float = _s(
        1.0, "s", "ArduPilot MissionItemProtocol::update (1000 ms + stream slowdown)",
        "ArduPilot re-requests an unanswered item after this (simulated vehicle; client's silence floor)")
    px4_request_period: float = _s(
        0.25, "s", "PX4 MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT",
        "PX4 re-requests an unanswered item after this (simulated vehicle; client's silence floor)")
    px4_protocol_timeout: float = _s(
        5.0, "s", "PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT",
        "PX4 drops a transfer silently after this long without a message from the ground station")


# The first base's fields come last: listed so, the flat order is maps, energy, planner, mission, link,
# vehicle (as the table shows them).
@dataclass(frozen=True)
class Settings(VehicleSettings, LinkSettings, MissionSettings, PlannerSettings, EnergySettings, MapSettings):
    """All tunable numbers of map building, planning, mission building and the ground station: every
    area's fields under their flat names.

    Examples
    --------
    >>> s = Settings(top=200.0, population=60)
    >>> s.top, s.population, s.item_timeout
    (200.0, 60, 0.25)
    >>> isinstance(s, MapSettings), s == DEFAULT.replace(top=200.0, population=60)
    (True, True)
    >>> area_of("population"), [f.name for f in dataclasses.fields(EnergySettings)][:2]
    ('planner', ['mass', 'energy_per_metre'])
    >>> Settings(mutation="gauss")
    Traceback (most recent call last):
    ...
    missionplanner.errors.InputError: setting mutation='gauss': choose one of pm, grid_gaussian
    """


_CHOICES: dict[str, tuple[str, ...]] = {
    "ancp_normalisation": ("none", "vias", "length"),
    "ancp_reference": ("smoothed", "grid"),
    "height_sampling": ("nearest", "bilinear"),
    "mutation": ("pm", "grid_gaussian"),
}

DEFAULT = Settings()

#: the areas by name, in the order of `Settings`' fields
AREAS: dict[str, type[_Area]] = {"maps": MapSettings, "energy": EnergySettings, "planner": PlannerSettings,
                                 "mission": MissionSettings, "link": LinkSettings, "vehicle": VehicleSettings}
_AREA_OF = {f.name: area for area, cls in AREAS.items() for f in dataclasses.fields(cls)}


def area_of(name: str) -> str:
    """The area a setting belongs to (a key of `AREAS`); ``KeyError`` for an unknown name."""
    return _AREA_OF[name]


def settings_table() -> str:
    """The settings as a Markdown table: name, area, default, unit, source, meaning."""
    rows = ["| setting | area | default | unit | source | meaning |", "|---|---|---|---|---|---|"]
    for f in dataclasses.fields(Settings):
        m = f.metadata
        rows.append(f"| `{f.name}` | {area_of(f.name)} | {f.default!r} | {m['unit']} | {m['source']} | {m['doc']} |")
    return "\n".join(rows)


def _typed(name: str, kind: str, value: Any) -> Any:
    """``value`` (as JSON gave it) checked against the field annotation ``kind``, or `InputError`."""
    def bad(what: str) -> InputError:
        return InputError(f"--set {name}={json.dumps(value)}: expected {what}")

    if kind.endswith(" | None"):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        return _typed(name, kind[: -len(" | None")], value)
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "on", "off"):
            return value.lower() in ("true", "yes", "on")
        raise bad("true or false")
    if kind == "int":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise bad("a whole number")
    if kind == "float":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise bad("a number")
    if kind == "str":
        if isinstance(value, str):
            return value
        raise bad("text")
    if kind.startswith("tuple["):
        inner = kind[len("tuple["):-1]
        if not isinstance(value, list):
            raise bad(f"a JSON list ({kind})")
        if inner.endswith(", ..."):
            item = inner[: -len(", ...")]
            if item.startswith("tuple["):  # pairs such as street_widths: [["primary", 14], ...]
                parts = [p.strip() for p in item[len("tuple["):-1].split(",")]
                if not all(isinstance(v, list) and len(v) == len(parts) for v in value):
                    raise bad(f"a JSON list of {len(parts)}-element lists ({kind})")
                return tuple(tuple(_typed(name, k, x) for k, x in zip(parts, v, strict=True)) for v in value)
            return tuple(_typed(name, item, v) for v in value)
        parts = [p.strip() for p in inner.split(",")]
        if len(value) != len(parts):
            raise bad(f"{len(parts)} values ({kind})")
        return tuple(_typed(name, k, v) for k, v in zip(parts, value, strict=True))
    raise bad(kind)  # pragma: no cover - a new annotation kind needs a branch above


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``NAME=VALUE`` strings (the CLIs' ``--set``) → checked setting overrides.

    VALUE is read as JSON (``true``, ``5``, ``[4, 4, 10]``, ``null``), else taken as text, and must
    fit the setting's type; the result is also validated by `Settings` itself.

    Raises
    ------
    InputError
        No ``=``, an unknown setting (with the closest names), a value of the wrong type, or one
        `Settings` rejects.

    Examples
    --------
    >>> parse_overrides(["niching=false", "ancp_tau=5", "resolution=[5, 5, 10]"])
    {'niching': False, 'ancp_tau': 5.0, 'resolution': (5.0, 5.0, 10.0)}
    """
    fields = {f.name: str(f.type) for f in dataclasses.fields(Settings)}
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set {item!r}: expected NAME=VALUE")
        if name not in fields:
            import difflib

            near = difflib.get_close_matches(name, fields, n=3)
            raise InputError(f"--set {name}: no such setting" + (f" (did you mean {', '.join(near)}?)" if near
                                                                 else "; the README's settings table lists them"))
        try:
            value: Any = json.loads(text)
        except json.JSONDecodeError:
            value = text
        out[name] = _typed(name, fields[name], value)
    try:
        DEFAULT.replace(**out)
    except (TypeError, ValueError) as exc:
        raise InputError(f"--set: {exc}") from exc
    return out
