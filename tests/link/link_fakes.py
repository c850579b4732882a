"""A fake vehicle for the link tests: a unicycle with a first-order roll lag, no JSBSim.

It flies a :class:`~cpf_guidance.standin.endpoint.VehicleDemand` crudely (roll through a lag,
airspeed and altitude held exactly) and reports :class:`TelemetryInput` about a fixed home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cpf_guidance.standin.endpoint import VehicleDemand
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.wire.telemetry import TelemetryInput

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
