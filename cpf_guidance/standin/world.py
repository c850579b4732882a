"""The world of the stand-ins, sans-IO: frames, the fault timeline, each companion link.

One :class:`StandInWorld` holds the autopilot stand-ins of a run
(:class:`~cpf_guidance.standin.aircraft.StandIn`: vehicle, estimation errors, ArduPlane-like
endpoint) and flies them frame by frame on the grid t_k = k · frame (integer µs, session
time). It speaks MAVLink message objects, never bytes, sockets or clocks: the in-process
road (``cpf simulate``) joins it with the companion cores in memory, the ``cpf vehicle``
process with its companions over UDP. Both therefore fly the same world.

A frame at t_k, in this order:

1. :meth:`StandInWorld.begin_frame`: the pilot's mode changes due at t_k (``leave_guided``,
   before the frame's telemetry), then each aircraft's companion link
   (:class:`LinkState`): KILLED from the first frame at or after its ``kill_companion``, for
   good; CUT inside an ``autopilot_link_cut`` span; else LIVE. Returns the aircraft killed
   at this frame.
2. :meth:`StandInWorld.frame_out`: per aircraft what goes to its companion and its mirrors
   (:class:`FrameOut`): telemetry (drawn for every aircraft, whatever its link: the
   streams' schedule goes on) and the replies owed since the last frame. A LIVE link gets
   replies then telemetry (:attr:`Delivery.TELEMETRY`); a CUT link gets the replies owed
   and a tick in place of the telemetry (:attr:`Delivery.TICK`: the frame's time with no
   telemetry); a KILLED one nothing (:attr:`Delivery.NOTHING`). Mirrors always get the
   telemetry.
3. :meth:`StandInWorld.frame_in`: the companion's answer for the frame (its commands).
4. :meth:`StandInWorld.apply`: each endpoint takes its companion's commands for t_k
   (nothing while the link is cut or the companion killed: what came is dropped and
   counted) and the replies wait for the next frame's :meth:`frame_out`. The frame's
   telemetry is always drawn before its commands (the endpoint's streams at t_k come out
   of the first step at t_k).
5. :meth:`StandInWorld.end_frame`: one log row per aircraft (its truth and the altitude
   commanded), then every vehicle advances by one frame; the first vehicle that failed
   ends the run with :func:`vehicle_failure`'s outcome and reason.

Aircraft share nothing inside a frame (each its own vehicle, endpoint, seeded generators), so
every step may also be taken aircraft by aircraft (:meth:`StandInWorld.begin_one`,
:meth:`StandInWorld.frame_out_one`, :meth:`StandInWorld.apply_one`,
:meth:`StandInWorld.end_one`; then :meth:`StandInWorld.close_frame` once all have ended the
frame), each aircraft in this order, the aircraft in any order: the ``cpf vehicle`` process
flies each aircraft on as soon as its companion has answered, and draws its next frame,
while the other companions still compute.

The start-up batch (a companion's stream requests, sent before any frame) is taken at
t = 0 by :meth:`StandInWorld.start`, before frame 0's telemetry: what that step of the
endpoint gives (the acks, then the streams due at t = 0 at the rates just asked for) goes
to the companion with frame 0, as replies; frame 0's own telemetry is then what is left due.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from cpf_guidance.core.types import seconds
from cpf_guidance.mission import Mission
from cpf_guidance.mission.faults import FaultTimeline
from cpf_guidance.results import RunOutcome
from cpf_guidance.standin.aircraft import StandIn
from cpf_guidance.standin.endpoint import PlaneMode
from cpf_guidance.vehicles.base import Vehicle
from cpf_guidance.wire import cpfmav

__all__ = ["LinkState", "Delivery", "FrameOut", "LogRow", "VehicleFailure", "StandInWorld",
           "advance_all", "failure_of", "first_failed", "vehicle_failure"]

Messages = tuple[cpfmav.MAVLink_message, ...]


class LinkState(enum.Enum):
    """An aircraft's companion link at a frame (the mission's fault timeline)."""

    LIVE = "live"
    CUT = "cut"  # autopilot_link_cut: nothing either way (lockstep: ticks and acks only)
    KILLED = "killed"  # kill_companion: nothing, no wait, from then on


class Delivery(enum.Enum):
    """What a frame brings a companion."""

    TELEMETRY = "telemetry"  # replies owed, then the frame's telemetry
    TICK = "tick"  # the link is cut: the replies owed and the frame's time, no telemetry
    NOTHING = "nothing"  # the companion was killed


@dataclass(frozen=True, slots=True)
class FrameOut:
    """One aircraft's share of a frame: ``replies`` (owed since the last frame) and
    ``telemetry`` (due at the frame); ``autopilot_us`` names the frame on the stand-in's
    own clock (t_k + its boot time), as its time_boot_ms and a tick say it."""

    aircraft_id: int
    kind: Delivery
    autopilot_us: int
    replies: Messages
    telemetry: Messages

    @property
    def to_companion(self) -> Messages:
        """The messages for the companion: replies then telemetry (LIVE), the replies
        alone (TICK: the transport adds the tick it speaks), nothing (killed)."""
        if self.kind is Delivery.TELEMETRY:
            return self.replies + self.telemetry
        return self.replies if self.kind is Delivery.TICK else ()

    @property
    def to_mirrors(self) -> Messages:
        """The messages for the mirrors (a GCS): the telemetry, whatever the link."""
        return self.telemetry


@dataclass(frozen=True, slots=True)
class LogRow:
    """One aircraft at the end of a frame, before it advances: truth and altitude commanded
    (m above the origin; NaN before any command)."""

    truth: Mapping[str, float]
    altitude_cmd_m: float


@dataclass(frozen=True, slots=True)
class VehicleFailure:
    """How the run ended when a vehicle failed."""

    aircraft_id: int
    outcome: RunOutcome
    reason: str


def vehicle_failure(aid: int, why: str, t_us: int, detail: str = "") -> VehicleFailure:
    """The outcome of vehicle ``aid`` failing with ``why`` (a :class:`RunOutcome` value; an
    unknown one counts as NUMERICAL_FAILURE) at session time ``t_us`` (µs: the end of the
    frame it failed in), and its one-line reason ("aircraft 2: crash at t = 12.34 s",
    the vehicle's ``detail`` in parentheses when it gives one)."""
    reason = f"aircraft {aid}: {why} at t = {seconds(t_us):.2f} s"
    if detail:
        reason += f" ({detail})"
    try:
        outcome = RunOutcome(why)
    except ValueError:
        outcome = RunOutcome.NUMERICAL_FAILURE
    return VehicleFailure(aid, outcome, reason)


def first_failed(vehicles: Mapping[int, Vehicle]) -> int | None:
    """The id of the first vehicle (in the mapping's order) whose flight is lost (its
    ``outcome()`` is not None), None if none is."""
    return next((aid for aid, veh in vehicles.items() if veh.outcome() is not None), None)


def advance_all(vehicles: Mapping[int, Vehicle], frame_us: int) -> int | None:
    """Advance every vehicle by one frame (in the mapping's order); the id of the first that
    failed (:func:`first_failed`), None if none did."""
    for veh in vehicles.values():
        veh.advance(frame_us)
    return first_failed(vehicles)


def failure_of(aid: int, vehicle: Vehicle, t_us: int) -> VehicleFailure:
    """:func:`vehicle_failure` of a failed vehicle: its ``outcome()``, and its
    ``outcome_detail()`` when it has one."""
    return vehicle_failure(aid, vehicle.outcome() or "", t_us, vehicle.outcome_detail())


_DELIVERY = {LinkState.LIVE: Delivery.TELEMETRY, LinkState.CUT: Delivery.TICK,
             LinkState.KILLED: Delivery.NOTHING}


@dataclass
class _Aircraft:
    standin: StandIn
    state: LinkState = LinkState.LIVE
    killed_at_us: int | None = None
    inbound: list = field(default_factory=list)  # the companion's messages, not yet applied
    replies: list = field(default_factory=list)  # owed to the companion (next frame_out)
    telemetry_t_us: int | None = None  # frame whose telemetry was drawn
    telemetry: Messages = ()
    ticks: int = 0
    dropped_by_faults: int = 0  # companion messages dropped by a cut link or after a kill


class StandInWorld:
    """The stand-ins of one run and the mission's fault timeline (see the module)."""

    def __init__(self, mission: Mission, standins: Mapping[int, StandIn]) -> None:
        self.frame_us = mission.frame_us
        self.n_frames = int(round(mission.session.duration_s * 1_000_000 / self.frame_us))
        self.timeline = FaultTimeline(mission)
        self._air = {aid: _Aircraft(standins[aid]) for aid in sorted(standins)}
        self.frames_done = 0

    # ------------------------------------------------------------------ reading
    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(self._air)

    def standin(self, aid: int) -> StandIn:
        return self._air[aid].standin

    def state(self, aid: int) -> LinkState:
        return self._air[aid].state

    def killed_at_us(self, aid: int) -> int | None:
        """Session time of the frame the companion was killed at (None: never)."""
        return self._air[aid].killed_at_us

    def ticks(self, aid: int) -> int:
        """Frames the companion had a tick in place of telemetry (the link cut)."""
        return self._air[aid].ticks

    def dropped_by_faults(self, aid: int) -> int:
        """The companion's messages dropped because its link was cut or it was killed."""
        return self._air[aid].dropped_by_faults

    # ------------------------------------------------------------------ the frame
    def start(self, batches: Mapping[int, Iterable[cpfmav.MAVLink_message]]) -> None:
        """Each companion's start-up batch, taken at t = 0 before frame 0; what the
        endpoint gives for it goes out with frame 0 (see the module)."""
        for aid, batch in batches.items():
            a = self._air[aid]
            a.replies = a.standin.command(0, list(batch))

    def begin_frame(self, t_us: int) -> list[int]:
        """The pilot's mode changes and each link's state at frame ``t_us``; the aircraft
        whose companion is killed at this frame."""
        return [aid for aid in self._air if self.begin_one(aid, t_us)]

    def begin_one(self, aid: int, t_us: int) -> bool:
        """:meth:`begin_frame` for aircraft ``aid`` alone: True if its companion is killed at
        this frame."""
        tl = self.timeline
        a = self._air[aid]
        for change in tl.modes_at(t_us):
            if change.aircraft == aid:
                a.standin.set_mode(PlaneMode[change.mode], t_us)
        if a.state is LinkState.KILLED:
            return False
        if tl.killed(aid, t_us):
            a.state, a.killed_at_us = LinkState.KILLED, t_us
            return True
        a.state = LinkState.CUT if tl.link_cut(aid, t_us) else LinkState.LIVE
        return False

    def eventful(self, aid: int, t_us: int) -> bool:
        """True if frame ``t_us`` brings aircraft ``aid`` a pilot's mode change or its
        companion's kill (a frame a transport begins with the others, in order)."""
        tl = self.timeline
        return (any(c.aircraft == aid for c in tl.modes_at(t_us))
                or (self._air[aid].state is not LinkState.KILLED and tl.killed(aid, t_us)))

    def _telemetry(self, a: _Aircraft, t_us: int) -> Messages:
        if a.telemetry_t_us != t_us:
            a.telemetry = tuple(a.standin.telemetry(t_us))
            a.telemetry_t_us = t_us
        return a.telemetry

    def frame_out(self, t_us: int) -> dict[int, FrameOut]:
        """Per aircraft what frame ``t_us`` sends to its companion and its mirrors (see
        :class:`FrameOut`); the replies owed are handed over (each goes out once)."""
        return {aid: self.frame_out_one(aid, t_us) for aid in self._air}

    def frame_out_one(self, aid: int, t_us: int) -> FrameOut:
        """:meth:`frame_out` for aircraft ``aid`` alone."""
        a = self._air[aid]
        telemetry = self._telemetry(a, t_us)
        kind = _DELIVERY[a.state]
        if kind is Delivery.TICK:
            a.ticks += 1
        replies = tuple(a.replies) if kind is not Delivery.NOTHING else ()
        a.replies = []
        return FrameOut(aid, kind, a.standin.autopilot_us(t_us), replies, telemetry)

    def frame_in(self, aid: int, messages: Iterable[cpfmav.MAVLink_message]) -> None:
        """The companion's messages for the current frame (its answer)."""
        self._air[aid].inbound.extend(messages)

    def apply(self, t_us: int) -> None:
        """Every endpoint takes its companion's commands for frame ``t_us`` (none while the
        link is cut or the companion killed: dropped, counted); the replies wait for the
        next :meth:`frame_out`."""
        for aid in self._air:
            self.apply_one(aid, t_us)

    def apply_one(self, aid: int, t_us: int) -> None:
        """:meth:`apply` for aircraft ``aid`` alone (aircraft do not share state, so each
        may take its commands as soon as its companion has answered)."""
        a = self._air[aid]
        self._telemetry(a, t_us)  # the frame's streams come before its commands
        if a.state is LinkState.LIVE:
            a.replies = a.replies + a.standin.command(t_us, a.inbound)
        else:
            a.dropped_by_faults += len(a.inbound)
            a.standin.command(t_us, [])
            a.replies = []
        a.inbound = []

    def end_frame(self, t_us: int) -> tuple[dict[int, LogRow], VehicleFailure | None]:
        """The log rows of frame ``t_us``, then every vehicle advanced by one frame; the
        failure that ends the run (the first aircraft in id order), or None."""
        rows = {aid: self.end_one(aid, t_us) for aid in self._air}
        return rows, self.close_frame(t_us)

    def end_one(self, aid: int, t_us: int) -> LogRow:
        """Aircraft ``aid``'s share of :meth:`end_frame`: its log row of frame ``t_us``, then
        its vehicle advanced by one frame. Once every aircraft has had it,
        :meth:`close_frame` ends the frame."""
        a = self._air[aid]
        cmd = a.standin.last_command
        row = LogRow(a.standin.vehicle.truth(), cmd.altitude_m if cmd is not None else math.nan)
        a.standin.vehicle.advance(self.frame_us)
        return row

    def close_frame(self, t_us: int) -> VehicleFailure | None:
        """Frame ``t_us`` done, every aircraft advanced (:meth:`end_one`): the failure that
        ends the run (the first failed aircraft in id order), or None."""
        self.frames_done += 1
        vehicles = {aid: a.standin.vehicle for aid, a in self._air.items()}
        failed = first_failed(vehicles)
        return None if failed is None else failure_of(failed, vehicles[failed],
                                                      t_us + self.frame_us)
