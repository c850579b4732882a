"""The unicycle-plus-lag aircraft as a simulated :class:`~cpf_guidance.vehicles.base.Vehicle`."""

from __future__ import annotations

import math

from cpf_guidance.core.types import G_MPS2, AutopilotCommand, VehicleEstimate, seconds
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.mission import Mission
from cpf_guidance.seeding import rng
from cpf_guidance.vehicles.base import VehicleOutcome
from cpf_guidance.vehicles.estimation import Estimator, noise_from_mission
from cpf_guidance.vehicles.unicycle import UnicycleParams, UnicycleState, rk4_step
from cpf_guidance.wire.telemetry import TelemetryInput

__all__ = ["UnicycleVehicle", "make_unicycle_team"]


class UnicycleVehicle:
    """Holds the state of model (28); ``advance`` integrates it with fixed RK4 steps."""

    model_name = "unicycle"

    def __init__(self, aircraft_id: int, start: UnicycleState, params: UnicycleParams,
                 dt_s: float, altitude_m: float, estimator: Estimator) -> None:
        self.aircraft_id = aircraft_id
        self.x = start.as_tuple()
        self.p = params
        self.dt_s = dt_s
        self.altitude_m = altitude_m
        self.estimator = estimator
        self.u = (start.v_mps, 0.0)
        self.t_us = 0

    def truth_estimate(self) -> VehicleEstimate:
        n, e, psi, v, phi = self.x
        return VehicleEstimate(seconds(self.t_us), n, e, self.altitude_m, v * math.cos(psi),
                               v * math.sin(psi), v, phi, psi)

    def estimate(self) -> VehicleEstimate:
        return self.estimator(self.truth_estimate())

    def truth_input(self, origin_lat_deg: float, origin_lon_deg: float, origin_alt_m: float):
        """The true state as an autopilot's sensors would report it without error (a
        :class:`~cpf_guidance.wire.telemetry.TelemetryInput`), for the autopilot stand-in."""
        n, e, psi, v, phi = self.x
        lat, lon, _ = tangent_plane(origin_lat_deg, origin_lon_deg, origin_alt_m
                                    ).local_to_geodetic(n, e, 0.0)
        vc, _ = self.u
        return TelemetryInput(
            t_us=self.t_us, lat_deg=lat, lon_deg=lon, alt_msl_m=origin_alt_m + self.altitude_m,
            rel_alt_m=self.altitude_m, vn_mps=v * math.cos(psi), ve_mps=v * math.sin(psi),
            vd_mps=0.0, roll_rad=phi, pitch_rad=0.0, yaw_rad=psi,
            r_radps=G_MPS2 * math.tan(phi) / max(v, self.p.v_floor_mps), airspeed_mps=v,
            throttle_frac=min(max(vc / 30.0, 0.0), 1.0), north_m=n, east_m=e,
            down_m=-self.altitude_m)

    def truth(self) -> dict[str, float]:
        n, e, psi, v, phi = self.x
        return {"north_m": n, "east_m": e, "alt_m": self.altitude_m, "course_rad": psi,
                "groundspeed_mps": v, "airspeed_mps": v, "roll_rad": phi}

    def apply(self, cmd: AutopilotCommand) -> None:
        self.u = (cmd.airspeed_mps, cmd.roll_rad)

    def advance(self, duration_us: int) -> None:
        steps = int(round(seconds(duration_us) / self.dt_s))
        for _ in range(steps):
            self.x = rk4_step(self.x, self.u, self.p, self.dt_s)
        self.t_us += duration_us

    def outcome(self) -> VehicleOutcome | None:
        """NUMERICAL_FAILURE once the state holds a NaN or an infinity, else None."""
        if not all(math.isfinite(v) for v in self.x):
            return VehicleOutcome.NUMERICAL_FAILURE
        return None

    def outcome_detail(self) -> str:
        """Always '': NUMERICAL_FAILURE is the whole story of a unicycle lost."""
        return ""


def make_unicycle_team(mission: Mission) -> dict[int, UnicycleVehicle]:
    """One unicycle-plus-lag vehicle per aircraft, at the mission's start states."""
    u = mission.model.unicycle
    params = UnicycleParams(u.lambda_v, u.lambda_phi)
    noise = noise_from_mission(mission.environment.noise)
    frame_s = 1.0 / mission.guidance.rate_hz
    team: dict[int, UnicycleVehicle] = {}
    for a in mission.aircraft:
        v0 = a.start.airspeed_mps if a.start.airspeed_mps is not None else mission.speed.vd_mps
        start = UnicycleState(a.start.north_m, a.start.east_m, math.radians(a.start.heading_deg),
                              v0, 0.0)
        est = Estimator(noise, rng(mission.seed, a.id, "estimation"), frame_s)
        team[a.id] = UnicycleVehicle(a.id, start, params, u.dt_s, a.altitude_m, est)
    return team
