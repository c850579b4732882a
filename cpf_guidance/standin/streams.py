"""The telemetry an ArduPlane-like endpoint streams: which messages, when, and how they are built.

Streamable: HEARTBEAT, SYSTEM_TIME, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT,
VFR_HUD, WIND (:data:`STREAMABLE_MESSAGE_IDS`). Each has an interval (µs, 0: off), from
``PlaneParams.default_intervals_us`` at boot. A message with interval I > 0 is due at
``t_us ≥ next_due``; once sent, ``next_due += I``, or ``t_us + I`` when that would still be
in the past (a step that skipped several periods sends once, not a burst).

MAV_CMD_SET_MESSAGE_INTERVAL's interval is rounded as ArduPilot stores it, whole ms:
0 → the default, −1 → off, < 1 ms → 1 ms, > 60 s → 60 s, else truncated to ms; the message
is then due at once. GET_MESSAGE_INTERVAL reports the interval, −1 for off, 0 for a message
that cannot be streamed.

The messages are built from :func:`cpf_guidance.wire.telemetry.quantize` of the
(estimated) state, the same fields for every message of one instant; HEARTBEAT from the
mode (:func:`cpf_guidance.standin.modes.base_mode`).
"""

from __future__ import annotations

from cpf_guidance.standin.modes import PlaneMode, base_mode
from cpf_guidance.standin.params import PlaneParams
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import telemetry_to_mavlink
from cpf_guidance.wire.telemetry import TelemetryFrame, TelemetryInput, quantize

__all__ = ["STREAMABLE_MESSAGE_IDS", "TelemetrySchedule", "heartbeat_message"]

#: Messages the endpoint can stream (and send on MAV_CMD_REQUEST_MESSAGE), in sending order.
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


def heartbeat_message(mode: PlaneMode, armed: bool, stick_mixing: bool
                      ) -> cpfmav.MAVLink_heartbeat_message:
    """HEARTBEAT as ArduPlane sends it: fixed wing, ArduPilot, its mode and arming state."""
    return cpfmav.MAVLink_heartbeat_message(
        cpfmav.MAV_TYPE_FIXED_WING,
        cpfmav.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode(mode, armed, stick_mixing),
        int(mode),
        cpfmav.MAV_STATE_ACTIVE if armed else cpfmav.MAV_STATE_STANDBY,
        3,
    )


class TelemetrySchedule:
    """The stream intervals of one endpoint and when each message is next due (mutable).

    Parameters
    ----------
    params : the endpoint's configuration (default intervals, UNIX epoch of SYSTEM_TIME).
    t0_us : the autopilot time at which every default stream is first due.
    """

    def __init__(self, params: PlaneParams, t0_us: int) -> None:
        self.params = params
        self._intervals_us: dict[int, int] = dict(params.default_intervals_us)
        self._next_due_us: dict[int, int] = {mid: t0_us for mid in self._intervals_us}
        self._earliest_us = self._earliest()

    def _earliest(self) -> int | None:
        """The earliest next-due time of a stream that is on (None: every stream off)."""
        due = [self._next_due_us[m] for m, i in self._intervals_us.items() if i > 0]
        return min(due) if due else None

    def interval_us(self, message_id: int) -> int:
        """Current stream interval of a message in µs (0: off)."""
        return self._intervals_us.get(message_id, 0)

    def reported_interval_us(self, message_id: int) -> int:
        """MESSAGE_INTERVAL's value: the interval, −1 when off, 0 when not streamable."""
        if message_id not in STREAMABLE_MESSAGE_IDS:
            return 0
        return self._intervals_us.get(message_id, 0) or -1

    def next_due_us(self, t_us: int) -> int | None:
        """Earliest time at which a stream is due, given the time now (None: all off)."""
        due = [self._next_due_us.get(m, t_us) for m, i in self._intervals_us.items() if i > 0]
        return min(due) if due else None

    def set_interval(self, message_id: int, interval_us: int, t_us: int) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL at ``t_us`` (rounding in the module docstring);
        False when the message cannot be streamed."""
        if message_id not in STREAMABLE_MESSAGE_IDS:
            return False
        if interval_us == 0:
            interval_ms = dict(self.params.default_intervals_us).get(message_id, 0) // 1000
        elif interval_us == -1:
            interval_ms = 0
        elif interval_us < 1000:
            interval_ms = 1
        elif interval_us > 60_000_000:
            interval_ms = 60_000
        else:
            interval_ms = interval_us // 1000
        self._intervals_us[message_id] = interval_ms * 1000
        self._next_due_us[message_id] = t_us
        self._earliest_us = self._earliest()
        return True

    def message(self, message_id: int, state: TelemetryInput, mode: PlaneMode, armed: bool,
                frame: TelemetryFrame | None = None) -> cpfmav.MAVLink_message:
        """One streamable message now (``frame``: the instant's quantized fields, if known)."""
        if message_id == cpfmav.MAVLINK_MSG_ID_HEARTBEAT:
            return heartbeat_message(mode, armed, self.params.stick_mixing)
        if frame is None:
            frame = quantize(state, self.params.unix_epoch_us)
        return telemetry_to_mavlink(frame.parts()[_PART_INDEX[message_id]])

    def due(self, t_us: int, state: TelemetryInput, mode: PlaneMode, armed: bool
            ) -> list[cpfmav.MAVLink_message]:
        """The messages due at ``t_us``, in :data:`STREAMABLE_MESSAGE_IDS` order; each
        sent one is next due an interval later."""
        earliest = self._earliest_us
        if earliest is None or t_us < earliest:
            return []  # nothing due (the common case of a second step at one instant)
        out = []
        frame = None
        for mid in STREAMABLE_MESSAGE_IDS:
            interval = self._intervals_us.get(mid, 0)
            if interval <= 0:
                continue
            due = self._next_due_us.get(mid, t_us)
            if t_us < due:
                continue
            if mid != cpfmav.MAVLINK_MSG_ID_HEARTBEAT and frame is None:
                frame = quantize(state, self.params.unix_epoch_us)
            out.append(self.message(mid, state, mode, armed, frame))
            due += interval
            self._next_due_us[mid] = due if due > t_us else t_us + interval
        self._earliest_us = self._earliest()
        return out
