"""A sans-IO autopilot endpoint that behaves like ArduPlane towards a companion computer.

:class:`ArduPlaneEndpoint` is the MAVLink face of an autopilot stand-in. It takes decoded
MAVLink messages and the aircraft's state at simulated time ``t_us``, and returns the
messages to send (acknowledgements, telemetry due at ``t_us``, STATUSTEXT) and the
:class:`VehicleDemand` the vehicle's inner loops should fly. It owns no socket and reads no
clock: it is stepped by the caller's time (:meth:`ArduPlaneEndpoint.step`), so a session can
run it in lockstep or against the wall clock (DESIGN.md, "Time"). Bytes are the business of
:class:`cpf_guidance.wire.codec.LinkCodec`.

What it copies from ArduPlane (ArduPlane/GCS_MAVLink_Plane.cpp, mode_guided.cpp, mode.cpp,
commands_logic.cpp, libraries/GCS_MAVLink/GCS_Common.cpp; see docs/FACTS.md):

- HEARTBEAT: MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, ``custom_mode`` = ArduPlane's
  mode number (:class:`PlaneMode`), ``base_mode`` built as ArduPlane builds it (217 = armed
  GUIDED with stick mixing), system_status ACTIVE when armed.
- Streams GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD, SYSTEM_TIME, WIND and
  HEARTBEAT, quantized by :func:`cpf_guidance.wire.telemetry.quantize`, at intervals set with
  MAV_CMD_SET_MESSAGE_INTERVAL (µs → whole ms as ArduPilot: 0 = default, −1 = off,
  < 1 ms → 1 ms, > 60 s → 60 s), queried with MAV_CMD_GET_MESSAGE_INTERVAL, one-shot with
  MAV_CMD_REQUEST_MESSAGE (ACK first, then the message).
- COMMAND_ACK for every COMMAND_LONG and COMMAND_INT addressed to it (COMMAND_LONG is
  converted to COMMAND_INT first, as ArduPilot does), and for SET_MODE (command id 11).
  Unknown commands: MAV_RESULT_UNSUPPORTED.
- SET_ATTITUDE_TARGET, GUIDED only (ignored, without reply, in any other mode), with
  ArduPlane's inverted type_mask: bit 0 clear → roll from the quaternion, bit 1 → pitch,
  bit 2 → yaw (not used by a plane), bit 7 clear → all three; bit 6 clear → thrust as
  throttle. 198 = roll only, leaving altitude and airspeed to the autopilot. The roll is
  stored as ArduPlane stores it, integer centidegrees truncated, clipped to the roll limit.
  Each forced axis lapses 3 s after its last command (``guided_timeout_us``).
- When the forced roll lapses, GUIDED navigates: it loiters about the guided point (where
  the aircraft was when GUIDED was entered, or a DO_REPOSITION point) at WP_LOITER_RAD,
  reported as :class:`LoiterTarget`; :func:`loiter_roll_rad` turns that into a roll.
- MAV_CMD_GUIDED_CHANGE_SPEED (43000): GUIDED only (else FAILED), speed type 0 only (else
  DENIED), airspeed in [airspeed_min, airspeed_max] (else FAILED, as current ArduPlane;
  releases before mid-2023 answered DENIED), slewed at param3 m/s² from the command's time
  (0, ArduPlane's 1000 m/s²: at once); no timeout, cleared by a mode change.
- MAV_CMD_GUIDED_CHANGE_ALTITUDE (43001): GUIDED only (else FAILED); z = −1 or 0 DENIED;
  frames GLOBAL(_INT) (AMSL) and GLOBAL_RELATIVE_ALT(_INT) (above home); param3 the climb
  rate (0: as fast as possible).
- MAV_CMD_DO_CHANGE_SPEED (178): GUIDED or AUTO only (else FAILED); airspeed within limits
  (kept as whole cm/s, truncated, like ArduPlane's new_airspeed_cm) sends STATUSTEXT
  "Set airspeed N m/s" every time (this floods a link at guidance rate); −2 restores the
  cruise airspeed; speed type 1 "Set groundspeed N"; throttle 1..100 % accepted; otherwise
  FAILED.
- SET_MODE and MAV_CMD_DO_SET_MODE: needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (else
  UNSUPPORTED); fixed-wing modes accepted, Q-modes/INITIALISING/unknown FAILED; setting the
  current mode again changes nothing. Entering a mode clears forced attitude, the guided
  airspeed and altitude targets and the DO_CHANGE_SPEED airspeed (Mode::enter).
- MAV_CMD_DO_REPOSITION (COMMAND_INT), MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_RETURN_TO_LAUNCH,
  MAV_CMD_COMPONENT_ARM_DISARM (disarm in flight only with the force value 21196).

Airspeeds are equivalent airspeed (EAS), as ArduPlane's: ``TelemetryInput.airspeed_mps``
(VFR_HUD), the GUIDED_CHANGE_SPEED and DO_CHANGE_SPEED targets, the limits and the
:class:`VehicleDemand` airspeed (:mod:`cpf_guidance.standin.aircraft` converts to and from the
true airspeed the vehicle flies).

Differences (not yet copied): no parameters protocol, missions, fences, failsafes,
MAV_CMD_GUIDED_CHANGE_HEADING (answered UNSUPPORTED), TECS (the vehicle's altitude/airspeed
holds stand in for it), terrain frames (DENIED), ArduPilot's L1 loiter controller
(:func:`loiter_roll_rad` is a vector-field law), stick input; non-GUIDED modes are crude:
LOITER, CIRCLE, AUTO, TAKEOFF, AVOID_ADSB, THERMAL, AUTOLAND loiter about the point of mode
entry, RTL loiters over home at RTL altitude, the manual and fly-by-wire modes hold wings
level (sticks centred). Only the configured companion system ids are obeyed (ArduPilot obeys
any GCS); everything else is counted and ignored.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

from cpf_guidance.core.types import G_MPS2
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import telemetry_to_mavlink
from cpf_guidance.wire.telemetry import (
    TelemetryInput,
    f32,
    quantize,
)

__all__ = [
    "PlaneMode",
    "MavResult",
    "LapseLoiter",
    "DemandSource",
    "Home",
    "PlaneParams",
    "LoiterTarget",
    "VehicleDemand",
    "StepOutput",
    "EndpointCounters",
    "ArduPlaneEndpoint",
    "base_mode",
    "loiter_roll_rad",
    "roll_from_quaternion_rad",
    "STREAMABLE_MESSAGE_IDS",
]

FORCE_DISARM_MAGIC = 21196.0


class PlaneMode(enum.IntEnum):
    """ArduPlane's flight mode numbers (HEARTBEAT.custom_mode)."""

    MANUAL = 0
    CIRCLE = 1
    STABILIZE = 2
    TRAINING = 3
    ACRO = 4
    FBWA = 5
    FBWB = 6
    CRUISE = 7
    AUTOTUNE = 8
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    AVOID_ADSB = 14
    GUIDED = 15
    INITIALISING = 16
    QSTABILIZE = 17
    QHOVER = 18
    QLOITER = 19
    QLAND = 20
    QRTL = 21
    QAUTOTUNE = 22
    QACRO = 23
    THERMAL = 24
    LOITER_ALT_QLAND = 25
    AUTOLAND = 26


