"""Fakes and rigs of the link tests.

:class:`FakePlane`: a unicycle with a first-order roll lag, no JSBSim. It flies a
:class:`~cpf_guidance.standin.endpoint.VehicleDemand` crudely (roll through a lag, airspeed and
altitude held exactly) and reports :class:`TelemetryInput` about a fixed home.

:class:`CoreRig`: aircraft 1 of a mission, its ArduPlane-like stand-in and a companion core,
frame by frame through MAVLink bytes (no sockets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cpf_guidance.companion.core import (
    ONBOARD_COMPONENT_ID, CompanionConfig, CompanionCore, CompanionStep,
)
from cpf_guidance.core.agent import Agent
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.mission import Mission, build_agent_params
from cpf_guidance.standin.aircraft import build_standin
from cpf_guidance.standin.endpoint import VehicleDemand
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.wire.telemetry import TelemetryInput
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team

G = 9.80665
HOME = (47.397742, 8.545594, 488.0)  # lat, lon, alt AMSL


@dataclass
class FakePlane:
    north_m: float = 0.0
    east_m: float = 0.0
    alt_msl_m: float = HOME[2] + 100.0
    yaw_rad: float = 0.0
    roll_rad: float = 0.0
    airspeed_mps: float = 20.0
    t_us: int = 0
    roll_tau_s: float = 0.5
    roll_limit_rad: float = math.radians(45.0)

    def state(self) -> TelemetryInput:
        lat, lon, _ = tangent_plane(HOME[0], HOME[1]).local_to_geodetic(self.north_m, self.east_m,
                                                                        0.0)
        vn = self.airspeed_mps * math.cos(self.yaw_rad)
        ve = self.airspeed_mps * math.sin(self.yaw_rad)
        return TelemetryInput(
            t_us=self.t_us,
            lat_deg=lat,
            lon_deg=lon,
            alt_msl_m=self.alt_msl_m,
            rel_alt_m=self.alt_msl_m - HOME[2],
            vn_mps=vn,
            ve_mps=ve,
            vd_mps=0.0,
            roll_rad=self.roll_rad,
            pitch_rad=0.02,
            yaw_rad=self.yaw_rad,
            r_radps=G * math.tan(self.roll_rad) / self.airspeed_mps,
            airspeed_mps=self.airspeed_mps,
            throttle_frac=0.55,
            north_m=self.north_m,
            east_m=self.east_m,
            down_m=-(self.alt_msl_m - HOME[2]),
        )

    def fly(self, demand: VehicleDemand, dt_us: int) -> None:
        st = self.state()
        roll_cmd = demand.roll_command_rad(st, self.roll_limit_rad)
        dt = dt_us / 1e6
        self.roll_rad += (roll_cmd - self.roll_rad) * min(1.0, dt / self.roll_tau_s)
        self.airspeed_mps = demand.airspeed_mps
        self.alt_msl_m = demand.altitude_msl_m
        self.yaw_rad += G * math.tan(self.roll_rad) / self.airspeed_mps * dt
        self.north_m += self.airspeed_mps * math.cos(self.yaw_rad) * dt
        self.east_m += self.airspeed_mps * math.sin(self.yaw_rad) * dt
        self.t_us += dt_us


class CoreRig:
    """Aircraft 1 of ``mission`` (a unicycle): its stand-in and a companion core (``config``:
    further :class:`CompanionConfig` fields), frame by frame. Subclasses choose what reaches
    the core: :meth:`keep` (telemetry), :meth:`reply` (the stand-in's answers to commands)."""

    def __init__(self, mission: Mission, **config) -> None:
        self.m = m = mission
        self.vehicle = make_unicycle_team(m)[1]
        self.standin = build_standin(m, 1, self.vehicle)
        o = m.origin
        self.core = CompanionCore(Agent(build_agent_params(m, 1)), CompanionConfig(
            1, m.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m, **config))
        self.up, self.down = LinkCodec(1, ONBOARD_COMPONENT_ID), LinkCodec(1, 1)
        self.k = 0
        self.send(0, self.core.startup_messages())

    def keep(self, msg) -> bool:
        """Whether a telemetry message of the stand-in reaches the core (all do)."""
        return True

    def reply(self, msg):
        """An answer of the stand-in on its way to the core: it, or None (lost)."""
        return msg

    def send(self, t_us: int, msgs) -> None:
        decoded = [x for b in msgs for x in self.down.decode_datagram(self.up.encode(b)).messages]
        for r in self.standin.command(t_us, decoded):
            r = self.reply(r)
            if r is not None:
                self.core.on_autopilot(r)

    def frame(self, extra=()) -> CompanionStep:
        """One frame: telemetry (and ``extra`` before it), a poll, the commands back."""
        t_us = self.k * self.m.frame_us
        for msg in extra:
            self.core.on_autopilot(msg)
        for msg in self.standin.telemetry(t_us):
            if self.keep(msg):
                self.core.on_autopilot(msg)
        step = self.core.poll([])
        assert step is not None
        self.send(t_us, step.to_autopilot)
        self.vehicle.advance(self.m.frame_us)
        self.k += 1
        return step
