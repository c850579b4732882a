"""ArduPlane's flight modes as the stand-in keeps them: the mode, its targets, the lapse, loiter.

:class:`ModeLogic` holds what ArduPlane's ``Mode`` objects and ``plane.guided_state`` hold
for a companion in GUIDED (ArduPlane/mode.cpp, mode_guided.cpp, Attitude.cpp), and turns it
into the :class:`VehicleDemand` the vehicle's inner loops fly. Its rules:

- Entering a mode (``Mode::enter``) clears the forced attitude, the guided airspeed and
  altitude targets and the DO_CHANGE_SPEED airspeed; the navigation point becomes where the
  aircraft is (RTL: over home at RTL_ALTITUDE), at WP_LOITER_RAD. Setting the current mode
  again changes nothing; Q-modes, INITIALISING and unknown numbers are refused.
- A forced axis (roll, pitch, throttle) lapses ``guided_timeout_us`` after its last command:
  fresh while ``t_us − t_command_us < guided_timeout_us``.
- In GUIDED with a fresh roll the companion decides the roll (:attr:`DemandSource.COMPANION`);
  when it lapses GUIDED loiters about the navigation point (:class:`LapseLoiter` says which
  point), and so do LOITER, CIRCLE, AUTO, TAKEOFF, AVOID_ADSB, THERMAL, AUTOLAND and RTL;
  the manual and fly-by-wire modes hold wings level (sticks centred).
- Airspeed target (``Plane::calc_airspeed_errors``): in GUIDED with a GUIDED_CHANGE_SPEED
  target it slews towards that target at ``accel`` m/s² (0: jumps there), clipped to
  [airspeed_min, airspeed_max]; in GUIDED or AUTO with a DO_CHANGE_SPEED airspeed, that
  airspeed; otherwise the cruise airspeed. EAS, m/s.

:func:`loiter_roll_rad` turns a :class:`LoiterTarget` into a bank angle. Times are the
autopilot's, integer µs. Nothing here reads a clock or parses a message (that is
:mod:`cpf_guidance.standin.commands`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from cpf_guidance.core.frozen import builder
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.core.types import G_MPS2
from cpf_guidance.standin.params import LapseLoiter, PlaneParams
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.arduplane import PlaneMode
from cpf_guidance.wire.telemetry import TelemetryInput, f32

__all__ = [
    "PlaneMode",
    "DemandSource",
    "LoiterTarget",
    "VehicleDemand",
    "ModeLogic",
    "FIXED_WING_MODES",
    "WINGS_LEVEL_MODES",
    "base_mode",
    "loiter_roll_rad",
]


class DemandSource(enum.Enum):
    """Who decides the roll in a :class:`VehicleDemand`."""

    COMPANION = "companion"  # forced roll from SET_ATTITUDE_TARGET
    LOITER = "loiter"  # autopilot navigation about a point
    WINGS_LEVEL = "wings_level"  # manual / fly-by-wire modes, sticks centred


#: The manual and fly-by-wire modes: wings level with the sticks centred.
WINGS_LEVEL_MODES = frozenset(
    {
        PlaneMode.MANUAL,
        PlaneMode.STABILIZE,
        PlaneMode.TRAINING,
        PlaneMode.ACRO,
        PlaneMode.FBWA,
        PlaneMode.FBWB,
        PlaneMode.CRUISE,
        PlaneMode.AUTOTUNE,
    }
)
#: The modes a fixed-wing ArduPlane accepts (no Q-modes, not INITIALISING): the wings-level
#: ones and those that navigate (here: loiter about a point).
FIXED_WING_MODES = WINGS_LEVEL_MODES | {
    PlaneMode.CIRCLE,
    PlaneMode.AUTO,
    PlaneMode.RTL,
    PlaneMode.LOITER,
    PlaneMode.TAKEOFF,
    PlaneMode.AVOID_ADSB,
    PlaneMode.GUIDED,
    PlaneMode.THERMAL,
    PlaneMode.AUTOLAND,
}


@dataclass(frozen=True, slots=True)
class LoiterTarget:
    """Loiter about (lat, lon) at ``radius_m``, clockwise seen from above when ``clockwise``."""

    lat_deg: float
    lon_deg: float
    radius_m: float
    clockwise: bool


@dataclass(frozen=True, slots=True)
class VehicleDemand:
    """What the vehicle's inner loops should fly now.

    Attributes
    ----------
    mode : the flight mode.
    source : who decides the roll.
    roll_rad : the forced roll (COMPANION) or 0 (WINGS_LEVEL); None when ``loiter`` decides.
    loiter : the loiter the autopilot navigates (LOITER), else None.
    airspeed_mps : target airspeed, EAS (m/s).
    altitude_msl_m : target altitude, m AMSL.
    climb_rate_mps : the rate at which to approach ``altitude_msl_m``; None: the vehicle's own.
    pitch_rad, throttle_frac : forced pitch / throttle (SET_ATTITUDE_TARGET); None: the
        vehicle's own energy control.
    """

    mode: PlaneMode
    source: DemandSource
    roll_rad: float | None
    loiter: LoiterTarget | None
    airspeed_mps: float
    altitude_msl_m: float
    climb_rate_mps: float | None = None
    pitch_rad: float | None = None
    throttle_frac: float | None = None

    def roll_command_rad(self, state: TelemetryInput, roll_limit_rad: float) -> float:
        """The bank angle to hold now: the forced roll, or :func:`loiter_roll_rad`."""
        if self.roll_rad is not None:
            return self.roll_rad
        assert self.loiter is not None
        north, east, _ = tangent_plane(self.loiter.lat_deg, self.loiter.lon_deg
                                       ).geodetic_to_local(state.lat_deg, state.lon_deg, 0.0)
        return loiter_roll_rad(
            north,
            east,
            state.vn_mps,
            state.ve_mps,
            self.loiter.radius_m,
            self.loiter.clockwise,
            roll_limit_rad,
        )


_new_demand = builder(VehicleDemand)  # VehicleDemand(...) without the frozen __init__'s cost


def base_mode(mode: PlaneMode, armed: bool, stick_mixing: bool = True) -> int:
    """HEARTBEAT.base_mode as ArduPlane computes it (GCS_MAVLINK_Plane::base_mode)."""
    b = 0
    if mode in (PlaneMode.MANUAL, PlaneMode.TRAINING, PlaneMode.ACRO, PlaneMode.QACRO):
        b = cpfmav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    elif mode in (
        PlaneMode.STABILIZE,
        PlaneMode.FBWA,
        PlaneMode.AUTOTUNE,
        PlaneMode.FBWB,
        PlaneMode.QSTABILIZE,
        PlaneMode.QHOVER,
        PlaneMode.QLOITER,
        PlaneMode.QLAND,
        PlaneMode.QAUTOTUNE,
        PlaneMode.CRUISE,
    ):
        b = cpfmav.MAV_MODE_FLAG_STABILIZE_ENABLED
    elif mode != PlaneMode.INITIALISING:
        b = cpfmav.MAV_MODE_FLAG_GUIDED_ENABLED | cpfmav.MAV_MODE_FLAG_STABILIZE_ENABLED
    if mode not in (PlaneMode.MANUAL, PlaneMode.INITIALISING):
        b |= cpfmav.MAV_MODE_FLAG_STABILIZE_ENABLED
    if stick_mixing and mode != PlaneMode.INITIALISING:
        b |= cpfmav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if armed and mode != PlaneMode.INITIALISING:
        b |= cpfmav.MAV_MODE_FLAG_SAFETY_ARMED
    return b | cpfmav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def loiter_roll_rad(
    north_m: float,
    east_m: float,
    vn_mps: float,
    ve_mps: float,
    radius_m: float,
    clockwise: bool,
    roll_limit_rad: float,
    *,
    k_orbit: float = 2.0,
    k_course_per_s: float = 0.6,
) -> float:
    """Bank angle that captures and holds a circle of ``radius_m`` about the origin.

    A vector-field orbit law (Nelson et al., 2007), not ArduPilot's L1 controller. With the
    aircraft at (north, east) from the centre, d its distance, γ = atan2(east, north) its
    bearing from the centre and λ = +1 clockwise (−1 counter-clockwise):

        χ_d = γ + λ (π/2 + atan(k_orbit (d − R) / R))      desired course
        χ̇_c = λ V / max(d, R) + k_course (χ_d − χ)          course rate (wrapped error)
        φ   = atan(V χ̇_c / g), clipped to ±roll_limit

    V and χ are the ground speed and course. Far outside, χ_d points at the centre; on the
    circle it is the tangent and φ → atan(V²/(g R)) (the bank needed to hold it).
    """
    r = abs(radius_m)
    lam = 1.0 if clockwise else -1.0
    d = math.hypot(north_m, east_m)
    gamma = math.atan2(east_m, north_m)
    chi_d = gamma + lam * (math.pi / 2.0 + math.atan(k_orbit * (d - r) / r))
    v = max(math.hypot(vn_mps, ve_mps), 1.0)
    chi = math.atan2(ve_mps, vn_mps)
    chi_rate = lam * v / max(d, r) + k_course_per_s * _wrap_pi(chi_d - chi)
    phi = math.atan(v * chi_rate / G_MPS2)
    return max(-roll_limit_rad, min(roll_limit_rad, phi))


class ModeLogic:
    """The flight mode of one autopilot, its targets, and the demand they make (mutable).

    Parameters
    ----------
    params : the endpoint's frozen configuration.
    initial_state : the aircraft's state at ``initial_state.t_us`` (fixes the navigation
        point of the initial mode).
    mode, armed : the initial flight mode and arming state.
    """

    def __init__(self, params: PlaneParams, initial_state: TelemetryInput, mode: PlaneMode,
                 armed: bool) -> None:
        self.params = params
        self.armed = armed
        self.mode = PlaneMode.INITIALISING
        self.enter(mode, initial_state, initial_state.t_us)
        self._airspeed_target_mps = params.airspeed_cruise_mps

    # -- mode changes ----------------------------------------------------------------------
    def set_mode(self, mode: int, state: TelemetryInput, t_us: int) -> bool:
        """Switch to mode number ``mode`` (True if it is a fixed-wing mode); the current
        mode again changes nothing."""
        try:
            new = PlaneMode(mode)
        except ValueError:
            return False
        if new not in FIXED_WING_MODES:
            return False
        if new == self.mode:
            return True  # ArduPlane: already in that mode, nothing changes
        self.enter(new, state, t_us)
        return True

    def enter(self, mode: PlaneMode, state: TelemetryInput, t_us: int) -> None:
        """``Mode::enter``: reset external guidance and targets, navigate about here (RTL:
        over home at RTL_ALTITUDE)."""
        p = self.params
        self.mode = mode
        self._forced_roll: tuple[float, int] | None = None  # (value, t_us of the command)
        self._forced_pitch: tuple[float, int] | None = None
        self._forced_throttle: tuple[float, int] | None = None
        self._guided_airspeed: float | None = None
        self._guided_accel = 0.0
        self._guided_airspeed_t_us = t_us
        self._change_speed_airspeed: float | None = None
        self._guided_alt: tuple[float, float | None] | None = None  # (alt AMSL, rate)
        here = (state.lat_deg, state.lon_deg, state.alt_msl_m)
        if mode == PlaneMode.RTL:
            self._nav_point = (
                p.home.lat_deg,
                p.home.lon_deg,
                p.home.alt_msl_m + p.rtl_altitude_rel_m,
            )
        else:
            self._nav_point = here
        self._nav_radius_m = abs(p.loiter_radius_m)
        self._nav_clockwise = p.loiter_radius_m > 0

    # -- targets set by commands -----------------------------------------------------------
    def force_roll(self, roll_rad: float, t_us: int) -> None:
        self._forced_roll = (roll_rad, t_us)

    def force_pitch(self, pitch_rad: float, t_us: int) -> None:
        self._forced_pitch = (pitch_rad, t_us)

    def force_throttle(self, throttle_frac: float, t_us: int) -> None:
        self._forced_throttle = (throttle_frac, t_us)

    def change_guided_airspeed(self, airspeed_mps: float, accel_mps2: float | None,
                               t_us: int) -> None:
        """GUIDED_CHANGE_SPEED: slew to ``airspeed_mps`` at ``accel_mps2`` from ``t_us``
        (None: at once). A target equal to the current one in float32 cm/s changes nothing."""
        if self._guided_airspeed is not None and f32(airspeed_mps * 100.0) == f32(
            self._guided_airspeed * 100.0
        ):
            return
        self._guided_airspeed = airspeed_mps
        self._guided_airspeed_t_us = t_us
        if accel_mps2 is not None:
            accel = abs(accel_mps2)
            self._guided_accel = -accel if airspeed_mps < self._airspeed_target_mps else accel
        else:  # "as fast as possible" (ArduPlane: 1000 m/s²): at once
            self._guided_accel = 0.0
            self._airspeed_target_mps = airspeed_mps

    def change_guided_altitude(self, altitude_msl_m: float, climb_rate_mps: float | None
                               ) -> None:
        """GUIDED_CHANGE_ALTITUDE: hold ``altitude_msl_m``, approached at ``climb_rate_mps``
        (None: the vehicle's own rate)."""
        self._guided_alt = (altitude_msl_m, climb_rate_mps)

    def change_speed_airspeed(self, airspeed_mps: float | None) -> None:
        """DO_CHANGE_SPEED: the airspeed of GUIDED and AUTO (None: back to cruise)."""
        self._change_speed_airspeed = airspeed_mps

    def reposition(self, lat_deg: float, lon_deg: float, alt_msl_m: float, clockwise: bool,
                   radius_m: float | None, state: TelemetryInput, t_us: int) -> None:
        """DO_REPOSITION: GUIDED about (lat, lon, alt), at ``radius_m`` (None: as it was)."""
        self.set_mode(PlaneMode.GUIDED, state, t_us)
        self._nav_point = (lat_deg, lon_deg, alt_msl_m)
        self._nav_clockwise = clockwise
        if radius_m is not None:
            self._nav_radius_m = radius_m

    # -- the demand ------------------------------------------------------------------------
    def update_demand(self, state: TelemetryInput, t_us: int) -> VehicleDemand:
        """Move the airspeed target to ``t_us`` (module docstring), then :meth:`demand`."""
        p = self.params
        if self.mode == PlaneMode.GUIDED and self._guided_airspeed is not None:
            dt_s = (t_us - self._guided_airspeed_t_us) / 1e6
            self._guided_airspeed_t_us = t_us
            tgt = self._airspeed_target_mps + dt_s * self._guided_accel
            if self._guided_accel > 0:
                tgt = min(self._guided_airspeed, tgt)
            else:
                tgt = max(self._guided_airspeed, tgt)
            self._airspeed_target_mps = min(max(tgt, p.airspeed_min_mps), p.airspeed_max_mps)
        elif (
            self.mode in (PlaneMode.GUIDED, PlaneMode.AUTO)
            and self._change_speed_airspeed is not None
        ):
            self._airspeed_target_mps = self._change_speed_airspeed
        else:
            self._airspeed_target_mps = p.airspeed_cruise_mps
        return self.demand(state, t_us)

    def _fresh(self, forced: tuple[float, int] | None, t_us: int) -> float | None:
        if forced is None:
            return None
        value, t_cmd_us = forced
        return value if t_us - t_cmd_us < self.params.guided_timeout_us else None

    def demand(self, state: TelemetryInput, t_us: int) -> VehicleDemand:
        """The demand at ``t_us`` with the current airspeed target. Under
        ``LapseLoiter.CURRENT_POSITION`` the first call after the roll lapses re-centres the
        loiter where the aircraft is."""
        p = self.params
        mode = self.mode
        alt = self._nav_point[2]
        climb: float | None = None
        pitch = throttle = None
        if mode == PlaneMode.GUIDED:
            if self._guided_alt is not None:
                alt, climb = self._guided_alt
            roll = self._fresh(self._forced_roll, t_us)
            pitch = self._fresh(self._forced_pitch, t_us)
            throttle = self._fresh(self._forced_throttle, t_us)
            if roll is not None:
                return _new_demand(
                    mode,
                    DemandSource.COMPANION,
                    roll,
                    None,
                    self._airspeed_target_mps,
                    alt,
                    climb,
                    pitch,
                    throttle,
                )
            if p.lapse_loiter == LapseLoiter.CURRENT_POSITION and self._forced_roll is not None:
                # re-centre once at the lapse, then keep that point
                self._nav_point = (state.lat_deg, state.lon_deg, self._nav_point[2])
                self._forced_roll = None
        elif mode in WINGS_LEVEL_MODES:
            return _new_demand(
                mode, DemandSource.WINGS_LEVEL, 0.0, None, self._airspeed_target_mps, alt
            )
        loiter = LoiterTarget(
            self._nav_point[0], self._nav_point[1], self._nav_radius_m, self._nav_clockwise
        )
        return _new_demand(
            mode,
            DemandSource.LOITER,
            None,
            loiter,
            self._airspeed_target_mps,
            alt,
            climb,
            pitch,
            throttle,
        )
