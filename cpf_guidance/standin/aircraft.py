"""The autopilot stand-in of one aircraft: a simulated vehicle behind an ArduPlane-like endpoint.

One road for telemetry and one for commands (DESIGN.md), the same in the in-process
simulation and in the SITL's ``cpf vehicle`` process:

- telemetry: vehicle truth (:class:`~cpf_guidance.wire.telemetry.TelemetryInput`) → seeded
  estimation errors (the autopilot's EKF) → :class:`~cpf_guidance.standin.endpoint.ArduPlaneEndpoint`
  → quantized MAVLink messages due at this time;
- commands: MAVLink messages from the companion → the endpoint (GUIDED logic, type_mask,
  3 s lapse to loiter, speed and altitude changes) → :class:`VehicleDemand` → bank, airspeed
  and altitude for the vehicle's inner loops.

Airspeeds: the autopilot speaks equivalent airspeed (EAS) as ArduPlane does (VFR_HUD, the
GUIDED_CHANGE_SPEED target, AIRSPEED_MIN/MAX/CRUISE), the vehicles fly true airspeed (TAS:
the inner loops hold ``velocities/vt-fps``). The stand-in converts at the truth's altitude
AMSL with the ISA density (:func:`~cpf_guidance.core.atmosphere.eas2tas_isa`, the
atmosphere JSBSim flies too): EAS = TAS / eas2tas on the way out, TAS = EAS · eas2tas on the
way in. A companion that took VFR_HUD for TAS would fly too fast at altitude.

Per guidance frame at t: :meth:`StandIn.telemetry` (what the companion is sent), then
:meth:`StandIn.command` with what the companion answered for that frame, then
:meth:`StandIn.advance` by one frame. Nothing here opens a socket or reads a clock.

Clocks: the caller's ``t_us`` is simulated (session) time, the vehicle's. The endpoint runs
on the autopilot's own clock, time since its boot: ``t_us + boot_us``
(:meth:`StandIn.autopilot_us`; the mission's ``aircraft[].standin.boot_s``, 0 by default),
which is what its time_boot_ms fields say. Its SYSTEM_TIME reports UNIX time
``PlaneParams.unix_epoch_us + t_us + boot_us`` (the mission's ``session.standin_unix_time_s``
+ t_us: one simulated UNIX clock for every aircraft), or 0 when the mission gives none.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Iterable

from cpf_guidance.core.atmosphere import eas2tas_isa
from cpf_guidance.core.types import G_MPS2, AutopilotCommand
from cpf_guidance.vehicles.base import Vehicle
from cpf_guidance.vehicles.estimation import TelemetryEstimator, noise_from_mission
from cpf_guidance.wire import cpfmav
from cpf_guidance.standin.endpoint import (
    ArduPlaneEndpoint, Home, PlaneMode, PlaneParams, VehicleDemand,
)
from cpf_guidance.wire.telemetry import TelemetryInput
from cpf_guidance.mission import Mission, airframe_limits, standin_boot_us, standin_unix_epoch_us
from cpf_guidance.seeding import rng

__all__ = ["StandIn", "build_standin"]


class StandIn:
    """A vehicle, its autopilot's estimation errors, and its MAVLink face."""

    def __init__(self, aircraft_id: int, vehicle: Vehicle, endpoint: ArduPlaneEndpoint,
                 estimator: TelemetryEstimator, origin: tuple[float, float, float],
                 boot_us: int = 0) -> None:
        self.aircraft_id = aircraft_id
        self.boot_us = boot_us
        self.vehicle = vehicle
        self.endpoint = endpoint
        self.estimator = estimator
        self.origin = origin
        self._sensed: TelemetryInput | None = None
        self._sensed_t_us: int | None = None
        self._eas2tas = 1.0  # TAS/EAS at the truth's altitude of the sensed instant
        self.last_command: AutopilotCommand | None = None

    def autopilot_us(self, t_us: int) -> int:
        """The autopilot's time (since its boot) at simulated time ``t_us``."""
        return t_us + self.boot_us

    def sensed(self, t_us: int) -> TelemetryInput:
        """The autopilot's (noisy) view of its state at ``t_us``, drawn once per instant,
        stamped with the autopilot's time; its airspeed is EAS (the airspeed sensor)."""
        if self._sensed_t_us != t_us or self._sensed is None:
            truth = self.vehicle.truth_input(*self.origin)
            if truth.t_us != t_us:
                raise RuntimeError(f"aircraft {self.aircraft_id}: vehicle is at "
                                   f"{truth.t_us} µs, stand-in asked for {t_us} µs")
            self._eas2tas = eas2tas_isa(truth.alt_msl_m)
            self._sensed = self.estimator(truth, airspeed_mps=truth.airspeed_mps / self._eas2tas,
                                          t_us=truth.t_us + self.boot_us)
            self._sensed_t_us = t_us
        return self._sensed

    def telemetry(self, t_us: int) -> list[cpfmav.MAVLink_message]:
        """The messages due at ``t_us`` (HEARTBEAT, streams at their intervals), in order."""
        return list(self.endpoint.step(self.autopilot_us(t_us), self.sensed(t_us),
                                       ()).messages)

    def command(self, t_us: int, inbound: Iterable[cpfmav.MAVLink_message]
                ) -> list[cpfmav.MAVLink_message]:
        """Take the companion's messages for the frame at ``t_us``, return the replies
        (COMMAND_ACK, STATUSTEXT) and hand the resulting demand to the vehicle."""
        out = self.endpoint.step(self.autopilot_us(t_us), self.sensed(t_us), inbound)
        self._apply(out.demand, self.sensed(t_us))
        return list(out.messages)

    def _apply(self, demand: VehicleDemand, sensed: TelemetryInput) -> None:
        roll = demand.roll_command_rad(sensed, self.endpoint.params.roll_limit_rad)
        cmd = AutopilotCommand(roll, demand.airspeed_mps * self._eas2tas,
                               demand.altitude_msl_m - self.origin[2])
        self.last_command = cmd
        self.vehicle.apply(cmd)

    def advance(self, duration_us: int) -> None:
        self.vehicle.advance(duration_us)

    def set_mode(self, mode: PlaneMode, t_us: int) -> bool:
        """A pilot (or a test script) switches the flight mode."""
        return self.endpoint.set_mode(mode, self.autopilot_us(t_us), self.sensed(t_us))

    @property
    def mode(self) -> PlaneMode:
        return self.endpoint.mode