class MavResult(enum.IntEnum):
    """MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6


class LapseLoiter(enum.Enum):
    """Where GUIDED loiters once the companion's roll lapses."""

    GUIDED_POINT = "guided_point"  # ArduPlane: the guided waypoint (position at GUIDED entry)
    CURRENT_POSITION = "current_position"  # a variant: where the aircraft is at the lapse


class DemandSource(enum.Enum):
    """Who decides the roll in a :class:`VehicleDemand`."""

    COMPANION = "companion"  # forced roll from SET_ATTITUDE_TARGET
    LOITER = "loiter"  # autopilot navigation about a point
    WINGS_LEVEL = "wings_level"  # manual / fly-by-wire modes, sticks centred


_FIXED_WING_MODES = frozenset(
    {
        PlaneMode.MANUAL,
        PlaneMode.CIRCLE,
        PlaneMode.STABILIZE,
        PlaneMode.TRAINING,
        PlaneMode.ACRO,
        PlaneMode.FBWA,
        PlaneMode.FBWB,
        PlaneMode.CRUISE,
        PlaneMode.AUTOTUNE,
        PlaneMode.AUTO,
        PlaneMode.RTL,
        PlaneMode.LOITER,
        PlaneMode.TAKEOFF,
        PlaneMode.AVOID_ADSB,
        PlaneMode.GUIDED,
        PlaneMode.THERMAL,
        PlaneMode.AUTOLAND,
    }
)
_WINGS_LEVEL_MODES = frozenset(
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

#: Messages the endpoint can stream (and send on MAV_CMD_REQUEST_MESSAGE).
STREAMABLE_MESSAGE_IDS = (
    cpfmav.MAVLINK_MSG_ID_HEARTBEAT,
    cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME,
    cpfmav.MAVLINK_MSG_ID_ATTITUDE,
    cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    cpfmav.MAVLINK_MSG_ID_VFR_HUD,
    cpfmav.MAVLINK_MSG_ID_WIND,
)
_PART_INDEX = {  # position in TelemetryFrame.parts()
    cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0,
    cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1,
    cpfmav.MAVLINK_MSG_ID_ATTITUDE: 2,
    cpfmav.MAVLINK_MSG_ID_VFR_HUD: 3,
    cpfmav.MAVLINK_MSG_ID_WIND: 4,
    cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME: 5,
}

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


@dataclass(frozen=True, slots=True)
class StepOutput:
    """Messages to send (in order) and the demand after one step."""

    messages: tuple[cpfmav.MAVLink_message, ...]
    demand: VehicleDemand


@dataclass(slots=True)
class EndpointCounters:
    """Running totals (mutable, owned by the endpoint)."""

    ignored_sender: Counter = field(default_factory=Counter)  # msg type → count
    not_for_us: Counter = field(default_factory=Counter)  # addressed to another system
    ignored_outside_guided: int = 0  # SET_ATTITUDE_TARGET outside GUIDED
    unhandled: Counter = field(default_factory=Counter)  # msg type → count (no handler)
    commands: Counter = field(default_factory=Counter)  # (command id, MavResult) → count
    attitude_targets: int = 0  # SET_ATTITUDE_TARGET accepted
    invalid_attitude_targets: int = 0  # non-finite quaternion


# ---------------------------------------------------------------------------------------------
# Pure functions
# ---------------------------------------------------------------------------------------------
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


def roll_from_quaternion_rad(q: tuple[float, float, float, float]) -> float:
    """Euler roll of a quaternion (w, x, y, z), as ArduPilot's Quaternion::get_euler_roll."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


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


# ---------------------------------------------------------------------------------------------
# The endpoint
# ---------------------------------------------------------------------------------------------
@dataclass(slots=True)
class _Command:
    """A command in COMMAND_INT form (COMMAND_LONG converted as ArduPilot converts it)."""

    command: int
    frame: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


_LOCATION_COMMANDS_LONG = frozenset(
    {cpfmav.MAV_CMD_DO_REPOSITION, cpfmav.MAV_CMD_DO_SET_HOME, cpfmav.MAV_CMD_NAV_TAKEOFF}
)


def _to_int(x: float, scale: float = 1.0) -> int:
    """float → int32 as a C cast would (truncation), 0 for non-finite or out-of-range."""
    if not math.isfinite(x):
        return 0
    v = x * scale
    return int(v) if -(2**31) <= v < 2**31 else 0


def _command_from_long(m: cpfmav.MAVLink_command_long_message) -> _Command:
    scale = 1e7 if m.command in _LOCATION_COMMANDS_LONG else 1.0
    frame = (
        cpfmav.MAV_FRAME_GLOBAL
        if m.command == cpfmav.MAV_CMD_DO_SET_HOME
        else cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    )
    return _Command(
        m.command,
        frame,
        m.param1,
        m.param2,
        m.param3,
        m.param4,
        _to_int(m.param5, scale),
        _to_int(m.param6, scale),
        m.param7,
    )


def _command_from_int(m: cpfmav.MAVLink_command_int_message) -> _Command:
    return _Command(m.command, m.frame, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class ArduPlaneEndpoint:
    """ArduPlane-in-GUIDED-like MAVLink endpoint of one aircraft; stepped by simulated time.

    Parameters
    ----------
    params : the frozen configuration.
    initial_state : the aircraft's state at ``initial_state.t_us`` (the guided point of an
        initial GUIDED mode, the loiter centre of an initial LOITER, ...).
    mode : initial flight mode (stand-ins start airborne in GUIDED).
    armed : initial arming state.

    Use :meth:`step` once per simulation frame: it handles the messages received since the
    last step (in order), updates the demand, and returns what to send.
    """

    def __init__(
        self,
        params: PlaneParams,
        initial_state: TelemetryInput,
        mode: PlaneMode = PlaneMode.GUIDED,
        armed: bool = True,
    ) -> None:
        self.params = params
        self.counters = EndpointCounters()
        self._armed = armed
        self._t_us = initial_state.t_us
        self._state = initial_state
        self._intervals_us: dict[int, int] = dict(params.default_intervals_us)
        self._next_due_us: dict[int, int] = {mid: self._t_us for mid in self._intervals_us}
        self._mode = PlaneMode.INITIALISING
        self._enter_mode(mode, initial_state)
        self._airspeed_target_mps = params.airspeed_cruise_mps
        self._demand = self._compute_demand(initial_state)

    # -- read-only views -------------------------------------------------------------------
    @property
    def mode(self) -> PlaneMode:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def demand(self) -> VehicleDemand:
        """The demand computed by the last :meth:`step`."""
        return self._demand

    def interval_us(self, message_id: int) -> int:
        """Current stream interval of a message in µs (0: off)."""
        return self._intervals_us.get(message_id, 0)

    def next_telemetry_due_us(self) -> int | None:
        """Earliest time at which a stream is due (None: every stream off).

        A real-time runner can sleep until then; a lockstep session steps every frame.
        """
        due = [self._next_due_us.get(m, self._t_us) for m, i in self._intervals_us.items() if i > 0]
        return min(due) if due else None

    # -- stepping --------------------------------------------------------------------------
    def step(
        self,
        t_us: int,
        state: TelemetryInput,
        inbound: Iterable[cpfmav.MAVLink_message] = (),
    ) -> StepOutput:
        """Advance to ``t_us``: handle ``inbound`` in order, then emit the telemetry due.

        ``state`` is the aircraft's (estimated) state at ``t_us``. Times must not go
        backwards. Replies come before telemetry in the returned messages.
        """
        if t_us < self._t_us:
            raise ValueError(f"time went backwards: {t_us} < {self._t_us}")
        self._t_us = t_us
        self._state = state
        out: list[cpfmav.MAVLink_message] = []
        for msg in inbound:
            out.extend(self._handle(msg, state))
        self._demand = self._update_demand(state)
        out.extend(self._telemetry_due(state))
        return StepOutput(tuple(out), self._demand)

    def set_mode(
        self, mode: PlaneMode, t_us: int | None = None, state: TelemetryInput | None = None
    ) -> bool:
        """Change mode as a pilot or a script would (True if the mode is valid).

        ``state`` (default: the last stepped state) fixes the guided or loiter point.
        """
        if t_us is not None:
            if t_us < self._t_us:
                raise ValueError("time went backwards")
            self._t_us = t_us
        return self._set_mode(mode, state or self._state)

    # -- mode logic ------------------------------------------------------------------------
    def _set_mode(self, mode: int, state: TelemetryInput) -> bool:
        try:
            new = PlaneMode(mode)
        except ValueError:
            return False
        if new not in _FIXED_WING_MODES:
            return False
        if new == self._mode:
            return True  # ArduPlane: already in that mode, nothing changes
        self._enter_mode(new, state)
        return True

    def _enter_mode(self, mode: PlaneMode, state: TelemetryInput) -> None:
        p = self.params
        self._mode = mode
        # Mode::enter: reset external guidance and targets
        self._forced_roll: tuple[float, int] | None = None
        self._forced_pitch: tuple[float, int] | None = None
        self._forced_throttle: tuple[float, int] | None = None
        self._guided_airspeed: float | None = None
        self._guided_accel = 0.0
        self._guided_airspeed_t_us = self._t_us
        self._change_speed_airspeed: float | None = None
        self._guided_alt: tuple[float, float] | None = None  # (alt AMSL, rate)
        here = (state.lat_deg, state.lon_deg, state.alt_msl_m)
        clockwise = p.loiter_radius_m > 0
        if mode == PlaneMode.RTL:
            self._nav_point = (
                p.home.lat_deg,
                p.home.lon_deg,
                p.home.alt_msl_m + p.rtl_altitude_rel_m,
            )
        else:
            self._nav_point = here
        self._nav_radius_m = abs(p.loiter_radius_m)
        self._nav_clockwise = clockwise

    def _update_demand(self, state: TelemetryInput) -> VehicleDemand:
        p = self.params
        # airspeed target (Plane::calc_airspeed_errors)
        if self._mode == PlaneMode.GUIDED and self._guided_airspeed is not None:
            dt_s = (self._t_us - self._guided_airspeed_t_us) / 1e6
            self._guided_airspeed_t_us = self._t_us
            tgt = self._airspeed_target_mps + dt_s * self._guided_accel
            if self._guided_accel > 0:
                tgt = min(self._guided_airspeed, tgt)
            else:
                tgt = max(self._guided_airspeed, tgt)
            self._airspeed_target_mps = min(max(tgt, p.airspeed_min_mps), p.airspeed_max_mps)
        elif (
            self._mode in (PlaneMode.GUIDED, PlaneMode.AUTO)
            and self._change_speed_airspeed is not None
        ):
            self._airspeed_target_mps = self._change_speed_airspeed
        else:
            self._airspeed_target_mps = p.airspeed_cruise_mps
        return self._compute_demand(state)

    def _fresh(self, forced: tuple[float, int] | None) -> float | None:
        if forced is None:
            return None
        value, t_us = forced
        return value if self._t_us - t_us < self.params.guided_timeout_us else None

    def _compute_demand(self, state: TelemetryInput) -> VehicleDemand:
        p = self.params
        mode = self._mode
        alt = self._nav_point[2]
        climb: float | None = None
        pitch = throttle = None
        if mode == PlaneMode.GUIDED:
            if self._guided_alt is not None:
                alt, climb = self._guided_alt
            roll = self._fresh(self._forced_roll)
            pitch = self._fresh(self._forced_pitch)
            throttle = self._fresh(self._forced_throttle)
            if roll is not None:
                return VehicleDemand(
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
        elif mode in _WINGS_LEVEL_MODES:
            return VehicleDemand(
                mode, DemandSource.WINGS_LEVEL, 0.0, None, self._airspeed_target_mps, alt
            )
        loiter = LoiterTarget(
            self._nav_point[0], self._nav_point[1], self._nav_radius_m, self._nav_clockwise
        )
        return VehicleDemand(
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

    # -- message handling ------------------------------------------------------------------
    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.params.system_id):
            return False
        return target_component is None or target_component in (0, self.params.component_id)

    def _handle(self, msg: cpfmav.MAVLink_message, state: TelemetryInput) -> list:
        mtype = msg.get_type()
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if src_sys not in self.params.companion_system_ids:
            self.counters.ignored_sender[mtype] += 1
            return []
        mid = msg.get_msgId()
        if mid == cpfmav.MAVLINK_MSG_ID_COMMAND_LONG:
            if not self._for_us(msg.target_system, msg.target_component):
                self.counters.not_for_us[mtype] += 1
                return []
            return self._command(_command_from_long(msg), src_sys, src_comp, state)
        if mid == cpfmav.MAVLINK_MSG_ID_COMMAND_INT:
            if not self._for_us(msg.target_system, msg.target_component):
                self.counters.not_for_us[mtype] += 1
                return []
            return self._command(_command_from_int(msg), src_sys, src_comp, state)
        if mid == cpfmav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
            if not self._for_us(msg.target_system, msg.target_component):
                self.counters.not_for_us[mtype] += 1
                return []
            self._set_attitude_target(msg)
            return []
        if mid == cpfmav.MAVLINK_MSG_ID_SET_MODE:
            if not self._for_us(msg.target_system):
                self.counters.not_for_us[mtype] += 1
                return []
            result = self._set_mode_common(msg.base_mode, msg.custom_mode, state)
            self.counters.commands[(cpfmav.MAVLINK_MSG_ID_SET_MODE, result)] += 1
            return [self._ack(cpfmav.MAVLINK_MSG_ID_SET_MODE, result, src_sys, src_comp)]
        if mid == cpfmav.MAVLINK_MSG_ID_HEARTBEAT:
            return []
        self.counters.unhandled[mtype] += 1
        return []

    def _ack(self, command: int, result: MavResult, sys_id: int, comp_id: int):
        return cpfmav.MAVLink_command_ack_message(command, int(result), 0, 0, sys_id, comp_id)

    def _set_mode_common(self, base: int, custom: int, state: TelemetryInput) -> MavResult:
        if base & cpfmav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MavResult.ACCEPTED if self._set_mode(custom, state) else MavResult.FAILED
        return MavResult.UNSUPPORTED

    def _set_attitude_target(self, msg: cpfmav.MAVLink_set_attitude_target_message) -> None:
        if self._mode != PlaneMode.GUIDED:
            self.counters.ignored_outside_guided += 1
            return
        q = tuple(msg.q)
        mask = (msg.type_mask ^ 0xFF) & 0xFF
        att = mask & 0b10000111
        now = self._t_us
        if not _finite(*q):
            self.counters.invalid_attitude_targets += 1
            return
        self.counters.attitude_targets += 1
        if att & 0b10000001 or att == 0b10000000:
            limit_cd = int(math.degrees(self.params.roll_limit_rad) * 100.0)
            cd = int(math.degrees(roll_from_quaternion_rad(q)) * 100.0)  # int32, truncated
            cd = max(-limit_cd, min(limit_cd, cd))
            self._forced_roll = (math.radians(cd / 100.0), now)
        if att & 0b10000010 or att == 0b10000000:
            w, x, y, z = q
            sinp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
            cd = int(math.degrees(math.asin(sinp)) * 100.0)
            self._forced_pitch = (math.radians(cd / 100.0), now)
        if mask & 0b01000000 and math.isfinite(msg.thrust):
            self._forced_throttle = (min(max(msg.thrust, 0.0), 1.0), now)

    def _command(self, cmd: _Command, src_sys: int, src_comp: int, state: TelemetryInput) -> list:
        extra: list = []
        result = self._command_result(cmd, state, extra)
        self.counters.commands[(cmd.command, result)] += 1
        return [self._ack(cmd.command, result, src_sys, src_comp), *extra]

    def _command_result(self, cmd: _Command, state: TelemetryInput, extra: list) -> MavResult:
        p = self.params
        c = cmd.command
        guided = self._mode == PlaneMode.GUIDED
        if c == cpfmav.MAV_CMD_DO_SET_MODE:
            if not _finite(cmd.param1, cmd.param2):
                return MavResult.DENIED
            return self._set_mode_common(int(cmd.param1), int(cmd.param2), state)
        if c == cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED:
            if not guided:
                return MavResult.FAILED
            if not _finite(cmd.param1) or int(cmd.param1) != cpfmav.SPEED_TYPE_AIRSPEED:
                return MavResult.DENIED
            speed = cmd.param2
            if not _finite(speed) or speed > p.airspeed_max_mps or speed < p.airspeed_min_mps:
                return MavResult.FAILED
            if self._guided_airspeed is not None and f32(speed * 100.0) == f32(
                self._guided_airspeed * 100.0
            ):
                return MavResult.ACCEPTED
            self._guided_airspeed = speed
            self._guided_airspeed_t_us = self._t_us
            if _finite(cmd.param3) and cmd.param3 != 0.0:
                accel = abs(cmd.param3)
                self._guided_accel = -accel if speed < self._airspeed_target_mps else accel
            else:  # "as fast as possible" (ArduPlane: 1000 m/s²): at once
                self._guided_accel = 0.0
                self._airspeed_target_mps = speed
            return MavResult.ACCEPTED
        if c == cpfmav.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            if not guided:
                return MavResult.FAILED
            z = cmd.z
            if not _finite(z) or z == -1.0 or z == 0.0:
                return MavResult.DENIED
            alt_cm = int(z * 100.0)
            if cmd.frame in (cpfmav.MAV_FRAME_GLOBAL, cpfmav.MAV_FRAME_GLOBAL_INT):
                alt = alt_cm / 100.0
            elif cmd.frame in (
                cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ):
                alt = alt_cm / 100.0 + p.home.alt_msl_m
            else:
                return MavResult.DENIED  # terrain frames: no terrain database here
            rate = abs(cmd.param3) if _finite(cmd.param3) and cmd.param3 != 0.0 else None
            self._guided_alt = (alt, rate)
            return MavResult.ACCEPTED
        if c == cpfmav.MAV_CMD_DO_CHANGE_SPEED:
            if self._mode not in (PlaneMode.GUIDED, PlaneMode.AVOID_ADSB, PlaneMode.AUTO):
                return MavResult.FAILED
            return self._do_change_speed(cmd.param1, cmd.param2, cmd.param3, extra)
        if c == cpfmav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(cmd.param1, cmd.param2)
        if c == cpfmav.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not _finite(cmd.param1):
                return MavResult.DENIED
            mid = int(cmd.param1)
            if mid not in STREAMABLE_MESSAGE_IDS:
                interval = 0
            else:
                interval = self._intervals_us.get(mid, 0) or -1
            extra.append(cpfmav.MAVLink_message_interval_message(mid & 0xFFFF, interval))
            return MavResult.ACCEPTED
        if c == cpfmav.MAV_CMD_REQUEST_MESSAGE:
            if not _finite(cmd.param1) or int(cmd.param1) not in STREAMABLE_MESSAGE_IDS:
                return MavResult.FAILED
            extra.append(self._build(int(cmd.param1), state))
            return MavResult.ACCEPTED
        if c == cpfmav.MAV_CMD_DO_REPOSITION:
            return self._do_reposition(cmd, state)
        if c == cpfmav.MAV_CMD_NAV_LOITER_UNLIM:
            self._set_mode(PlaneMode.LOITER, state)
            return MavResult.ACCEPTED
        if c == cpfmav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._set_mode(PlaneMode.RTL, state)
            return MavResult.ACCEPTED
        if c == cpfmav.MAV_CMD_COMPONENT_ARM_DISARM:
            if not _finite(cmd.param1):
                return MavResult.DENIED
            if cmd.param1 == 1.0:
                self._armed = True
                return MavResult.ACCEPTED
            if cmd.param1 == 0.0:
                if self._armed and cmd.param2 != FORCE_DISARM_MAGIC:
                    return MavResult.FAILED  # flying: ArduPlane refuses an unforced disarm
                self._armed = False
                return MavResult.ACCEPTED
            return MavResult.DENIED
        return MavResult.UNSUPPORTED

    def _do_change_speed(
        self, speed_type: float, speed: float, throttle: float, extra: list
    ) -> MavResult:
        p = self.params
        if not _finite(speed_type, speed):
            return MavResult.FAILED
        kind = int(speed_type)
        if kind == 0:
            if speed == -2.0:
                self._change_speed_airspeed = None
                return MavResult.ACCEPTED
            if p.airspeed_min_mps <= speed <= p.airspeed_max_mps:
                self._change_speed_airspeed = int(speed * 100.0) / 100.0  # int32 cm
                extra.append(self._statustext(f"Set airspeed {int(speed)} m/s"))
                return MavResult.ACCEPTED
        elif kind == 1:
            extra.append(self._statustext(f"Set groundspeed {int(speed)}"))
            return MavResult.ACCEPTED
        if _finite(throttle) and 0.0 < throttle <= 100.0:
            return MavResult.ACCEPTED  # cruise throttle: the stand-in has no TECS to tell
        return MavResult.FAILED

    def _do_reposition(self, cmd: _Command, state: TelemetryInput) -> MavResult:
        lat, lon = cmd.x * 1e-7, cmd.y * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or not _finite(cmd.z):
            return MavResult.DENIED
        change_mode = _finite(cmd.param2) and int(cmd.param2) & 1  # ..._CHANGE_MODE
        if not (change_mode or self._mode == PlaneMode.GUIDED):
            return MavResult.FAILED
        if cmd.frame in (cpfmav.MAV_FRAME_GLOBAL, cpfmav.MAV_FRAME_GLOBAL_INT):
            alt = cmd.z
        elif cmd.frame in (
            cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        ):
            alt = cmd.z + self.params.home.alt_msl_m
        else:
            return MavResult.DENIED
        self._set_mode(PlaneMode.GUIDED, state)
        self._nav_point = (lat, lon, alt)
        ccw = _finite(cmd.param4) and cmd.param4 != 0.0
        self._nav_clockwise = not ccw
        if _finite(cmd.param3) and cmd.param3 > 0:
            self._nav_radius_m = min(cmd.param3, 65535.0)
        return MavResult.ACCEPTED

    def _set_message_interval(self, param1: float, param2: float) -> MavResult:
        if not _finite(param1, param2):
            return MavResult.FAILED
        mid = int(param1)
        interval_us = int(param2)
        if mid not in STREAMABLE_MESSAGE_IDS:
            return MavResult.FAILED
        if interval_us == 0:
            interval_ms = dict(self.params.default_intervals_us).get(mid, 0) // 1000
        elif interval_us == -1:
            interval_ms = 0
        elif interval_us < 1000:
            interval_ms = 1
        elif interval_us > 60_000_000:
            interval_ms = 60_000
        else:
            interval_ms = interval_us // 1000
        self._intervals_us[mid] = interval_ms * 1000
        self._next_due_us[mid] = self._t_us
        return MavResult.ACCEPTED

    def _statustext(self, text: str):
        return cpfmav.MAVLink_statustext_message(cpfmav.MAV_SEVERITY_INFO, text.encode()[:50])

    # -- telemetry -------------------------------------------------------------------------
    def _heartbeat(self):
        return cpfmav.MAVLink_heartbeat_message(
            cpfmav.MAV_TYPE_FIXED_WING,
            cpfmav.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode(self._mode, self._armed, self.params.stick_mixing),
            int(self._mode),
            cpfmav.MAV_STATE_ACTIVE if self._armed else cpfmav.MAV_STATE_STANDBY,
            3,
        )

    def _build(self, mid: int, state: TelemetryInput, frame=None):
        if mid == cpfmav.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        if frame is None:
            frame = quantize(state, self.params.unix_epoch_us)
        return telemetry_to_mavlink(frame.parts()[_PART_INDEX[mid]])

    def _telemetry_due(self, state: TelemetryInput) -> list:
        out = []
        frame = None
        t = self._t_us
        for mid in STREAMABLE_MESSAGE_IDS:
            interval = self._intervals_us.get(mid, 0)
            if interval <= 0:
                continue
            due = self._next_due_us.get(mid, t)
            if t < due:
                continue
            if mid != cpfmav.MAVLINK_MSG_ID_HEARTBEAT and frame is None:
                frame = quantize(state, self.params.unix_epoch_us)
            out.append(self._build(mid, state, frame))
            due += interval
            self._next_due_us[mid] = due if due > t else t + interval
        return out
