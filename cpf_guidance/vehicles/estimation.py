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
import operator
from dataclasses import dataclass, fields

import numpy as np

from cpf_guidance.core.frozen import builder
from cpf_guidance.core.types import VehicleEstimate, replaced
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.wire.telemetry import TelemetryInput

__all__ = ["NoiseSpec", "NormalDraws", "Estimator", "TelemetryEstimator", "noise_from_mission"]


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


class NormalDraws:
    """Standard normals of a generator, six per frame, drawn a block of frames at a time.

    ``Generator.standard_normal`` fills an array value after value from the bit generator,
    so ``standard_normal(6 * k)`` is, value for value, ``k`` calls of ``standard_normal(6)``
    (a test checks it): the frames get the same numbers as with one draw each, for one
    numpy call per :data:`BLOCK_FRAMES` frames. The generator is this object's alone (the
    block draws ahead of the frames)."""

    BLOCK_FRAMES = 64

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._block: list[float] = []
        self._i = 0

    def six(self) -> list[float]:
        """The next frame's six standard normals (Python floats)."""
        i = self._i
        if i >= len(self._block):
            self._block = self.rng.standard_normal(6 * self.BLOCK_FRAMES).tolist()
            i = 0
        self._i = i + 6
        return self._block[i:i + 6]


def _draw_errors(s: NoiseSpec, north_m: float, east_m: float, vn_mps: float, ve_mps: float,
                 roll_rad: float, airspeed_mps: float, draws: NormalDraws
                 ) -> tuple[float, float, float, float, float, float]:
    """The one error model of both estimators, for one frame: six standard normals drawn in
    this order (north, east, v_n, v_e, roll, airspeed); the position error is one offset,
    bias plus noise, added to north/east, and the velocity, roll and airspeed errors are
    added to the given values. Returns the six values with their errors, in that order
    (the airspeed floored at 0)."""
    n = draws.six()
    return (north_m + (s.bias_n_m + s.position_m * n[0]),
            east_m + (s.bias_e_m + s.position_m * n[1]),
            vn_mps + s.velocity_mps * n[2],
            ve_mps + s.velocity_mps * n[3],
            roll_rad + s.attitude_rad * n[4],
            max(airspeed_mps + s.airspeed_mps * n[5], 0.0))


class Estimator:
    """Truth → estimate, one call per guidance frame."""

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator, frame_s: float) -> None:
        self.spec = spec
        self.rng = rng
        self._draws = NormalDraws(rng)
        self._delay = DelayLine(spec.delay_s, frame_s)

    def __call__(self, truth: VehicleEstimate) -> VehicleEstimate:
        s = self.spec
        if s.zero:
            return truth
        n, e, vn, ve, roll, air = _draw_errors(s, truth.north_m, truth.east_m, truth.vn_mps,
                                               truth.ve_mps, truth.roll_rad,
                                               truth.airspeed_mps, self._draws)
        est = replaced(truth, north_m=n, east_m=e, vn_mps=vn, ve_mps=ve, roll_rad=roll,
                       airspeed_mps=air)
        # a delayed solution keeps the current time stamp (the guidance cannot tell)
        return replaced(self._delay(est), t_s=truth.t_s) if self._delay.frames else est


_INPUT_FIELDS = tuple(f.name for f in fields(TelemetryInput))
_INPUT_VALUES = operator.attrgetter(*_INPUT_FIELDS)
_INPUT_INDEX = {name: i for i, name in enumerate(_INPUT_FIELDS)}
_LAT, _LON, _NORTH, _EAST, _VN, _VE, _ROLL, _AIR = (_INPUT_INDEX[n] for n in (
    "lat_deg", "lon_deg", "north_m", "east_m", "vn_mps", "ve_mps", "roll_rad", "airspeed_mps"))
_new_input = builder(TelemetryInput)


class TelemetryEstimator:
    """:class:`Estimator`'s errors (the one model, :func:`_draw_errors`) applied to the full
    state an autopilot reports (a :class:`~cpf_guidance.wire.telemetry.TelemetryInput`),
    before it is quantized into MAVLink: the position error moves north/east and, through
    the mission's map, lat/lon."""

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator, frame_s: float,
                 origin_lat_deg: float, origin_lon_deg: float, origin_alt_m: float) -> None:
        self.spec = spec
        self.rng = rng
        self._draws = NormalDraws(rng)
        self.origin = (origin_lat_deg, origin_lon_deg, origin_alt_m)
        self._plane = tangent_plane(*self.origin)
        self._delay = DelayLine(spec.delay_s, frame_s)

    def __call__(self, truth, **sensor):
        """The estimate of ``truth`` for this frame. ``sensor``: fields the autopilot's own
        sensors give in place of the truth's (its airspeed, its clock's ``t_us``), put in
        before the errors are added; the result is the one of the errors applied to
        ``replaced(truth, **sensor)``, built once. A delayed estimate carries this frame's
        ``t_us``."""
        s = self.spec
        if s.zero:
            return replaced(truth, **sensor) if sensor else truth
        v = list(_INPUT_VALUES(truth))  # the fields in order, changed by index, built once
        for name, value in sensor.items():
            v[_INPUT_INDEX[name]] = value
        (v[_NORTH], v[_EAST], v[_VN], v[_VE], v[_ROLL], v[_AIR]) = err = _draw_errors(
            s, v[_NORTH], v[_EAST], v[_VN], v[_VE], v[_ROLL], v[_AIR], self._draws)
        v[_LAT], v[_LON], _ = self._plane.local_to_geodetic(err[0], err[1], 0.0)
        est = _new_input(*v)
        if not self._delay.frames:
            return est
        return replaced(self._delay(est), t_us=sensor.get("t_us", truth.t_us))


def noise_from_mission(noise) -> NoiseSpec:
    """The mission's ``environment.noise`` section as a :class:`NoiseSpec` (SI units)."""
    return NoiseSpec(noise.position_m, noise.velocity_mps, math.radians(noise.attitude_deg),
                     noise.airspeed_mps, noise.position_bias_m[0], noise.position_bias_m[1],
                     noise.delay_s)
