"""The frozen configuration of an ArduPlane-like endpoint: its parameters, home, stream rates.

ArduPlane parameter names are given in brackets. Airspeeds are equivalent airspeed (EAS,
m/s), as ArduPlane's; angles in radians; times in integer µs.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from cpf_guidance.wire import cpfmav

__all__ = ["Home", "LapseLoiter", "PlaneParams", "DEFAULT_INTERVALS_US"]


class LapseLoiter(enum.Enum):
    """Where GUIDED loiters once the companion's roll lapses."""

    GUIDED_POINT = "guided_point"  # ArduPlane: the guided waypoint (position at GUIDED entry)
    CURRENT_POSITION = "current_position"  # a variant: where the aircraft is at the lapse


#: (message id, interval µs) streamed from boot [SRn_* rates]; the others are off.
DEFAULT_INTERVALS_US: tuple[tuple[int, int], ...] = (
    (cpfmav.MAVLINK_MSG_ID_HEARTBEAT, 1_000_000),
    (cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME, 1_000_000),
    (cpfmav.MAVLINK_MSG_ID_ATTITUDE, 250_000),
    (cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 250_000),
    (cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 250_000),
    (cpfmav.MAVLINK_MSG_ID_VFR_HUD, 250_000),
    (cpfmav.MAVLINK_MSG_ID_WIND, 1_000_000),
)


@dataclass(frozen=True, slots=True)
class Home:
    """The home location (RTL target, the reference of relative altitudes)."""

    lat_deg: float
    lon_deg: float
    alt_msl_m: float


@dataclass(frozen=True, slots=True)
class PlaneParams:
    """Frozen configuration of one endpoint (ArduPlane parameter names in brackets).

    Attributes
    ----------
    system_id, component_id : the autopilot's MAVLink identity.
    companion_system_ids : systems whose messages are obeyed; others are counted, ignored.
    home : home location.
    airspeed_min_mps, airspeed_max_mps, airspeed_cruise_mps : [AIRSPEED_MIN, AIRSPEED_MAX,
        AIRSPEED_CRUISE], EAS (m/s).
    roll_limit_rad : [ROLL_LIMIT_DEG].
    loiter_radius_m : [WP_LOITER_RAD]; negative loiters counter-clockwise.
    rtl_altitude_rel_m : [RTL_ALTITUDE], above home.
    guided_timeout_us : lapse of a forced attitude axis [GUIDED_TIMEOUT], µs.
    stick_mixing : [STICK_MIXING] ≠ 0: sets MAV_MODE_FLAG_MANUAL_INPUT_ENABLED.
    lapse_loiter : where GUIDED loiters when the forced roll lapses.
    default_intervals_us : (message id, interval µs) streamed from start; others are off.
    unix_epoch_us : UNIX time of boot for SYSTEM_TIME, None when unknown (sends 0).
    """

    system_id: int
    companion_system_ids: frozenset[int]
    home: Home
    component_id: int = 1
    airspeed_min_mps: float = 9.0
    airspeed_max_mps: float = 22.0
    airspeed_cruise_mps: float = 12.0
    roll_limit_rad: float = math.radians(45.0)
    loiter_radius_m: float = 60.0
    rtl_altitude_rel_m: float = 100.0
    guided_timeout_us: int = 3_000_000
    stick_mixing: bool = True
    lapse_loiter: LapseLoiter = LapseLoiter.GUIDED_POINT
    default_intervals_us: tuple[tuple[int, int], ...] = DEFAULT_INTERVALS_US
    unix_epoch_us: int | None = None

    def __post_init__(self) -> None:
        if not self.airspeed_min_mps <= self.airspeed_cruise_mps <= self.airspeed_max_mps:
            raise ValueError("need airspeed_min <= airspeed_cruise <= airspeed_max")
        if not 0.0 < self.roll_limit_rad < math.pi / 2:
            raise ValueError("roll_limit_rad must be in (0, pi/2)")
        if self.loiter_radius_m == 0.0:
            raise ValueError("loiter_radius_m must not be 0")
