"""Vehicle profiles: the speeds a mission may command — horizontal cruise, climb and descent rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from missionplanner.errors import InputError

__all__ = ["PROFILES", "VehicleProfile", "vehicle_profile"]


@dataclass(frozen=True)
class VehicleProfile:
    """Speed limits of one vehicle, m/s.

    Parameters
    ----------
    name
        Preset name or ``"custom"``.
    cruise_speed
        Horizontal speed of level legs.
    climb_rate, descent_rate
        Largest vertical speed up and down (both positive).
    """

    name: str
    cruise_speed: float
    climb_rate: float
    descent_rate: float

    def __post_init__(self) -> None:
        for key in ("cruise_speed", "climb_rate", "descent_rate"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise InputError(f"vehicle profile {self.name!r}: {key} must be a positive number of m/s, "
                                 f"got {value!r}")
            object.__setattr__(self, key, float(value))

    def vertical_limit(self, dz: float) -> float:
        """The rate limit that applies to a vertical change ``dz`` (climb if > 0, else descent)."""
        return self.climb_rate if dz > 0 else self.descent_rate


#: Presets (cruise / climb / descent, m/s): the paper's III-C2 values, ArduCopter's WPNAV_SPEED,
#: WPNAV_SPEED_UP, WPNAV_SPEED_DN defaults, and PX4's MPC_XY_CRUISE, MPC_Z_V_AUTO_UP, MPC_Z_V_AUTO_DN.
PROFILES: dict[str, VehicleProfile] = {
    "paper": VehicleProfile("paper", 14.0, 2.0, 1.0),
    "arducopter": VehicleProfile("arducopter", 10.0, 2.5, 1.5),
    "px4": VehicleProfile("px4", 5.0, 3.0, 1.5),
}


def vehicle_profile(profile: str | VehicleProfile = "paper", *, cruise_speed: float | None = None,
                    climb_rate: float | None = None, descent_rate: float | None = None) -> VehicleProfile:
    """A preset or given profile, with any of its values overridden.

    Parameters
    ----------
    profile
        A `VehicleProfile` or the name of a preset in `PROFILES`.
    cruise_speed, climb_rate, descent_rate
        User values (m/s) that replace the preset's; each must be positive.

    Raises
    ------
    InputError
        For an unknown preset or a non-positive value.

    Examples
    --------
    >>> vehicle_profile("px4")
    VehicleProfile(name='px4', cruise_speed=5.0, climb_rate=3.0, descent_rate=1.5)
    >>> vehicle_profile("paper", cruise_speed=10).cruise_speed
    10.0
    """
    if isinstance(profile, VehicleProfile):
        base = profile
    elif isinstance(profile, str) and profile in PROFILES:
        base = PROFILES[profile]
    else:
        raise InputError(f"unknown vehicle profile {profile!r}; presets are {', '.join(PROFILES)}")
    changes = {k: v for k, v in (("cruise_speed", cruise_speed), ("climb_rate", climb_rate),
                                 ("descent_rate", descent_rate)) if v is not None}
    if not changes:
        return base
    return replace(base, name=base.name if base.name == "custom" else f"{base.name}+custom", **changes)
