"""The companion's logic, sans-IO: MAVLink from the autopilot in, guidance commands out.

A :class:`CompanionCore` wraps one :class:`~cpf_guidance.core.agent.Agent`. It is what the
``cpf companion`` process runs between its sockets, and what the in-process simulation runs
against the same autopilot stand-in without sockets, so both fly with the same numbers.

- On start it asks for the streams it needs at the guidance rate (MAV_CMD_SET_MESSAGE_INTERVAL:
  GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, LOCAL_POSITION_NED, WIND; SYSTEM_TIME at 1 Hz).
- A frame is due when a GLOBAL_POSITION_INT with a new ``time_boot_ms`` has arrived (an
  ArduPlane-like stand-in sends it after the frame's other streams); the estimate comes from
  it and the latest ATTITUDE, VFR_HUD, WIND and LOCAL_POSITION_NED
  (:func:`~cpf_guidance.wire.telemetry.estimate_from_telemetry`).
- Its guidance and its time stamps run on a :class:`~cpf_guidance.companion.clock.TeamClock`
  (``CompanionConfig.clock``): the autopilot's clock (time_boot_ms, the default) or UNIX
  time learnt from SYSTEM_TIME (``unix``: what a real team flies on). Until the ``unix``
  time base is known a due frame runs no guidance (state WAITING_CLOCK, nothing sent), and
  a frame whose guidance time is not after the last step's (the time base jumped back, the
  autopilot rebooted) is held, never stepped backwards; both are counted. A frame is always
  named by its autopilot time (``CompanionStep.autopilot_us``: the lockstep's frame
  identity), whatever the guidance clock.
- Coordination news that comes while a frame runs no guidance (no time base yet) or
  while no telemetry comes (:meth:`CompanionCore.no_telemetry`) is held, and handed to the
  next step that runs, ahead of that step's own inbox.
- The autopilot's clock going back (a GLOBAL_POSITION_INT older than the last step's, an
  autopilot rebooted or a stale copy) is counted; on the autopilot clock that message is
  dropped (the guidance would step back), on the unix clock it is taken and the guidance
  holds until the time base moves on.
- The autopilot is lost after :data:`AUTOPILOT_TIMEOUT_US` of its own clock without
  telemetry (:meth:`CompanionCore.no_telemetry`: a lockstep tick, or the transport's
  estimate of the autopilot's time when it has heard nothing): it stops commanding and
  tells its neighbours (CPF_EVENT with LEAVING); telemetry coming back resumes it.
- Airspeeds: ArduPlane's (VFR_HUD.airspeed, GUIDED_CHANGE_SPEED) are equivalent airspeed
  (EAS); the guidance computes true airspeed (TAS). The core converts with the autopilot's
  own EAS2TAS when it reports one (AIRSPEED_AUTOCAL, sent while ArduPilot calibrates its
  airspeed sensor; used for ``EAS2TAS_FRESH_MS`` after it arrives), else with the ISA
  density at the altitude AMSL of GLOBAL_POSITION_INT
  (:func:`~cpf_guidance.core.atmosphere.eas2tas_isa`): the estimate's airspeed is
  VFR_HUD · eas2tas, the airspeed sent is the command / eas2tas.
- It never arms, takes off or changes mode: it engages when the autopilot's HEARTBEAT says
  GUIDED (ArduPlane custom_mode 15) and only then. Out of GUIDED it stops commanding and tells
  its neighbours it left (CPF_EVENT with LEAVING); back in GUIDED it rejoins.
- Engaged, it sends the roll at every guidance step (SET_ATTITUDE_TARGET, type_mask 198, roll
  only: altitude and airspeed stay with the autopilot), the airspeed with
  MAV_CMD_GUIDED_CHANGE_SPEED only when its value, rounded to ``airspeed_step_mps``, changes,
  and the altitude with MAV_CMD_GUIDED_CHANGE_ALTITUDE (AMSL) when it changes.
- A speed command stands only once the autopilot has accepted it: a COMMAND_ACK of
  GUIDED_CHANGE_SPEED with any final result but ACCEPTED is counted (``speed_refused``) and
  the airspeed is sent again, as is one left unanswered (``speed_unanswered``); either is
  retried at the first frame ``SPEED_RETRY_MS`` of the autopilot's clock (time_boot_ms,
  never the wall clock) after the last send, so a refusal costs at most that long and a
  lasting one (an airspeed outside the autopilot's limits) at most one command a period.
  An ack answers the oldest send not yet answered (an autopilot answers in order); the
  command stands when every send is answered and the last answer is ACCEPTED (a send again
  for want of an answer takes the older unanswered ones as lost).
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

from cpf_guidance.core.agent import Agent, AgentStatus
from cpf_guidance.core.atmosphere import eas2tas_isa
from cpf_guidance.core.frozen import builder
from cpf_guidance.core.types import CoordMessage, Outbound, seconds
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.arduplane import PlaneMode
from cpf_guidance.wire.codec import (
    guided_change_altitude, guided_change_speed, set_attitude_target_roll, set_message_interval,
    telemetry_from_mavlink,
)
from cpf_guidance.companion.clock import ClockMode, TeamClock
from cpf_guidance.wire.telemetry import (
    Attitude, GlobalPositionInt, LocalPositionNed, VfrHud, Wind, estimate_from_telemetry,
)

__all__ = ["EngageState", "CompanionConfig", "CompanionStep", "CompanionCore",
           "AUTOPILOT_TIMEOUT_US", "ONBOARD_COMPONENT_ID"]

EAS2TAS_FRESH_MS = 5000  # how long a reported EAS2TAS is used (autopilot ms)
EAS2TAS_RANGE = (0.5, 5.0)  # a reported EAS2TAS outside this is refused (and counted)
ONBOARD_COMPONENT_ID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
AUTOPILOT_TIMEOUT_US = 1_000_000  # the autopilot is lost after this much of its clock unheard
SPEED_RETRY_MS = 1000  # a refused or unanswered speed command is sent again after (autopilot ms)


#: where :meth:`CompanionCore.on_autopilot` keeps the latest of each telemetry message
_TELEMETRY_SLOT: dict[int, str] = {
    cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "_gpi",
    cpfmav.MAVLINK_MSG_ID_ATTITUDE: "_att",
    cpfmav.MAVLINK_MSG_ID_VFR_HUD: "_hud",
    cpfmav.MAVLINK_MSG_ID_WIND: "_wind",
    cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "_lpn",
}


class EngageState(enum.Enum):
    WAITING_TELEMETRY = "waiting_telemetry"
    WAITING_CLOCK = "waiting_clock"  # telemetry flows, the unix time base is not known yet
    WAITING_GUIDED = "waiting_guided"
    ENGAGED = "engaged"
    DISENGAGED = "disengaged"  # was engaged, the autopilot left GUIDED
    AUTOPILOT_LOST = "autopilot_lost"  # nothing heard from the autopilot for too long


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    aircraft_id: int
    guidance_rate_hz: float
    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    autopilot_system_id: int | None = None  # default: the aircraft id
    autopilot_component_id: int = 1
    airspeed_step_mps: float = 0.1
    altitude_step_m: float = 0.5
    clock: ClockMode = ClockMode.AUTOPILOT  # the guidance's time base (team_clock)

    @property
    def target_system(self) -> int:
        return self.aircraft_id if self.autopilot_system_id is None else self.autopilot_system_id


@dataclass(frozen=True, slots=True)
class CompanionStep:
    """One frame: what to send to the autopilot, what to send to the neighbours.

    ``t_us`` is the guidance time of the step (None: no guidance ran, the time base is
    unknown or went back); ``autopilot_us`` the autopilot's time of the frame
    (time_boot_ms · 1000), which names the frame towards the autopilot.
    """

    t_us: int | None
    to_autopilot: tuple[cpfmav.MAVLink_message, ...]
    to_neighbours: tuple[Outbound, ...]
    status: AgentStatus | None
    state: EngageState
    autopilot_us: int


@dataclass
class CompanionCounters:
    steps: int = 0
    roll_commands: int = 0
    speed_commands: int = 0
    altitude_commands: int = 0
    acks: Counter = field(default_factory=Counter)  # (command, result) → count
    dropped_before_engage: int = 0
    mode_changes: list[tuple[int, int]] = field(default_factory=list)  # (t_us, custom_mode)
    autopilot_lost: list[int] = field(default_factory=list)  # autopilot µs of each loss
    autopilot_back: list[int] = field(default_factory=list)  # autopilot µs of each recovery
    invalid_telemetry: int = 0  # steps skipped: the telemetry gave a non-finite estimate
    waiting_clock: int = 0  # frames without guidance: no time base yet (unix clock)
    clock_held: int = 0  # frames without guidance: the guidance time did not advance
    clock_backwards: int = 0  # GLOBAL_POSITION_INT older than the last step's
    eas2tas_refused: int = 0  # AIRSPEED_AUTOCAL with a non-finite or implausible EAS2TAS
    speed_refused: int = 0  # GUIDED_CHANGE_SPEED answered with a final result but ACCEPTED
    speed_unanswered: int = 0  # GUIDED_CHANGE_SPEED sent again for want of any answer


@dataclass
class _SpeedCommand:
    """The fate of the GUIDED_CHANGE_SPEED sends (see the module: a command stands once
    accepted): sends not yet answered, whether the last answer was ACCEPTED, when (autopilot
    ms) the last was sent."""

    pending: int = 0
    accepted: bool = False
    sent_ms: int | None = None

    def sent(self, now_ms: int, again: bool) -> None:
        """A send at ``now_ms``; ``again``: the same airspeed for want of an answer (the
        sends still unanswered are taken as lost, the next answer is this one's)."""
        self.pending = 1 if again else self.pending + 1
        self.accepted = False
        self.sent_ms = now_ms

    def answer(self, result: int) -> bool:
        """Take a COMMAND_ACK's result; True if it refuses the command. IN_PROGRESS is not
        an answer yet; an ack with no send outstanding (a duplicate) changes nothing."""
        if result == cpfmav.MAV_RESULT_IN_PROGRESS or self.pending == 0:
            return False
        self.pending -= 1
        self.accepted = result == cpfmav.MAV_RESULT_ACCEPTED
        return not self.accepted

    def retry_due(self, now_ms: int) -> bool:
        """True when the last send did not stand (refused, or not every send answered) and
        SPEED_RETRY_MS have passed since it."""
        if self.sent_ms is None or (self.accepted and self.pending == 0):
            return False
        return now_ms - self.sent_ms >= SPEED_RETRY_MS

    def forget(self) -> None:
        """Nothing sent stands any more (disengaged: the next engagement sends anew)."""
        self.pending, self.accepted, self.sent_ms = 0, False, None


_new_step = builder(CompanionStep)  # one per frame: without the frozen __init__'s cost


def _finite_estimate(est) -> bool:
    return math.isfinite(est.north_m + est.east_m + est.alt_m + est.vn_mps + est.ve_mps
                         + est.airspeed_mps + est.roll_rad + est.yaw_rad + est.wind_n_mps
                         + est.wind_e_mps)


class CompanionCore:
    """Sans-IO companion: feed it the autopilot's messages, poll it once they are drained."""

    def __init__(self, agent: Agent, config: CompanionConfig) -> None:
        self.agent = agent
        self.cfg = config
        self.state = EngageState.WAITING_TELEMETRY
        self.counters = CompanionCounters()
        self._mode: int | None = None
        self._gpi: GlobalPositionInt | None = None
        self._att: Attitude | None = None
        self._hud: VfrHud | None = None
        self._wind: Wind | None = None
        self._lpn: LocalPositionNed | None = None
        self._eas2tas_reported: tuple[float, int] | None = None  # (EAS2TAS, time_boot_ms)
        self._last_step_ms: int | None = None
        self._last_t_us: int | None = None  # guidance time of the last step run
        self.clock = TeamClock(config.clock)
        self._sent_airspeed: float | None = None
        self._speed = _SpeedCommand()
        self._sent_altitude: float | None = None
        self._ever_engaged = False
        self._heard_us: int | None = None  # autopilot µs of the last telemetry taken
        self._unheard_from_us: int | None = None  # first frame without telemetry, none heard
        self._held_news: list[CoordMessage] = []  # news no step has taken yet

    # ---------------------------------------------------------------- start
    def startup_messages(self) -> list[cpfmav.MAVLink_message]:
        """Stream requests for the guidance rate (send once, and again after a reconnect)."""
        period = int(round(1_000_000 / self.cfg.guidance_rate_hz))
        ts, tc = self.cfg.target_system, self.cfg.autopilot_component_id
        ids = (cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, cpfmav.MAVLINK_MSG_ID_ATTITUDE,
               cpfmav.MAVLINK_MSG_ID_VFR_HUD, cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
               cpfmav.MAVLINK_MSG_ID_WIND)
        out = [set_message_interval(mid, period, ts, tc) for mid in ids]
        out.append(set_message_interval(cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME, 1_000_000, ts, tc))
        return out

    # ---------------------------------------------------------------- input
    def on_autopilot(self, msg: cpfmav.MAVLink_message) -> bool:
        """Take one message from the autopilot (others' system ids are the caller's to drop);
        False if it was dropped: a GLOBAL_POSITION_INT older than the last step's on the
        autopilot clock (counted as ``clock_backwards`` on either clock), or a GCS's
        HEARTBEAT (a ground station is not the autopilot)."""
        mid = msg.get_msgId()
        slot = _TELEMETRY_SLOT.get(mid)
        if slot is not None:  # most of what comes: a frame's telemetry
            if mid == cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                last = self._last_step_ms
                if last is not None and msg.time_boot_ms < last:
                    self.counters.clock_backwards += 1
                    if self.cfg.clock is ClockMode.AUTOPILOT:
                        return False  # (unix: taken; the guidance holds until the base moves on)
                self._heard_us = int(msg.time_boot_ms) * 1000
            setattr(self, slot, telemetry_from_mavlink(msg))
            return True
        if mid == cpfmav.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.type == cpfmav.MAV_TYPE_GCS:
                return False
            self._mode = int(msg.custom_mode)
            return True
        if mid == cpfmav.MAVLINK_MSG_ID_COMMAND_ACK:
            self.counters.acks[(int(msg.command), int(msg.result))] += 1
            if int(msg.command) == cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED \
                    and self._speed.answer(int(msg.result)):
                self.counters.speed_refused += 1
            return True
        if mid == cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME:
            self.clock.on_system_time(int(msg.time_unix_usec), int(msg.time_boot_ms))
            return True
        if mid == cpfmav.MAVLINK_MSG_ID_AIRSPEED_AUTOCAL:
            r = float(msg.EAS2TAS)
            if math.isfinite(r) and EAS2TAS_RANGE[0] <= r <= EAS2TAS_RANGE[1]:
                at = self._gpi.time_boot_ms if self._gpi is not None else 0
                self._eas2tas_reported = (r, at)
            else:
                self.counters.eas2tas_refused += 1
        return True

    @property
    def autopilot_mode(self) -> int | None:
        """The custom_mode of the autopilot's last HEARTBEAT (None before any)."""
        return self._mode

    @property
    def heard_autopilot_us(self) -> int | None:
        """Autopilot time (µs, time_boot_ms · 1000) of the last telemetry taken (None
        before any)."""
        return self._heard_us

    def no_telemetry(self, autopilot_us: int, inbox: Iterable[CoordMessage] = ()
                     ) -> CompanionStep:
        """A frame at autopilot time ``autopilot_us`` came without telemetry (a lockstep
        tick; or, in real time, the transport's estimate of the autopilot's time when it
        has heard nothing). ``inbox`` is held for the next step. Once the autopilot's clock
        is :data:`AUTOPILOT_TIMEOUT_US` past the last telemetry (past the first such frame
        if none ever came), the autopilot is lost: see :meth:`autopilot_lost`."""
        self._held_news.extend(inbox)
        if self._heard_us is not None:
            since = self._heard_us
        else:
            if self._unheard_from_us is None:
                self._unheard_from_us = autopilot_us
            since = self._unheard_from_us
        if autopilot_us - since >= AUTOPILOT_TIMEOUT_US:
            return self.autopilot_lost(autopilot_us)
        return _new_step(None, (), (), None, self.state, autopilot_us)  # no guidance

    def autopilot_lost(self, autopilot_us: int) -> CompanionStep:
        """Nothing from the autopilot for too long (``autopilot_us``: the autopilot time
        reached): stop commanding, say so (state AUTOPILOT_LOST, and LEAVING to the
        neighbours, once), and resume when telemetry comes back."""
        out: list[Outbound] = []
        t_us = self.clock.guidance_us(autopilot_us)
        if self.state is not EngageState.AUTOPILOT_LOST:
            self.counters.autopilot_lost.append(autopilot_us)
            if self.state is EngageState.ENGAGED and t_us is not None:
                out = self.agent.disengage(t_us / 1_000_000)
            self.state = EngageState.AUTOPILOT_LOST
            self._sent_airspeed = self._sent_altitude = None
            self._speed.forget()
        return _new_step(t_us, (), tuple(out), None, self.state, autopilot_us)

    @property
    def eas2tas(self) -> float:
        """TAS/EAS now: the autopilot's recent EAS2TAS, else ISA at GLOBAL_POSITION_INT's
        altitude AMSL (1 before any position)."""
        gpi = self._gpi
        rep = self._eas2tas_reported
        if rep is not None and (gpi is None or gpi.time_boot_ms - rep[1] <= EAS2TAS_FRESH_MS):
            return rep[0]
        return 1.0 if gpi is None else eas2tas_isa(gpi.alt / 1000.0)

    @property
    def step_due(self) -> bool:
        """A frame is due (new telemetry); :meth:`poll` then returns a step, with or without
        guidance (see :attr:`due_t_us`)."""
        return (self._gpi is not None and self._att is not None and self._hud is not None
                and self._gpi.time_boot_ms != self._last_step_ms)

    @property
    def due_autopilot_us(self) -> int | None:
        """Autopilot time (µs, time_boot_ms · 1000) of the frame due now, None if none is."""
        return self._gpi.time_boot_ms * 1000 if self.step_due else None  # type: ignore[union-attr]

    @property
    def due_t_us(self) -> int | None:
        """Guidance time (µs) of the step :meth:`poll` would run now; None if no frame is
        due or if the due frame runs no guidance (no time base yet, or it did not advance)."""
        ap = self.due_autopilot_us
        return None if ap is None else self._guidance_us_of(ap)

    def _guidance_us_of(self, autopilot_us: int) -> int | None:
        """Guidance time (µs) of the due frame at ``autopilot_us``; None if it runs no
        guidance (no time base yet, or it did not advance)."""
        t = self.clock.guidance_us(autopilot_us)
        if t is None or (self._last_t_us is not None and t <= self._last_t_us):
            return None
        return t

    @property
    def last_step_ms(self) -> int | None:
        """time_boot_ms of the last step run (None before the first)."""
        return self._last_step_ms

    # ---------------------------------------------------------------- one step
    def poll(self, inbox: list[CoordMessage]) -> CompanionStep | None:
        """Run a guidance step if one is due; ``inbox`` holds the coordination messages
        received since the last step (the caller drains its socket first). News that no
        step takes (none due, or the due frame runs no guidance) is held for the next step
        that runs, and goes ahead of that step's inbox."""
        if not self.step_due:
            self._held_news.extend(inbox)
            return None
        gpi = self._gpi
        assert gpi is not None and self._att is not None and self._hud is not None
        now_ms = gpi.time_boot_ms
        ap_us = now_ms * 1000
        t_us = self._guidance_us_of(ap_us)  # due_t_us, the frame being due
        self._last_step_ms = now_ms
        if t_us is None:  # no guidance this frame: wait for the time base, never go back
            self._held_news.extend(inbox)
            if not self.clock.known:
                self.counters.waiting_clock += 1
                if self.state is EngageState.WAITING_TELEMETRY:
                    self.state = EngageState.WAITING_CLOCK
            else:
                self.counters.clock_held += 1
            return _new_step(None, (), (), None, self.state, ap_us)
        self._last_t_us = t_us
        if self._held_news:
            inbox = [*self._held_news, *inbox]
            self._held_news = []
        t_s = t_us / 1_000_000
        self.counters.steps += 1
        guided = self._mode == PlaneMode.GUIDED
        to_ap: list[cpfmav.MAVLink_message] = []
        out: list[Outbound] = []
        if self.state is EngageState.AUTOPILOT_LOST:
            self.counters.autopilot_back.append(ap_us)
            self.state = EngageState.DISENGAGED if self._ever_engaged else \
                EngageState.WAITING_GUIDED
        if not guided:
            if self.state is EngageState.ENGAGED:
                out = self.agent.disengage(t_s)
                self.state = EngageState.DISENGAGED
                self._sent_airspeed = self._sent_altitude = None
                self._speed.forget()
            elif self.state in (EngageState.WAITING_TELEMETRY, EngageState.WAITING_CLOCK):
                self.state = EngageState.WAITING_GUIDED
            if self.agent.coord.started:
                out += self.agent.absorb(t_s, inbox)
            elif inbox:
                self.counters.dropped_before_engage += len(inbox)
            return _new_step(t_us, (), tuple(out), None, self.state, ap_us)
        if self.state is EngageState.DISENGAGED:
            out = self.agent.reengage(t_s)
        self.state = EngageState.ENGAGED
        self._ever_engaged = True
        ratio = self.eas2tas
        cfg = self.cfg
        try:  # VFR_HUD's airspeed is EAS: the estimate's is that times ``ratio``
            est = estimate_from_telemetry(
                gpi, self._att, self._hud, self._wind, self._lpn,
                origin_lat_deg=cfg.origin_lat_deg, origin_lon_deg=cfg.origin_lon_deg,
                origin_alt_m=cfg.origin_alt_m, eas2tas=ratio)
        except (ValueError, OverflowError):  # e.g. an infinite wind direction
            est = None
        if est is None or not _finite_estimate(est):
            # never fly on NaN: hold, say nothing (the autopilot lapses to loiter in 3 s)
            self.counters.invalid_telemetry += 1
            return _new_step(t_us, (), tuple(out), None, self.state, ap_us)
        cmd, more = self.agent.step(t_s, est, inbox)
        if not math.isfinite(cmd.roll_rad + cmd.airspeed_mps + cmd.altitude_m):
            self.counters.invalid_telemetry += 1
            return _new_step(t_us, (), tuple(out + more), None, self.state, ap_us)
        out += more
        ts, tc = cfg.target_system, cfg.autopilot_component_id
        to_ap.append(set_attitude_target_roll(cmd.roll_rad, now_ms, ts, tc))
        self.counters.roll_commands += 1
        air = round(cmd.airspeed_mps / ratio / cfg.airspeed_step_mps) \
            * cfg.airspeed_step_mps  # GUIDED_CHANGE_SPEED takes EAS
        if air != self._sent_airspeed or self._speed.retry_due(now_ms):
            again = air == self._sent_airspeed and self._speed.pending > 0
            if again:
                self.counters.speed_unanswered += 1
            to_ap.append(guided_change_speed(air, ts, tc))
            self._sent_airspeed = air
            self._speed.sent(now_ms, again)
            self.counters.speed_commands += 1
        alt = cfg.origin_alt_m + round(cmd.altitude_m / cfg.altitude_step_m) \
            * cfg.altitude_step_m
        if alt != self._sent_altitude:
            to_ap.append(guided_change_altitude(alt, ts, tc, frame=cpfmav.MAV_FRAME_GLOBAL))
            self._sent_altitude = alt
            self.counters.altitude_commands += 1
        return _new_step(t_us, tuple(to_ap), tuple(out), self.agent.status, self.state, ap_us)

    def session_shift_us(self, boot_us: int = 0) -> int:
        """Guidance time minus session time (µs) of this core when its autopilot booted
        ``boot_us`` before the session: its clock's offset plus the boot time (0 when every
        clock is the session's; 0 as well for a unix clock whose UNIX time at t = 0 is the
        team epoch). A clock never learnt counts as the autopilot's."""
        off = self.clock.offset_us
        return (off if off is not None else 0) + boot_us

    def report(self, boot_us: int = 0) -> dict:
        """This companion's per-aircraft summary entries (both roads report the same); times
        in session time (autopilot time minus the autopilot's ``boot_us``)."""
        c = self.counters
        return {"autopilot_lost_s": [seconds(t - boot_us) for t in c.autopilot_lost],
                "autopilot_back_s": [seconds(t - boot_us) for t in c.autopilot_back],
                "speed_commands": c.speed_commands,
                "speed_refused": c.speed_refused, "speed_unanswered": c.speed_unanswered,
                "final_state": self.state.value,
                "clock": {**self.clock.report(), "waiting_frames": c.waiting_clock,
                          "held_frames": c.clock_held}}
