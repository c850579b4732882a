"""What an ArduPlane-like endpoint does with each message a companion sends: two dispatch tables.

:data:`MESSAGE_HANDLERS` maps a MAVLink message id to its handler, :data:`COMMAND_HANDLERS`
a MAV_CMD to its handler; nothing else decides what a message does. Every message comes
through :func:`handle_message`: from a system not in ``companion_system_ids`` it is counted
and ignored; addressed to another system (or component) it is counted and ignored; with no
handler it is counted as unhandled. Handlers change the endpoint's :class:`ModeLogic` and
:class:`TelemetrySchedule` and return the messages to send.

Commands (ArduPlane/GCS_MAVLink_Plane.cpp, libraries/GCS_MAVLink/GCS_Common.cpp):

- COMMAND_LONG is converted to COMMAND_INT first, as ArduPilot does (:func:`command_from_long`:
  x, y scaled by 10⁷ and truncated for the location commands, frame GLOBAL_RELATIVE_ALT;
  DO_SET_HOME: GLOBAL). Every command addressed to us gets one COMMAND_ACK with its
  :class:`MavResult`, first, then what the command sends (MESSAGE_INTERVAL, the requested
  message, STATUSTEXT). A command with no handler: UNSUPPORTED.
- SET_MODE and MAV_CMD_DO_SET_MODE: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED needed (else
  UNSUPPORTED); a fixed-wing mode ACCEPTED, others FAILED. SET_MODE is acknowledged as
  command 11.
- SET_ATTITUDE_TARGET, GUIDED only (else counted, no reply), ArduPlane's inverted type_mask:
  bit 0 clear → roll from the quaternion, bit 1 → pitch, bit 7 clear → both; bit 6 clear →
  thrust as throttle in [0, 1]. Roll and pitch are stored as ArduPlane stores them, integer
  centidegrees truncated, the roll clipped to ROLL_LIMIT. A non-finite quaternion is counted
  and ignored.
- MAV_CMD_GUIDED_CHANGE_SPEED: GUIDED only (else FAILED), speed type airspeed only (else
  DENIED), airspeed in [min, max] (else FAILED), slewed at param3 m/s² (0: at once).
- MAV_CMD_GUIDED_CHANGE_ALTITUDE: GUIDED only (else FAILED), z = −1 or 0 DENIED, z truncated
  to cm; frames GLOBAL(_INT) AMSL, GLOBAL_RELATIVE_ALT(_INT) above home, others DENIED;
  param3 the climb rate (0: the vehicle's own).
- MAV_CMD_DO_CHANGE_SPEED: GUIDED, AVOID_ADSB or AUTO (else FAILED); airspeed type 0 within
  limits kept as whole cm/s (STATUSTEXT "Set airspeed N m/s" every time), −2 back to cruise;
  type 1 "Set groundspeed N"; a throttle in (0, 100] % accepted; else FAILED.
- MAV_CMD_SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE: see
  :mod:`cpf_guidance.standin.streams`.
- MAV_CMD_DO_REPOSITION (lat, lon in 10⁻⁷ deg): GUIDED (or any mode with the change-mode bit
  of param2) about the point, param3 > 0 the radius (≤ 65535 m), param4 ≠ 0
  counter-clockwise; other frames than GLOBAL(_RELATIVE_ALT)(_INT) DENIED.
- MAV_CMD_NAV_LOITER_UNLIM → LOITER, MAV_CMD_NAV_RETURN_TO_LAUNCH → RTL.
- MAV_CMD_COMPONENT_ARM_DISARM: arm; disarm while armed only with the force value 21196
  (else FAILED).
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import NamedTuple

from cpf_guidance.standin.modes import ModeLogic, PlaneMode
from cpf_guidance.standin.params import PlaneParams
from cpf_guidance.standin.streams import STREAMABLE_MESSAGE_IDS, TelemetrySchedule
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.telemetry import TelemetryInput

__all__ = [
    "MavResult",
    "EndpointCounters",
    "CommandInt",
    "Context",
    "COMMAND_HANDLERS",
    "MESSAGE_HANDLERS",
    "FORCE_DISARM_MAGIC",
    "command_from_long",
    "command_from_int",
    "handle_message",
    "roll_from_quaternion_rad",
]

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in flight
FORCE_DISARM_MAGIC = 21196.0


class MavResult(enum.IntEnum):
    """MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6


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


class CommandInt(NamedTuple):
    """A command in COMMAND_INT form (COMMAND_LONG converted as ArduPilot converts it).

    Immutable; a NamedTuple rather than a frozen dataclass because one is built per command
    and a frozen dataclass's ``__init__`` costs several times a tuple's.
    """

    command: int
    frame: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


