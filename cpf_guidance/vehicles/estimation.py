"""What the guidance sees: the true state passed through seeded estimation errors.

The aircraft's navigation solution is modelled as truth plus zero-mean Gaussian noise
(position, velocity, attitude, airspeed), a constant position bias, and a pure delay (a
buffer of past estimates). The errors are drawn from the aircraft's own stream of the mission
seed, one draw per guidance frame, so runs are reproducible and aircraft independent. The same
estimator serves the unicycle model, the in-process JSBSim team and the SITL stand-in (which
sends the noisy state as its telemetry, as a real autopilot sends its EKF's).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from cpf_guidance.core.types import VehicleEstimate, replaced
from cpf_guidance.core.geodesy import tangent_plane

__all__ = ["NoiseSpec", "Estimator", "TelemetryEstimator", "noise_from_mission"]


@dataclass(frozen=True, slots=True)
class NoiseSpec:
    position_m: float = 0.0
    velocity_mps: float = 0.0
    attitude_rad: float = 0.0
    airspeed_mps: float = 0.0
    bias_n_m: float = 0.0
    bias_e_m: float = 0.0
    delay_s: float = 0.0

    @property
    def zero(self) -> bool:
        return not (self.position_m or self.velocity_mps or self.attitude_rad
                    or self.airspeed_mps or self.bias_n_m or self.bias_e_m or self.delay_s)


class DelayLine:
    """A pure delay of whole guidance frames: each call takes this frame's value and returns
    the one ``frames`` calls ago (the oldest held while the line fills)."""

    def __init__(self, delay_s: float, frame_s: float) -> None:
        self.frames = int(round(delay_s / frame_s)) if frame_s > 0 else 0
        self._buf: collections.deque = collections.deque()

    def __call__(self, value):
        self._buf.append(value)
        if len(self._buf) > self.frames + 1:
            self._buf.popleft()
        return self._buf[0]


def _draw_errors(s: NoiseSpec, truth, rng: np.random.Generator) -> dict:
    """The one error model of both estimators, for one frame: six standard normals drawn in
    this order (north, east, v_n, v_e, roll, airspeed); the position error is one offset,
    bias plus noise, added to north/east (``north_m``/``east_m`` of the result), and the
    velocity, roll and airspeed errors are added to ``truth``'s."""
    n = rng.standard_normal(6).tolist()  # Python floats: the same values, faster
    return dict(
        north_m=truth.north_m + (s.bias_n_m + s.position_m * n[0]),
        east_m=truth.east_m + (s.bias_e_m + s.position_m * n[1]),
        vn_mps=truth.vn_mps + s.velocity_mps * n[2],
        ve_mps=truth.ve_mps + s.velocity_mps * n[3],
        roll_rad=truth.roll_rad + s.attitude_rad * n[4],
        airspeed_mps=max(truth.airspeed_mps + s.airspeed_mps * n[5], 0.0),
    )


class Estimator:
    """Truth → estimate, one call per guidance frame."""

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator, frame_s: float) -> None:
        self.spec = spec
        self.rng = rng
        self._delay = DelayLine(spec.delay_s, frame_s)

    def __call__(self, truth: VehicleEstimate) -> VehicleEstimate:
        s = self.spec
        if s.zero:
            return truth
        est = replaced(truth, **_draw_errors(s, truth, self.rng))
        # a delayed solution keeps the current time stamp (the guidance cannot tell)
        return replaced(self._delay(est), t_s=truth.t_s) if self._delay.frames else est


class TelemetryEstimator:
    """:class:`Estimator`'s errors (the one model, :func:`_draw_errors`) applied to the full
    state an autopilot reports (a :class:`~cpf_guidance.wire.telemetry.TelemetryInput`),
    before it is quantized into MAVLink: the position error moves north/east and, through
    the mission's map, lat/lon."""

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator, frame_s: float,
                 origin_lat_deg: float, origin_lon_deg: float, origin_alt_m: float) -> None:
        self.spec = spec
        self.rng = rng
        self.origin = (origin_lat_deg, origin_lon_deg, origin_alt_m)
        self._delay = DelayLine(spec.delay_s, frame_s)

    def __call__(self, truth):
        s = self.spec
        if s.zero:
            return truth
        err = _draw_errors(s, truth, self.rng)
        lat, lon, _ = tangent_plane(*self.origin).local_to_geodetic(err["north_m"],
                                                                    err["east_m"], 0.0)
        est = replaced(truth, lat_deg=lat, lon_deg=lon, **err)
        return replaced(self._delay(est), t_us=truth.t_us) if self._delay.frames else est


def noise_from_mission(noise) -> NoiseSpec:
    """The mission's ``environment.noise`` section as a :class:`NoiseSpec` (SI units)."""
    return NoiseSpec(noise.position_m, noise.velocity_mps, math.radians(noise.attitude_deg),
                     noise.airspeed_mps, noise.position_bias_m[0], noise.position_bias_m[1],
                     noise.delay_s)
