"""The telemetry view: what a companion sees of an aircraft, quantized as ArduPlane sends it.

Both the SITL (autopilot stand-in → MAVLink → companion) and the in-process simulation pass
an aircraft's state through :func:`quantize` and back through :func:`estimate_from_telemetry`,
so a companion computes from the same numbers either way, bit for bit. Nothing here does I/O
or imports pymavlink: the field sets below carry MAVLink's field names, scalings and dtypes,
and :mod:`cpf_guidance.wire.codec` turns them into messages and back without changing a bit
(float fields hold values already rounded to float32; integer fields hold in-range ints).

Scalings and rounding (from ArduPilot's GCS_MAVLink send functions; C casts truncate toward
zero, float fields are IEEE float32, rounded to nearest):

========================  =====================================================================
GLOBAL_POSITION_INT (33)  time_boot_ms = t_us // 1000 (mod 2**32); lat, lon = round(deg·1e7)
                          (ArduPilot's Location holds int32 1e-7°; its EKF offset arithmetic is
                          not reproduced, nearest is used); alt = trunc(alt_msl·100)·10 mm
                          (Location.alt is int32 cm); relative_alt = trunc(f32(rel)·1000) mm;
                          vx, vy, vz = trunc(f32(v)·100) cm/s, clipped to int16;
                          hdg = yaw_sensor: trunc(deg(yaw)·100) cd, +36000 if negative.
LOCAL_POSITION_NED (32)   f32 of north, east, down (m) and vn, ve, vd (m/s), from the EKF origin.
ATTITUDE (30)             f32 of roll, pitch, yaw (yaw wrapped to [-π, π)), p, q, r (rad/s).
VFR_HUD (74)              airspeed, groundspeed f32 (m/s); heading = (yaw_sensor // 100) % 360;
                          throttle = trunc(100·throttle_frac) clipped to [0, 100] %;
                          alt = f32(alt_cm·0.01) m AMSL; climb = f32(−vd) m/s.
WIND (168, ardupilotmega) direction = f32(deg(atan2(−we, −wn))), the direction the wind comes
                          from, in (−180, 180]; speed = f32(|w|) (3-D norm, as ArduPlane);
                          speed_z = f32(wd) (NED, positive down).
SYSTEM_TIME (2)           time_unix_usec = unix_epoch_us + t_us, or 0 when the epoch is unknown
                          (ArduPilot sends 0 without GPS time); time_boot_ms as above.
========================  =====================================================================

Geodesy: the mission's local frame (x North, y East, MATH.md) is the one of
:mod:`cpf_guidance.core.geodesy` (the tangent plane at the mission origin, heights along the
ellipsoid normal), reached through :func:`cpf_guidance.core.geodesy.tangent_plane` with the origin
as plain floats; truth, stand-ins and companions all use it.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from cpf_guidance.core.frozen import builder
from cpf_guidance.core.types import VehicleEstimate, seconds
from cpf_guidance.core.geodesy import tangent_plane

__all__ = [
    "TelemetryInput",
    "GlobalPositionInt",
    "LocalPositionNed",
    "Attitude",
    "VfrHud",
    "Wind",
    "SystemTime",
    "TelemetryFrame",
    "quantize",
    "estimate_from_telemetry",
    "f32",
    "yaw_sensor_cd",
]


_F32 = struct.Struct("<f")


def f32(x: float) -> float:
    """``x`` rounded to the nearest IEEE float32 (±inf beyond its range), as a Python float."""
    try:
        return _F32.unpack(_F32.pack(x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def _trunc_int(x: float, lo: int, hi: int) -> int:
    """C-style float → int conversion: truncate toward zero, then clip to [lo, hi] (0 for NaN)."""
    if x != x:  # NaN
        return 0
    if x >= hi:
        return hi
    if x <= lo:
        return lo
    return int(x)


def _wrap_pi(a: float) -> float:
    """Angle wrapped to [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def yaw_sensor_cd(yaw_rad: float) -> int:
    """ArduPilot's ``yaw_sensor``: heading in integer centidegrees, 0..35999."""
    cd = _trunc_int(math.degrees(_wrap_pi(yaw_rad)) * 100.0, -18000, 18000)
    if cd < 0:
        cd += 36000
    return cd % 36000


# ---------------------------------------------------------------------------------------------
# Input: the state an autopilot would estimate (truth, or truth plus sensor noise)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class TelemetryInput:
    """An aircraft's state as its autopilot knows it, SI units, at autopilot time ``t_us``.

    Attributes
    ----------
    t_us : autopilot time since boot, integer µs.
    lat_deg, lon_deg : geodetic position, degrees.
    alt_msl_m : altitude above mean sea level, m.
    rel_alt_m : altitude above home, m.
    vn_mps, ve_mps, vd_mps : ground velocity, NED, m/s.
    roll_rad, pitch_rad, yaw_rad : Euler angles (yaw from North, clockwise), rad.
    p_radps, q_radps, r_radps : body rates, rad/s.
    airspeed_mps : airspeed as the autopilot reports it, m/s.
    throttle_frac : throttle, 0..1.
    wind_n_mps, wind_e_mps, wind_d_mps : wind (velocity of the air mass), NED, m/s.
    north_m, east_m, down_m : position from the autopilot's EKF origin (LOCAL_POSITION_NED), m.
    """

    t_us: int
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    rel_alt_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_radps: float = 0.0
    q_radps: float = 0.0
    r_radps: float = 0.0
    airspeed_mps: float = 0.0
    throttle_frac: float = 0.0
    wind_n_mps: float = 0.0
    wind_e_mps: float = 0.0
    wind_d_mps: float = 0.0
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0

    @property
    def groundspeed_mps(self) -> float:
        return math.hypot(self.vn_mps, self.ve_mps)


# ---------------------------------------------------------------------------------------------
# Field sets, one per MAVLink message; field names and order are MAVLink's
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class GlobalPositionInt:
    """GLOBAL_POSITION_INT (33): lat/lon degE7, alt/relative_alt mm, vx/vy/vz cm/s, hdg cdeg."""

    time_boot_ms: int
    lat: int
    lon: int
    alt: int
    relative_alt: int
    vx: int
    vy: int
    vz: int
    hdg: int


@dataclass(frozen=True, slots=True)
class LocalPositionNed:
    """LOCAL_POSITION_NED (32): float32 m and m/s from the EKF origin."""

    time_boot_ms: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE (30): float32 rad and rad/s."""

    time_boot_ms: int
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float


@dataclass(frozen=True, slots=True)
class VfrHud:
    """VFR_HUD (74): airspeed/groundspeed m/s, heading deg, throttle %, alt m AMSL, climb m/s."""

    airspeed: float
    groundspeed: float
    heading: int
    throttle: int
    alt: float
    climb: float


@dataclass(frozen=True, slots=True)
class Wind:
    """WIND (168, ardupilotmega): direction the wind comes from (deg), 3-D speed, speed_z (down)."""

    direction: float
    speed: float
    speed_z: float


@dataclass(frozen=True, slots=True)
class SystemTime:
    """SYSTEM_TIME (2): time_unix_usec (0 = unknown), time_boot_ms."""

    time_unix_usec: int
    time_boot_ms: int


TelemetryPart = GlobalPositionInt | LocalPositionNed | Attitude | VfrHud | Wind | SystemTime


@dataclass(frozen=True, slots=True)
class TelemetryFrame:
    """Every telemetry message an ArduPlane-like autopilot sends, for one instant."""

    global_position_int: GlobalPositionInt
    local_position_ned: LocalPositionNed
    attitude: Attitude
    vfr_hud: VfrHud
    wind: Wind
    system_time: SystemTime

    def parts(self) -> tuple[TelemetryPart, ...]:
        return (
            self.global_position_int,
            self.local_position_ned,
            self.attitude,
            self.vfr_hud,
            self.wind,
            self.system_time,
        )

    def estimate(
        self, origin_lat_deg: float, origin_lon_deg: float, origin_alt_m: float
    ) -> VehicleEstimate:
        """:func:`estimate_from_telemetry` of this frame (velocity from GLOBAL_POSITION_INT)."""
        return estimate_from_telemetry(
            self.global_position_int,
            self.attitude,
            self.vfr_hud,
            self.wind,
            origin_lat_deg=origin_lat_deg,
            origin_lon_deg=origin_lon_deg,
            origin_alt_m=origin_alt_m,
        )


_I16 = (-32768, 32767)
_I32 = (-(2**31), 2**31 - 1)


_F32_STAGE1 = struct.Struct("<20f")
_F32_STAGE2 = struct.Struct("<4f")


def _f32_all(packer: struct.Struct, values: tuple[float, ...]) -> tuple[float, ...]:
    """:func:`f32` of every value in one pack/unpack (the same rounding: the same C cast);
    value by value, with :func:`f32`'s ±inf, when one is beyond float32's range."""
    try:
        return packer.unpack(packer.pack(*values))
    except OverflowError:
        return tuple(f32(v) for v in values)


# the field sets built without the frozen __init__'s cost (the same objects)
_new_gpi, _new_lpn, _new_att, _new_hud, _new_wind, _new_systime, _new_frame = (
    builder(c) for c in (GlobalPositionInt, LocalPositionNed, Attitude, VfrHud, Wind,
                         SystemTime, TelemetryFrame))


def quantize(state: TelemetryInput, unix_epoch_us: int | None = None) -> TelemetryFrame:
    """The telemetry an ArduPlane-like autopilot sends for ``state`` (see the module table).

    ``unix_epoch_us`` is the UNIX time (µs) of autopilot boot for SYSTEM_TIME, or None when
    unknown (then time_unix_usec = 0, as ArduPilot without GPS time).

    The float32 roundings are done in two batches (what is rounded, then what is scaled
    from rounded values); the result is bit for bit that of rounding each value with
    :func:`f32`, as the table above writes it.
    """
    boot_ms = (state.t_us // 1000) % (2**32)
    yaw_cd = yaw_sensor_cd(state.yaw_rad)
    alt_cm = _trunc_int(state.alt_msl_m * 100.0, *_I32)
    wn, we, wd = state.wind_n_mps, state.wind_e_mps, state.wind_d_mps
    vd = state.vd_mps
    (rel32, vn32, ve32, vd32, x32, y32, z32, roll32, pitch32, yaw32, p32, q32, r32, air32,
     gs32, alt32, climb32, wdir32, wspd32, wz32) = _f32_all(_F32_STAGE1, (
        state.rel_alt_m, state.vn_mps, state.ve_mps, vd, state.north_m, state.east_m,
        state.down_m, state.roll_rad, state.pitch_rad, _wrap_pi(state.yaw_rad),
        state.p_radps, state.q_radps, state.r_radps, state.airspeed_mps,
        state.groundspeed_mps, alt_cm * 0.01, -vd, math.degrees(math.atan2(-we, -wn)),
        math.sqrt(wn * wn + we * we + wd * wd), wd))
    rel_mm, vx_cm, vy_cm, vz_cm = _f32_all(_F32_STAGE2, (
        rel32 * 1000.0, vn32 * 100.0, ve32 * 100.0, vd32 * 100.0))
    gpi = _new_gpi(
        boot_ms,
        _trunc_int(round(state.lat_deg * 1e7), *_I32),
        _trunc_int(round(state.lon_deg * 1e7), *_I32),
        _trunc_int(alt_cm * 10.0, *_I32),
        _trunc_int(rel_mm, *_I32),
        _trunc_int(vx_cm, *_I16),
        _trunc_int(vy_cm, *_I16),
        _trunc_int(vz_cm, *_I16),
        yaw_cd,
    )
    lpn = _new_lpn(boot_ms, x32, y32, z32, vn32, ve32, vd32)
    att = _new_att(boot_ms, roll32, pitch32, yaw32, p32, q32, r32)
    hud = _new_hud(air32, gs32, (yaw_cd // 100) % 360,
                   _trunc_int(state.throttle_frac * 100.0, 0, 100), alt32, climb32)
    wind = _new_wind(wdir32, wspd32, wz32)
    systime = _new_systime(0 if unix_epoch_us is None else unix_epoch_us + state.t_us, boot_ms)
    return _new_frame(gpi, lpn, att, hud, wind, systime)


def estimate_from_telemetry(
    position: GlobalPositionInt,
    attitude: Attitude,
    vfr_hud: VfrHud,
    wind: Wind | None = None,
    local_position: LocalPositionNed | None = None,
    *,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_alt_m: float,
    eas2tas: float | None = None,
) -> VehicleEstimate:
    """What the guidance knows of its aircraft, from telemetry, in the mission's local frame.

    Time is GLOBAL_POSITION_INT.time_boot_ms (the autopilot's clock, DESIGN.md "Time");
    position from its lat/lon/alt about the origin (``origin_alt_m`` AMSL); ground velocity
    from LOCAL_POSITION_NED (float32) when given, else from GLOBAL_POSITION_INT (cm/s);
    airspeed from VFR_HUD; roll and yaw from ATTITUDE; horizontal wind from WIND (zero when
    None), with the 3-D speed reduced to its horizontal part. ``eas2tas`` given: VFR_HUD's
    airspeed is equivalent airspeed (ArduPlane's), the estimate's true airspeed is it times
    ``eas2tas``, and the estimate carries that ratio; None: VFR_HUD's airspeed as it is, the
    ratio 1.
    """
    north_m, east_m, _ = tangent_plane(origin_lat_deg, origin_lon_deg, origin_alt_m
                                       ).geodetic_to_local(position.lat * 1e-7,
                                                           position.lon * 1e-7, origin_alt_m)
    if local_position is not None:
        vn, ve = local_position.vx, local_position.vy
    else:
        vn, ve = position.vx / 100.0, position.vy / 100.0
    if wind is not None:
        horiz = math.sqrt(max(wind.speed * wind.speed - wind.speed_z * wind.speed_z, 0.0))
        d = math.radians(wind.direction)
        wind_n, wind_e = -horiz * math.cos(d), -horiz * math.sin(d)
    else:
        wind_n = wind_e = 0.0
    return VehicleEstimate(
        t_s=seconds(position.time_boot_ms * 1000),
        north_m=north_m,
        east_m=east_m,
        alt_m=position.alt / 1000.0 - origin_alt_m,
        vn_mps=vn,
        ve_mps=ve,
        airspeed_mps=vfr_hud.airspeed if eas2tas is None else vfr_hud.airspeed * eas2tas,
        roll_rad=attitude.roll,
        yaw_rad=attitude.yaw,
        wind_n_mps=wind_n,
        wind_e_mps=wind_e,
        eas2tas=1.0 if eas2tas is None else eas2tas,
    )
