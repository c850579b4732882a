"""A sans-IO autopilot endpoint that behaves like ArduPlane towards a companion computer.

:class:`ArduPlaneEndpoint` is the MAVLink face of an autopilot stand-in. It takes decoded
MAVLink messages and the aircraft's state at simulated time ``t_us``, and returns the
messages to send (acknowledgements, telemetry due at ``t_us``, STATUSTEXT) and the
:class:`VehicleDemand` the vehicle's inner loops should fly. It owns no socket and reads no
clock: it is stepped by the caller's time (:meth:`ArduPlaneEndpoint.step`), so a session can
run it in lockstep or against the wall clock (DESIGN.md, "Time"). Bytes are the business of
:class:`cpf_guidance.wire.codec.LinkCodec`.

It copies ArduPlane (ArduPlane/GCS_MAVLink_Plane.cpp, mode_guided.cpp, mode.cpp,
commands_logic.cpp, libraries/GCS_MAVLink/GCS_Common.cpp; see docs/FACTS.md) in three parts,
each with its rules in its docstring:

- :mod:`cpf_guidance.standin.modes`: the flight mode (:class:`PlaneMode`, ArduPlane's
  numbers), what entering a mode resets, the 3 s lapse of a forced attitude
  (``guided_timeout_us``), the loiter about the guided point that follows
  (:class:`LoiterTarget`, :func:`loiter_roll_rad`), the airspeed target; the demand.
- :mod:`cpf_guidance.standin.commands`: one dispatch table of message handlers
  (COMMAND_LONG converted to COMMAND_INT as ArduPilot does, COMMAND_INT, SET_ATTITUDE_TARGET
  with ArduPlane's inverted type_mask, SET_MODE) and one of command handlers
  (GUIDED_CHANGE_SPEED, GUIDED_CHANGE_ALTITUDE, DO_CHANGE_SPEED, DO_SET_MODE, message
  intervals, REQUEST_MESSAGE, DO_REPOSITION, LOITER_UNLIM, RTL, ARM_DISARM), each answered
  with one COMMAND_ACK carrying a :class:`MavResult` (no handler: UNSUPPORTED).
- :mod:`cpf_guidance.standin.streams`: HEARTBEAT (MAV_TYPE_FIXED_WING,
  MAV_AUTOPILOT_ARDUPILOTMEGA, ``base_mode`` as ArduPlane builds it: 217 = armed GUIDED with
  stick mixing), GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD, SYSTEM_TIME and
  WIND at their intervals, quantized by :func:`cpf_guidance.wire.telemetry.quantize`.

The configuration is :class:`PlaneParams` (:mod:`cpf_guidance.standin.params`).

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

from collections.abc import Iterable
from dataclasses import dataclass

from cpf_guidance.standin.commands import (
    FORCE_DISARM_MAGIC,
    Context,
    EndpointCounters,
    MavResult,
    handle_message,
    roll_from_quaternion_rad,
)
from cpf_guidance.standin.modes import (
    DemandSource,
    LoiterTarget,
    ModeLogic,
    PlaneMode,
    VehicleDemand,
    base_mode,
    loiter_roll_rad,
)
from cpf_guidance.standin.params import DEFAULT_INTERVALS_US, Home, LapseLoiter, PlaneParams
from cpf_guidance.standin.streams import STREAMABLE_MESSAGE_IDS, TelemetrySchedule
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.telemetry import TelemetryInput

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
    "DEFAULT_INTERVALS_US",
    "FORCE_DISARM_MAGIC",
]


@dataclass(frozen=True, slots=True)
class StepOutput:
    """Messages to send (in order) and the demand after one step."""

    messages: tuple[cpfmav.MAVLink_message, ...]
    demand: VehicleDemand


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
        self._t_us = initial_state.t_us
        self._state = initial_state
        self._streams = TelemetrySchedule(params, self._t_us)
        self._modes = ModeLogic(params, initial_state, mode, armed)
        self._demand = self._modes.demand(initial_state, self._t_us)

    # -- read-only views -------------------------------------------------------------------
    @property
    def mode(self) -> PlaneMode:
        return self._modes.mode

    @property
    def armed(self) -> bool:
        return self._modes.armed

    @property
    def demand(self) -> VehicleDemand:
        """The demand computed by the last :meth:`step`."""
        return self._demand

    def interval_us(self, message_id: int) -> int:
        """Current stream interval of a message in µs (0: off)."""
        return self._streams.interval_us(message_id)

    def next_telemetry_due_us(self) -> int | None:
        """Earliest time at which a stream is due (None: every stream off).

        A real-time runner can sleep until then; a lockstep session steps every frame.
        """
        return self._streams.next_due_us(self._t_us)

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
        if inbound:  # () on a telemetry-only step
            ctx = Context(self.params, self._modes, self._streams, self.counters, state, t_us)
            for msg in inbound:
                out.extend(handle_message(msg, ctx))
        self._demand = self._modes.update_demand(state, t_us)
        out.extend(self._streams.due(t_us, state, self._modes.mode, self._modes.armed))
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
        return self._modes.set_mode(mode, state or self._state, self._t_us)