class Context(NamedTuple):
    """What a handler works on: the endpoint's parts and the instant (autopilot ``t_us``,
    the aircraft's ``state`` then). Immutable, built once per step (a NamedTuple, as
    :class:`CommandInt`)."""

    params: PlaneParams
    modes: ModeLogic
    streams: TelemetrySchedule
    counters: EndpointCounters
    state: TelemetryInput
    t_us: int


#: handler(message, context) → messages to send
MessageHandler = Callable[[cpfmav.MAVLink_message, Context], list]
#: handler(command, context, messages to send after the ACK) → the ACK's result
CommandHandler = Callable[[CommandInt, Context, list], MavResult]


def roll_from_quaternion_rad(q: tuple[float, float, float, float]) -> float:
    """Euler roll of a quaternion (w, x, y, z), as ArduPilot's Quaternion::get_euler_roll."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


_LOCATION_COMMANDS_LONG = frozenset(
    {cpfmav.MAV_CMD_DO_REPOSITION, cpfmav.MAV_CMD_DO_SET_HOME, cpfmav.MAV_CMD_NAV_TAKEOFF}
)
_GLOBAL_FRAMES = (cpfmav.MAV_FRAME_GLOBAL, cpfmav.MAV_FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (
    cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)


def _to_int(x: float, scale: float = 1.0) -> int:
    """float → int32 as a C cast would (truncation), 0 for non-finite or out-of-range."""
    if not math.isfinite(x):
        return 0
    v = x * scale
    return int(v) if -(2**31) <= v < 2**31 else 0


def command_from_long(m: cpfmav.MAVLink_command_long_message) -> CommandInt:
    """COMMAND_LONG as ArduPilot converts it to COMMAND_INT (module docstring)."""
    scale = 1e7 if m.command in _LOCATION_COMMANDS_LONG else 1.0
    frame = (
        cpfmav.MAV_FRAME_GLOBAL
        if m.command == cpfmav.MAV_CMD_DO_SET_HOME
        else cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    )
    return CommandInt(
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


def command_from_int(m: cpfmav.MAVLink_command_int_message) -> CommandInt:
    return CommandInt(m.command, m.frame, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _for_us(p: PlaneParams, target_system: int, target_component: int | None = None) -> bool:
    if target_system not in (0, p.system_id):
        return False
    return target_component is None or target_component in (0, p.component_id)


def _ack(command: int, result: MavResult, msg: cpfmav.MAVLink_message):
    return cpfmav.MAVLink_command_ack_message(
        command, int(result), 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
    )


def _statustext(text: str):
    return cpfmav.MAVLink_statustext_message(cpfmav.MAV_SEVERITY_INFO, text.encode()[:50])


def _set_mode(base: int, custom: int, ctx: Context) -> MavResult:
    if base & cpfmav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        ok = ctx.modes.set_mode(custom, ctx.state, ctx.t_us)
        return MavResult.ACCEPTED if ok else MavResult.FAILED
    return MavResult.UNSUPPORTED


# -- the messages ------------------------------------------------------------------------------
def handle_message(msg: cpfmav.MAVLink_message, ctx: Context) -> list:
    """The messages to send in answer to ``msg`` (module docstring: sender, addressing,
    :data:`MESSAGE_HANDLERS`)."""
    if msg.get_srcSystem() not in ctx.params.companion_system_ids:
        ctx.counters.ignored_sender[msg.get_type()] += 1
        return []
    handler = MESSAGE_HANDLERS.get(msg.get_msgId())
    if handler is None:
        ctx.counters.unhandled[msg.get_type()] += 1
        return []
    return handler(msg, ctx)


def _command(cmd: CommandInt, msg: cpfmav.MAVLink_message, ctx: Context) -> list:
    extra: list = []
    result = COMMAND_HANDLERS.get(cmd.command, _unsupported)(cmd, ctx, extra)
    ctx.counters.commands[(cmd.command, result)] += 1
    return [_ack(cmd.command, result, msg), *extra]


def _on_command_long(msg: cpfmav.MAVLink_command_long_message, ctx: Context) -> list:
    if not _for_us(ctx.params, msg.target_system, msg.target_component):
        ctx.counters.not_for_us[msg.get_type()] += 1
        return []
    return _command(command_from_long(msg), msg, ctx)


def _on_command_int(msg: cpfmav.MAVLink_command_int_message, ctx: Context) -> list:
    if not _for_us(ctx.params, msg.target_system, msg.target_component):
        ctx.counters.not_for_us[msg.get_type()] += 1
        return []
    return _command(command_from_int(msg), msg, ctx)


def _on_set_mode(msg: cpfmav.MAVLink_set_mode_message, ctx: Context) -> list:
    if not _for_us(ctx.params, msg.target_system):
        ctx.counters.not_for_us[msg.get_type()] += 1
        return []
    result = _set_mode(msg.base_mode, msg.custom_mode, ctx)
    ctx.counters.commands[(cpfmav.MAVLINK_MSG_ID_SET_MODE, result)] += 1
    return [_ack(cpfmav.MAVLINK_MSG_ID_SET_MODE, result, msg)]


def _on_set_attitude_target(msg: cpfmav.MAVLink_set_attitude_target_message, ctx: Context
                            ) -> list:
    if not _for_us(ctx.params, msg.target_system, msg.target_component):
        ctx.counters.not_for_us[msg.get_type()] += 1
        return []
    modes = ctx.modes
    if modes.mode != PlaneMode.GUIDED:
        ctx.counters.ignored_outside_guided += 1
        return []
    q = tuple(msg.q)
    mask = (msg.type_mask ^ 0xFF) & 0xFF
    att = mask & 0b10000111
    if not _finite(*q):
        ctx.counters.invalid_attitude_targets += 1
        return []
    ctx.counters.attitude_targets += 1
    if att & 0b10000001 or att == 0b10000000:
        limit_cd = int(math.degrees(ctx.params.roll_limit_rad) * 100.0)
        cd = int(math.degrees(roll_from_quaternion_rad(q)) * 100.0)  # int32, truncated
        cd = max(-limit_cd, min(limit_cd, cd))
        modes.force_roll(math.radians(cd / 100.0), ctx.t_us)
    if att & 0b10000010 or att == 0b10000000:
        w, x, y, z = q
        sinp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
        cd = int(math.degrees(math.asin(sinp)) * 100.0)
        modes.force_pitch(math.radians(cd / 100.0), ctx.t_us)
    if mask & 0b01000000 and math.isfinite(msg.thrust):
        modes.force_throttle(min(max(msg.thrust, 0.0), 1.0), ctx.t_us)
    return []


def _on_heartbeat(msg: cpfmav.MAVLink_message, ctx: Context) -> list:
    return []  # the companion's heartbeat: nothing to answer


MESSAGE_HANDLERS: Mapping[int, MessageHandler] = MappingProxyType({
    cpfmav.MAVLINK_MSG_ID_COMMAND_LONG: _on_command_long,
    cpfmav.MAVLINK_MSG_ID_COMMAND_INT: _on_command_int,
    cpfmav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: _on_set_attitude_target,
    cpfmav.MAVLINK_MSG_ID_SET_MODE: _on_set_mode,
    cpfmav.MAVLINK_MSG_ID_HEARTBEAT: _on_heartbeat,
})


# -- the commands ------------------------------------------------------------------------------
def _unsupported(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    return MavResult.UNSUPPORTED


def _do_set_mode(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if not _finite(cmd.param1, cmd.param2):
        return MavResult.DENIED
    return _set_mode(int(cmd.param1), int(cmd.param2), ctx)


def _guided_change_speed(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    p = ctx.params
    if ctx.modes.mode != PlaneMode.GUIDED:
        return MavResult.FAILED
    if not _finite(cmd.param1) or int(cmd.param1) != cpfmav.SPEED_TYPE_AIRSPEED:
        return MavResult.DENIED
    speed = cmd.param2
    if not _finite(speed) or speed > p.airspeed_max_mps or speed < p.airspeed_min_mps:
        return MavResult.FAILED
    accel = cmd.param3 if _finite(cmd.param3) and cmd.param3 != 0.0 else None
    ctx.modes.change_guided_airspeed(speed, accel, ctx.t_us)
    return MavResult.ACCEPTED


def _guided_change_altitude(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if ctx.modes.mode != PlaneMode.GUIDED:
        return MavResult.FAILED
    z = cmd.z
    if not _finite(z) or z == -1.0 or z == 0.0:
        return MavResult.DENIED
    alt_cm = int(z * 100.0)
    if cmd.frame in _GLOBAL_FRAMES:
        alt = alt_cm / 100.0
    elif cmd.frame in _RELATIVE_FRAMES:
        alt = alt_cm / 100.0 + ctx.params.home.alt_msl_m
    else:
        return MavResult.DENIED  # terrain frames: no terrain database here
    rate = abs(cmd.param3) if _finite(cmd.param3) and cmd.param3 != 0.0 else None
    ctx.modes.change_guided_altitude(alt, rate)
    return MavResult.ACCEPTED


def _do_change_speed(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if ctx.modes.mode not in (PlaneMode.GUIDED, PlaneMode.AVOID_ADSB, PlaneMode.AUTO):
        return MavResult.FAILED
    p = ctx.params
    speed_type, speed, throttle = cmd.param1, cmd.param2, cmd.param3
    if not _finite(speed_type, speed):
        return MavResult.FAILED
    kind = int(speed_type)
    if kind == 0:
        if speed == -2.0:
            ctx.modes.change_speed_airspeed(None)
            return MavResult.ACCEPTED
        if p.airspeed_min_mps <= speed <= p.airspeed_max_mps:
            ctx.modes.change_speed_airspeed(int(speed * 100.0) / 100.0)  # int32 cm
            extra.append(_statustext(f"Set airspeed {int(speed)} m/s"))
            return MavResult.ACCEPTED
    elif kind == 1:
        extra.append(_statustext(f"Set groundspeed {int(speed)}"))
        return MavResult.ACCEPTED
    if _finite(throttle) and 0.0 < throttle <= 100.0:
        return MavResult.ACCEPTED  # cruise throttle: the stand-in has no TECS to tell
    return MavResult.FAILED


def _set_message_interval(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if not _finite(cmd.param1, cmd.param2):
        return MavResult.FAILED
    ok = ctx.streams.set_interval(int(cmd.param1), int(cmd.param2), ctx.t_us)
    return MavResult.ACCEPTED if ok else MavResult.FAILED


def _get_message_interval(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if not _finite(cmd.param1):
        return MavResult.DENIED
    mid = int(cmd.param1)
    interval = ctx.streams.reported_interval_us(mid)
    extra.append(cpfmav.MAVLink_message_interval_message(mid & 0xFFFF, interval))
    return MavResult.ACCEPTED


def _request_message(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if not _finite(cmd.param1) or int(cmd.param1) not in STREAMABLE_MESSAGE_IDS:
        return MavResult.FAILED
    extra.append(ctx.streams.message(int(cmd.param1), ctx.state, ctx.modes.mode,
                                     ctx.modes.armed))
    return MavResult.ACCEPTED


def _do_reposition(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    lat, lon = cmd.x * 1e-7, cmd.y * 1e-7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or not _finite(cmd.z):
        return MavResult.DENIED
    change_mode = _finite(cmd.param2) and int(cmd.param2) & 1  # ..._CHANGE_MODE
    if not (change_mode or ctx.modes.mode == PlaneMode.GUIDED):
        return MavResult.FAILED
    if cmd.frame in _GLOBAL_FRAMES:
        alt = cmd.z
    elif cmd.frame in _RELATIVE_FRAMES:
        alt = cmd.z + ctx.params.home.alt_msl_m
    else:
        return MavResult.DENIED
    ccw = _finite(cmd.param4) and cmd.param4 != 0.0
    radius = min(cmd.param3, 65535.0) if _finite(cmd.param3) and cmd.param3 > 0 else None
    ctx.modes.reposition(lat, lon, alt, not ccw, radius, ctx.state, ctx.t_us)
    return MavResult.ACCEPTED


def _nav_loiter_unlim(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    ctx.modes.set_mode(PlaneMode.LOITER, ctx.state, ctx.t_us)
    return MavResult.ACCEPTED


def _nav_return_to_launch(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    ctx.modes.set_mode(PlaneMode.RTL, ctx.state, ctx.t_us)
    return MavResult.ACCEPTED


def _component_arm_disarm(cmd: CommandInt, ctx: Context, extra: list) -> MavResult:
    if not _finite(cmd.param1):
        return MavResult.DENIED
    if cmd.param1 == 1.0:
        ctx.modes.armed = True
        return MavResult.ACCEPTED
    if cmd.param1 == 0.0:
        if ctx.modes.armed and cmd.param2 != FORCE_DISARM_MAGIC:
            return MavResult.FAILED  # flying: ArduPlane refuses an unforced disarm
        ctx.modes.armed = False
        return MavResult.ACCEPTED
    return MavResult.DENIED


COMMAND_HANDLERS: Mapping[int, CommandHandler] = MappingProxyType({
    cpfmav.MAV_CMD_DO_SET_MODE: _do_set_mode,
    cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED: _guided_change_speed,
    cpfmav.MAV_CMD_GUIDED_CHANGE_ALTITUDE: _guided_change_altitude,
    cpfmav.MAV_CMD_DO_CHANGE_SPEED: _do_change_speed,
    cpfmav.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    cpfmav.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    cpfmav.MAV_CMD_REQUEST_MESSAGE: _request_message,
    cpfmav.MAV_CMD_DO_REPOSITION: _do_reposition,
    cpfmav.MAV_CMD_NAV_LOITER_UNLIM: _nav_loiter_unlim,
    cpfmav.MAV_CMD_NAV_RETURN_TO_LAUNCH: _nav_return_to_launch,
    cpfmav.MAV_CMD_COMPONENT_ARM_DISARM: _component_arm_disarm,
})