def build_standin(mission: Mission, aid: int, vehicle: Vehicle, t0_us: int = 0,
                  mode: PlaneMode = PlaneMode.GUIDED) -> StandIn:
    """The stand-in of aircraft ``aid``: its endpoint configured from the mission (limits of
    its airframe, home at the mission origin, the companion on the same system id, its
    clock: ``aircraft[].standin.boot_s``, ``session.standin_unix_time_s``), started
    airborne in ``mode`` (GUIDED for a SITL session)."""
    o = mission.origin
    origin = (o.lat_deg, o.lon_deg, o.alt_m)
    lim = airframe_limits(mission, aid)
    a = mission.aircraft_by_id(aid)
    cruise = a.start.airspeed_mps or mission.speed.vd_mps
    cruise = min(max(cruise, lim.airspeed_min_mps), lim.airspeed_max_mps)
    start_alt = a.start.alt_m if a.start.alt_m is not None else a.altitude_m
    cruise_eas = cruise / eas2tas_isa(o.alt_m + start_alt)  # the start's TAS, as EAS
    params = PlaneParams(
        system_id=aid, companion_system_ids=frozenset({aid}),
        home=Home(o.lat_deg, o.lon_deg, o.alt_m),
        airspeed_min_mps=lim.airspeed_min_mps, airspeed_max_mps=lim.airspeed_max_mps,
        airspeed_cruise_mps=max(cruise_eas, lim.airspeed_min_mps),
        roll_limit_rad=lim.bank_limit_rad,
        loiter_radius_m=max(60.0, 1.5 * cruise * cruise / (G_MPS2 * math.tan(
            lim.bank_limit_rad))),
        unix_epoch_us=standin_unix_epoch_us(mission, aid),
    )
    frame_s = 1.0 / mission.guidance.rate_hz
    estimator = TelemetryEstimator(noise_from_mission(mission.environment.noise),
                                   rng(mission.seed, aid, "estimation"), frame_s,
                                   o.lat_deg, o.lon_deg, o.alt_m)
    boot_us = standin_boot_us(mission, aid)
    first = vehicle.truth_input(*origin)
    if boot_us:
        first = replace(first, t_us=first.t_us + boot_us)
    endpoint = ArduPlaneEndpoint(params, first, mode=mode)  # no draw: the first is at t0
    standin = StandIn(aid, vehicle, endpoint, estimator, origin, boot_us)
    return standin
