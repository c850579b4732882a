"""Telemetry quantization (ArduPlane's scalings) and the way back to a VehicleEstimate."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cpf_guidance.core.types import seconds
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.wire.codec import LinkCodec, telemetry_from_mavlink, telemetry_to_mavlink
from cpf_guidance.wire.telemetry import (
    TelemetryInput,
    estimate_from_telemetry,
    f32,
    quantize,
    yaw_sensor_cd,
)

ORIGIN = (47.397742, 8.545594, 488.0)


def make_state(**kw) -> TelemetryInput:
    base = dict(
        t_us=0,
        lat_deg=ORIGIN[0],
        lon_deg=ORIGIN[1],
        alt_msl_m=ORIGIN[2] + 100.0,
        rel_alt_m=100.0,
        vn_mps=20.0,
        ve_mps=0.0,
        vd_mps=0.0,
        roll_rad=0.0,
        pitch_rad=0.0,
        yaw_rad=0.0,
        airspeed_mps=20.0,
    )
    base.update(kw)
    return TelemetryInput(**base)


# -- ArduPilot's integer rounding, by example -----------------------------------------------
def test_integer_fields_truncate_like_c_casts():
    s = make_state(
        vn_mps=-1.239,
        ve_mps=1.239,
        vd_mps=0.0099,
        rel_alt_m=-0.0015,
        alt_msl_m=588.129,
        throttle_frac=0.999,
        yaw_rad=math.radians(-0.1055),
    )
    f = quantize(s)
    g = f.global_position_int
    assert (g.vx, g.vy, g.vz) == (-123, 123, 0)  # toward zero, cm/s
    assert g.relative_alt == -1  # mm, toward zero
    assert g.alt == 588120  # Location.alt holds whole cm
    assert g.hdg == 35990 and f.vfr_hud.heading == 359  # -10.55 cd -> -10 -> +36000
    assert f.vfr_hud.throttle == 99
    assert f.vfr_hud.alt == f32(588.12)


def test_int16_velocity_saturates():
    g = quantize(make_state(vn_mps=400.0, ve_mps=-400.0)).global_position_int
    assert (g.vx, g.vy) == (32767, -32768)


def test_float_fields_are_float32():
    f = quantize(make_state(roll_rad=0.1, airspeed_mps=21.1))
    assert f.attitude.roll == f32(0.1) != 0.1
    assert f.vfr_hud.airspeed == f32(21.1)
    assert f32(1e40) == math.inf and f32(-1e40) == -math.inf


@pytest.mark.parametrize(
    "yaw_deg, cd",
    [
        (0.0, 0),
        (90.004, 9000),
        (-90.004, 27000),
        (179.9995, 17999),
        (358.9949, 35900),
        (-180.0, 18000),
    ],
)
def test_yaw_sensor(yaw_deg, cd):
    assert yaw_sensor_cd(math.radians(yaw_deg)) == cd


def test_attitude_yaw_is_wrapped():
    assert quantize(make_state(yaw_rad=3 * math.pi / 2)).attitude.yaw == f32(-math.pi / 2)


@pytest.mark.parametrize(
    "wn, we, direction", [(-5.0, 0.0, 0.0), (0.0, -5.0, 90.0), (5.0, 0.0, 180.0), (0.0, 5.0, -90.0)]
)
def test_wind_direction_is_where_it_comes_from(wn, we, direction):
    w = quantize(make_state(wind_n_mps=wn, wind_e_mps=we, wind_d_mps=0.0)).wind
    assert abs(math.remainder(w.direction - direction, 360.0)) < 1e-4  # 180 may come as -180
    assert w.speed == pytest.approx(5.0)


def test_time_fields():
    f = quantize(make_state(t_us=2**32 * 1000 + 5_999), unix_epoch_us=10**15)
    assert f.global_position_int.time_boot_ms == 5  # wraps like uint32 ms since boot
    assert f.system_time.time_unix_usec == 10**15 + 2**32 * 1000 + 5_999
    assert quantize(make_state()).system_time.time_unix_usec == 0  # unknown epoch


# -- geodesy --------------------------------------------------------------------------------
def test_geodesy_scale_and_inverse():
    # the mission frame is the tangent plane of cpf_guidance.core.geodesy: near the origin a degree
    # scales as the WGS84 radii of curvature (0.01° of latitude at the equator: 1105.743 m,
    # 0.01° of longitude at 60°: 558.0 m), far out it is the plane's projection
    n, _, _ = tangent_plane(0.0, 0.0).geodetic_to_local(0.01, 0.0, 0.0)
    assert n == pytest.approx(1105.743, abs=0.01)
    _, e, _ = tangent_plane(60.0, 0.0).geodetic_to_local(60.0, 0.01, 0.0)
    assert e == pytest.approx(558.0, abs=0.1)
    from cpf_guidance.core.geodesy import GeodeticOrigin, LocalTangentPlane
    plane = LocalTangentPlane(GeodeticOrigin(47.0, 8.0, 400.0))
    assert tangent_plane(47.0, 8.0, 400.0).geodetic_to_local(47.1, 8.2, 400.0) == \
        plane.geodetic_to_local(47.1, 8.2, 400.0)  # the cached plane is the same plane
    here = tangent_plane(*ORIGIN[:2])
    lat, lon, _ = here.local_to_geodetic(1234.5, -987.25, 0.0)
    back = here.geodetic_to_local(lat, lon, 0.0)[:2]
    assert back == pytest.approx((1234.5, -987.25), abs=1e-7)
    far = tangent_plane(10.0, 179.99)
    lat, lon, _ = far.local_to_geodetic(0.0, 5000.0, 0.0)  # across the antimeridian
    assert lon < -179.9 and far.geodetic_to_local(lat, lon, 0.0)[1] == pytest.approx(5000.0)


# -- round trip quantize → estimate ----------------------------------------------------------
coord = st.floats(-50_000.0, 50_000.0)
speed = st.floats(-60.0, 60.0)
angle = st.floats(-math.pi, math.pi)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-70.0, 70.0),
    st.floats(-180.0, 180.0),
    coord,
    coord,
    st.floats(-400.0, 5000.0),
    speed,
    speed,
    speed,
    angle,
    angle,
    st.floats(5.0, 60.0),
    st.floats(-20.0, 20.0),
    st.floats(-20.0, 20.0),
    st.floats(-5.0, 5.0),
    st.integers(0, 2**40),
)
def test_estimate_recovers_the_state_within_stated_bounds(
    lat0, lon0, north, east, alt_rel, vn, ve, vd, roll, yaw, aspd, wn, we, wd, t_us
):
    alt0 = 100.0
    lat, lon, _ = tangent_plane(lat0, lon0, alt0).local_to_geodetic(north, east, 0.0)
    s = TelemetryInput(
        t_us=t_us,
        lat_deg=lat,
        lon_deg=lon,
        alt_msl_m=alt0 + alt_rel,
        rel_alt_m=alt_rel,
        vn_mps=vn,
        ve_mps=ve,
        vd_mps=vd,
        roll_rad=roll,
        pitch_rad=0.0,
        yaw_rad=yaw,
        airspeed_mps=aspd,
        wind_n_mps=wn,
        wind_e_mps=we,
        wind_d_mps=wd,
    )
    f = quantize(s)
    e = f.estimate(lat0, lon0, alt0)
    assert math.hypot(e.north_m - north, e.east_m - east) <= 0.01  # 1 cm (1e-7 deg steps)
    assert abs(e.alt_m - alt_rel) <= 0.0100001  # whole cm, truncated toward zero
    assert abs(e.vn_mps - vn) <= 0.0101 and abs(e.ve_mps - ve) <= 0.0101  # cm/s
    assert (
        abs(e.roll_rad - roll) <= 1e-6 and abs(math.remainder(e.yaw_rad - yaw, 2 * math.pi)) <= 1e-6
    )
    assert e.airspeed_mps == pytest.approx(aspd, rel=1e-7)
    # WIND carries the 3-D speed and the vertical part in float32; the horizontal part is
    # their difference of squares, so its error grows as |w|² ε32 / |w_h| (ε32 = 2^-24)
    w2 = wn * wn + we * we + wd * wd
    horiz = math.hypot(wn, we)
    tol = 1e-4 + 4.0 * w2 * 2.0**-24 / max(horiz, 1e-9)
    assert abs(e.wind_n_mps - wn) <= tol and abs(e.wind_e_mps - we) <= tol
    assert e.t_s == seconds(t_us // 1000 * 1000)
    # the float32 velocities of LOCAL_POSITION_NED, when used, are finer
    e2 = estimate_from_telemetry(
        f.global_position_int,
        f.attitude,
        f.vfr_hud,
        f.wind,
        f.local_position_ned,
        origin_lat_deg=lat0,
        origin_lon_deg=lon0,
        origin_alt_m=alt0,
    )
    assert e2.vn_mps == pytest.approx(vn, rel=1e-7, abs=1e-12)


def test_in_process_and_wire_estimates_are_bit_identical():
    s = make_state(
        t_us=987_654_321,
        lat_deg=47.4,
        lon_deg=8.55,
        vn_mps=17.123,
        ve_mps=-9.87,
        roll_rad=0.33,
        yaw_rad=2.1,
        airspeed_mps=19.9,
        wind_n_mps=2.0,
        wind_e_mps=-1.0,
    )
    frame = quantize(s)
    direct = frame.estimate(*ORIGIN)
    tx, rx = LinkCodec(1), LinkCodec(255)
    msgs = rx.decode_datagram(b"".join(tx.encode(m) for m in telemetry_to_mavlink(frame))).messages
    gpi, lpn, att, hud, wind, _ = (telemetry_from_mavlink(m) for m in msgs)
    wire = estimate_from_telemetry(
        gpi,
        att,
        hud,
        wind,
        origin_lat_deg=ORIGIN[0],
        origin_lon_deg=ORIGIN[1],
        origin_alt_m=ORIGIN[2],
    )
    assert wire == direct


@pytest.mark.parametrize("ratio", [1.0, 1.0123456789, 1.37, 0.999])
def test_estimate_with_eas2tas_is_the_estimate_with_its_airspeed_scaled(ratio):
    """estimate_from_telemetry(eas2tas=r) is, field for field and bit for bit, the plain
    estimate with airspeed · r and the ratio r (what a companion flies on: VFR_HUD is EAS)."""
    from cpf_guidance.core.types import replaced

    frame = quantize(make_state(t_us=123_456_000, lat_deg=47.4, lon_deg=8.55, vn_mps=17.1,
                                ve_mps=-9.9, airspeed_mps=19.9, wind_n_mps=2.0,
                                wind_e_mps=-1.0))
    args = (frame.global_position_int, frame.attitude, frame.vfr_hud, frame.wind,
            frame.local_position_ned)
    kw = dict(origin_lat_deg=ORIGIN[0], origin_lon_deg=ORIGIN[1], origin_alt_m=ORIGIN[2])
    plain = estimate_from_telemetry(*args, **kw)
    assert plain.eas2tas == 1.0 and plain.airspeed_mps is frame.vfr_hud.airspeed
    scaled = estimate_from_telemetry(*args, **kw, eas2tas=ratio)
    assert scaled == replaced(plain, airspeed_mps=plain.airspeed_mps * ratio, eas2tas=ratio)


def test_replaced_is_dataclasses_replace():
    from dataclasses import fields, replace

    from cpf_guidance.core.types import AutopilotCommand, VehicleEstimate, replaced

    s = make_state(t_us=123_456, throttle_frac=0.4, wind_n_mps=-2.0, down_m=-100.0)
    e = VehicleEstimate(1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 0.1, 0.2, 0.3, 0.4, 1.1)
    for obj in (s, e):
        for i, f in enumerate(fields(obj)):
            value = 1000 + i if f.name == "t_us" else 0.5 + i
            assert replaced(obj, **{f.name: value}) == replace(obj, **{f.name: value})
        assert replaced(obj) == obj
        with pytest.raises(KeyError):
            replaced(obj, no_such_field=1.0)
    both = {"airspeed_mps": 17.25, "t_us": 9}
    assert replaced(s, **both) == replace(s, **both)
    cmd = AutopilotCommand(0.1, 20.0, 100.0)
    assert replaced(cmd, roll_rad=0.2) == replace(cmd, roll_rad=0.2)
