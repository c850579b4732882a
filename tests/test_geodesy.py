"""Geodesy: WGS-84 conversions and the mission's local frame.

Tolerances: round trips within 1e-6 m (the bound asked is 1 mm) inside 20 km of the origin
and -500..5000 m of altitude; ECEF against the published WGS-84 ellipsoid to 1e-6 m.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cpf_guidance.core.geodesy import (
    WGS84_A_M,
    GeodeticOrigin,
    LocalTangentPlane,
    StartState,
    ecef_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_local,
    geodetic_to_ned,
    local_to_geodetic,
    ned_to_geodetic,
)

ROUND_TRIP_M = 1e-6

origins = st.builds(GeodeticOrigin,
                    lat_deg=st.floats(-80.0, 80.0),
                    lon_deg=st.floats(-180.0, 180.0),
                    alt_m=st.floats(-100.0, 3000.0))
offsets = st.tuples(st.floats(-20_000.0, 20_000.0), st.floats(-20_000.0, 20_000.0),
                    st.floats(-500.0, 5000.0))


@settings(max_examples=300, deadline=None)
@given(origins, offsets)
def test_local_round_trip(origin: GeodeticOrigin, off: tuple[float, float, float]) -> None:
    n, e, a = off
    lat, lon, h = local_to_geodetic(n, e, a, origin)
    n2, e2, a2 = geodetic_to_local(lat, lon, h, origin)
    assert abs(n2 - n) < ROUND_TRIP_M and abs(e2 - e) < ROUND_TRIP_M
    assert abs(a2 - a) < ROUND_TRIP_M
    assert h == pytest.approx(origin.alt_m + a, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(origins, offsets)
def test_ned_round_trip(origin: GeodeticOrigin, off: tuple[float, float, float]) -> None:
    n, e, a = off
    lat, lon, h = ned_to_geodetic(n, e, -a, origin)
    n2, e2, d2 = geodetic_to_ned(lat, lon, h, origin)
    assert abs(n2 - n) < ROUND_TRIP_M and abs(e2 - e) < ROUND_TRIP_M
    assert abs(d2 + a) < ROUND_TRIP_M


@settings(max_examples=200, deadline=None)
@given(st.floats(-89.9, 89.9), st.floats(-180.0, 180.0), st.floats(-1000.0, 50_000.0))
def test_ecef_round_trip(lat: float, lon: float, h: float) -> None:
    lat2, lon2, h2 = ecef_to_geodetic(*geodetic_to_ecef(lat, lon, h))
    # 1e-10 deg of latitude is 1.1e-5 m
    assert lat2 == pytest.approx(lat, abs=1e-10)
    assert math.remainder(lon2 - lon, 360.0) == pytest.approx(0.0, abs=1e-10)
    assert h2 == pytest.approx(h, abs=1e-6)


def test_ecef_known_points() -> None:
    x, y, z = geodetic_to_ecef(0.0, 0.0, 0.0)
    assert (x, y, z) == pytest.approx((WGS84_A_M, 0.0, 0.0), abs=1e-6)
    x, y, z = geodetic_to_ecef(90.0, 0.0, 0.0)
    assert z == pytest.approx(6356752.314245, abs=1e-6)  # WGS-84 semi-minor axis
    assert math.hypot(x, y) == pytest.approx(0.0, abs=1e-6)


def test_axes_and_curvature() -> None:
    o = GeodeticOrigin(47.0, 8.0, 400.0)
    ltp = LocalTangentPlane(o)
    assert ltp.geodetic_to_ned(47.0, 8.0, 400.0) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    # north is north, east is east (to the first order), 1 km away
    lat, lon, _ = ltp.local_to_geodetic(1000.0, 0.0, 0.0)
    assert lat > 47.0 and lon == pytest.approx(8.0, abs=1e-12)
    lat, lon, _ = ltp.local_to_geodetic(0.0, 1000.0, 0.0)
    assert lon > 8.0
    # 20 km away the tangent plane lies d^2 / 2R ~ 31 m below the ellipsoid; the local
    # frame's altitude is the height above the origin, not the tangent-plane "up"
    lat, lon, h = ltp.local_to_geodetic(0.0, 20_000.0, 0.0)
    assert h == pytest.approx(400.0, abs=1e-9)
    assert -ltp.geodetic_to_ned(lat, lon, h)[2] == pytest.approx(-31.3, abs=0.2)
    # the rotation to the local-level axes is the identity at the origin
    m = ltp.ned_axes_at(47.0, 8.0)
    assert m == pytest.approx((1, 0, 0, 0, 1, 0, 0, 0, 1), abs=1e-12)


def test_invalid_values() -> None:
    with pytest.raises(ValueError, match="lat_deg"):
        GeodeticOrigin(95.0, 0.0)
    with pytest.raises(ValueError, match="alt_m"):
        GeodeticOrigin(0.0, 0.0, math.nan)
    with pytest.raises(ValueError, match="airspeed_mps"):
        StartState(0.0, 0.0, 100.0, 0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(origins, offsets)
def test_hot_path_matches_general_functions(origin: GeodeticOrigin,
                                            off: tuple[float, float, float]) -> None:
    """geodetic_to_local_and_axes == geodetic_to_local + ned_axes_at, to 1e-9 (m, -)."""
    ltp = LocalTangentPlane(origin)
    lat, lon, h = ltp.local_to_geodetic(*off)
    n, e, a, m00, m01, m10, m11 = ltp.geodetic_to_local_and_axes(lat, lon, h)
    assert (n, e, a) == pytest.approx(ltp.geodetic_to_local(lat, lon, h), abs=1e-9)
    m = ltp.ned_axes_at(lat, lon)
    assert (m00, m01, m10, m11) == pytest.approx((m[0], m[1], m[3], m[4]), abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(origins, offsets)
def test_local_to_geodetic_is_the_iteration_of_ned_to_geodetic_bit_for_bit(
        origin: GeodeticOrigin, off: tuple[float, float, float]) -> None:
    """The written-out local_to_geodetic (every aircraft, every frame) gives exactly what
    solving h(d) = h0 by steps of ned_to_geodetic gives (the same floats, ==)."""
    ltp = LocalTangentPlane(origin)
    n, e, a = off
    d = (n * n + e * e) / (2.0 * WGS84_A_M)
    lat = lon = 0.0
    for _ in range(6):
        lat, lon, h = ltp.ned_to_geodetic(n, e, d)
        if abs(h - origin.alt_m) < 1e-9:
            break
        d += h - origin.alt_m
    assert ltp.local_to_geodetic(n, e, a) == (lat, lon, origin.alt_m + a)
