"""The mission's local frame and its link to geodetic coordinates (WGS-84).

Frames and conventions (MATH.md):

- Geodetic: latitude and longitude in degrees (edges only), height in metres above the
  WGS-84 ellipsoid (what JSBSim calls ``position/geod-alt``).
- ECEF: Earth-centred, Earth-fixed, metres.
- NED about the origin: the exact local tangent plane at :class:`GeodeticOrigin`, x North,
  y East, z Down, metres; :func:`geodetic_to_ned` / :func:`ned_to_geodetic` are exact
  inverses (ECEF-based).
- The mission's local frame (``north_m, east_m, alt_m``), used everywhere else in the code:
  ``north_m, east_m`` are the tangent-plane North and East of the point brought along its
  ellipsoid normal to the origin's height, and ``alt_m`` is the height above the origin,
  ``h - origin.alt_m``. So a vertical line maps to one (north, east), and an aircraft that
  holds its geodetic height (as the altitude loop does) holds ``alt_m``, also 20 km away
  where the tangent plane is 31 m below the ellipsoid. :func:`geodetic_to_local` is closed
  form; :func:`local_to_geodetic` solves one scalar equation by a few Newton steps.

Both round trips agree to better than 1e-6 m within 20 km of the origin (tests).
:class:`LocalTangentPlane` holds the origin's precomputed trigonometry for the hot path;
:func:`tangent_plane` gives the (cached) plane of an origin held as plain floats.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

__all__ = [
    "WGS84_A_M",
    "WGS84_F",
    "GeodeticOrigin",
    "StartState",
    "LocalTangentPlane",
    "tangent_plane",
    "geodetic_to_ecef",
    "ecef_to_geodetic",
    "geodetic_to_ned",
    "ned_to_geodetic",
    "geodetic_to_local",
    "local_to_geodetic",
]

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
_B_M = WGS84_A_M * (1.0 - WGS84_F)
_EP2 = _E2 / (1.0 - _E2)  # second eccentricity squared
# products of those that ecef_to_geodetic uses (each formed once, as it was left to right)
_ONE_F = 1.0 - WGS84_F
_EP2_B = _EP2 * _B_M
_E2_A = _E2 * WGS84_A_M


@dataclass(frozen=True, slots=True)
class GeodeticOrigin:
    """The mission origin: where the local frame's (0, 0, 0) is.

    Attributes
    ----------
    lat_deg : geodetic latitude, degrees, in [-89, 89] (the local frame is not meant for
        the poles).
    lon_deg : longitude, degrees, positive East.
    alt_m : height above the WGS-84 ellipsoid, m. The ground of a JSBSim run is flat at this
        height unless told otherwise.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"GeodeticOrigin.{name} must be finite")
        if not -89.0 <= self.lat_deg <= 89.0:
            raise ValueError(f"GeodeticOrigin.lat_deg = {self.lat_deg}: must be within ±89°")


@dataclass(frozen=True, slots=True)
class StartState:
    """Where and how an aircraft starts: trimmed, wings-level, level flight.

    Attributes
    ----------
    north_m, east_m : position in the mission's local frame, m.
    alt_m : height above the mission origin, m (positive up).
    heading_rad : heading of the nose, rad from North (local frame), positive clockwise.
    airspeed_mps : true airspeed, m/s.
    """

    north_m: float
    east_m: float
    alt_m: float
    heading_rad: float
    airspeed_mps: float

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "alt_m", "heading_rad", "airspeed_mps"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"StartState.{name} must be finite")
        if self.airspeed_mps <= 0.0:
            raise ValueError(f"StartState.airspeed_mps = {self.airspeed_mps}: must be > 0")


def geodetic_to_ecef(lat_deg: float, lon_deg: float, h_m: float) -> tuple[float, float, float]:
    """ECEF coordinates (m) of a geodetic point (degrees, metres above the ellipsoid)."""
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - _E2 * sl * sl)
    return ((n + h_m) * cl * math.cos(lon), (n + h_m) * cl * math.sin(lon),
            (n * (1.0 - _E2) + h_m) * sl)


def ecef_to_geodetic(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """Geodetic latitude, longitude (degrees) and height (m) of an ECEF point.

    Bowring's parametric-latitude iteration; two passes give sub-micrometre accuracy for
    points near the Earth's surface. Not for points within ~50 km of the Earth's centre.
    """
    p = math.hypot(x_m, y_m)
    lon = math.atan2(y_m, x_m)
    beta = math.atan2(z_m, p * _ONE_F)  # parametric latitude, first guess
    lat = 0.0
    for _ in range(3):
        sb, cb = math.sin(beta), math.cos(beta)
        lat = math.atan2(z_m + _EP2_B * sb * sb * sb, p - _E2_A * cb * cb * cb)
        beta = math.atan2(_ONE_F * math.sin(lat), math.cos(lat))
    sl, cl = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - _E2 * sl * sl)
    # height along the normal, well conditioned at every latitude
    h = p * cl + z_m * sl - n * (1.0 - _E2 * sl * sl)
    return math.degrees(lat), math.degrees(lon), h


@dataclass(frozen=True)
class LocalTangentPlane:
    """The tangent plane at a :class:`GeodeticOrigin`, with its trigonometry precomputed.

    Attributes
    ----------
    origin : the origin.
    """

    origin: GeodeticOrigin
    _ecef0: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _rot: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        o = self.origin
        object.__setattr__(self, "_ecef0", geodetic_to_ecef(o.lat_deg, o.lon_deg, o.alt_m))
        object.__setattr__(self, "_rot", _ned_rotation(o.lat_deg, o.lon_deg))

    # exact tangent plane -------------------------------------------------------------
    def ecef_to_ned(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
        """NED coordinates (m) about the origin of an ECEF point (m)."""
        x0, y0, z0 = self._ecef0
        dx, dy, dz = x_m - x0, y_m - y0, z_m - z0
        r = self._rot
        return (r[0] * dx + r[1] * dy + r[2] * dz,
                r[3] * dx + r[4] * dy + r[5] * dz,
                r[6] * dx + r[7] * dy + r[8] * dz)

    def ned_to_ecef(self, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
        """ECEF coordinates (m) of a point given in NED about the origin (m)."""
        x0, y0, z0 = self._ecef0
        r = self._rot
        return (x0 + r[0] * n_m + r[3] * e_m + r[6] * d_m,
                y0 + r[1] * n_m + r[4] * e_m + r[7] * d_m,
                z0 + r[2] * n_m + r[5] * e_m + r[8] * d_m)

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float,
                        h_m: float) -> tuple[float, float, float]:
        """NED about the origin (m) of a geodetic point."""
        return self.ecef_to_ned(*geodetic_to_ecef(lat_deg, lon_deg, h_m))

    def ned_to_geodetic(self, n_m: float, e_m: float,
                        d_m: float) -> tuple[float, float, float]:
        """Geodetic latitude, longitude (deg) and height (m) of a NED point about the origin."""
        return ecef_to_geodetic(*self.ned_to_ecef(n_m, e_m, d_m))

    # the mission's local frame -------------------------------------------------------
    def geodetic_to_local(self, lat_deg: float, lon_deg: float,
                          h_m: float) -> tuple[float, float, float]:
        """Local ``(north_m, east_m, alt_m)`` of a geodetic point (see module docstring)."""
        n, e, _ = self.geodetic_to_ned(lat_deg, lon_deg, self.origin.alt_m)
        return n, e, h_m - self.origin.alt_m

    def local_to_geodetic(self, north_m: float, east_m: float,
                          alt_m: float) -> tuple[float, float, float]:
        """Geodetic latitude, longitude (deg) and height (m) of a local-frame point.

        The point (north, east, d) of the tangent plane's normal line that lies at the
        origin's height: h(d) = h0 solved with dh/dd = -cos(angle between normals) ~ -1,
        each step :meth:`ned_to_geodetic` (the part of its ECEF sums without d formed once:
        this runs for every aircraft at every frame; the result is bit for bit the same)."""
        h0 = self.origin.alt_m
        x0, y0, z0 = self._ecef0
        r = self._rot
        # ned_to_ecef's sums, left to right: the part without d does not change
        xa = x0 + r[0] * north_m + r[3] * east_m
        ya = y0 + r[1] * north_m + r[4] * east_m
        za = z0 + r[2] * north_m + r[5] * east_m
        r6, r7, r8 = r[6], r[7], r[8]
        d = (north_m * north_m + east_m * east_m) / (2.0 * WGS84_A_M)
        lat = lon = 0.0
        for _ in range(6):
            lat, lon, h = ecef_to_geodetic(xa + r6 * d, ya + r7 * d, za + r8 * d)
            err = h - h0
            if abs(err) < 1e-9:
                break
            d += err
        return lat, lon, h0 + alt_m

    def geodetic_to_local_and_axes(
            self, lat_deg: float, lon_deg: float,
            h_m: float) -> tuple[float, float, float, float, float, float, float]:
        """:meth:`geodetic_to_local` and the horizontal block of :meth:`ned_axes_at`, at once.

        The hot path of a simulation: one set of trigonometric calls for both.

        Returns
        -------
        (north_m, east_m, alt_m, m00, m01, m10, m11)
            The local-frame point, and the 2x2 block ``[[m00, m01], [m10, m11]]`` that maps
            a horizontal (north, east) vector in the local-level axes at the point to the
            origin's (north, east) axes.
        """
        lat = math.radians(lat_deg)
        lon = math.radians(lon_deg)
        sl, cl = math.sin(lat), math.cos(lat)
        so, co = math.sin(lon), math.cos(lon)
        h0 = self.origin.alt_m
        n = WGS84_A_M / math.sqrt(1.0 - _E2 * sl * sl)
        x0, y0, z0 = self._ecef0
        dx = (n + h0) * cl * co - x0
        dy = (n + h0) * cl * so - y0
        dz = (n * (1.0 - _E2) + h0) * sl - z0
        r = self._rot
        # local-level north axis (-sl co, -sl so, cl) and east axis (-so, co, 0) in ECEF
        nx, ny = -sl * co, -sl * so
        return (r[0] * dx + r[1] * dy + r[2] * dz,
                r[3] * dx + r[4] * dy,
                h_m - h0,
                r[0] * nx + r[1] * ny + r[2] * cl,
                -r[0] * so + r[1] * co,
                r[3] * nx + r[4] * ny,
                -r[3] * so + r[4] * co)

    def ned_axes_at(self, lat_deg: float, lon_deg: float) -> tuple[float, ...]:
        """Rotation from the NED axes at (lat, lon) to the origin's NED axes, row-major 3x3.

        ``v_origin = M @ v_local``: re-expresses a velocity measured in the local-level axes
        at the aircraft (JSBSim's v-north/v-east/v-down) in the origin's axes.
        """
        r0 = self._rot
        r1 = _ned_rotation(lat_deg, lon_deg)
        # M = R0 @ R1^T
        return tuple(r0[3 * i] * r1[3 * j] + r0[3 * i + 1] * r1[3 * j + 1]
                     + r0[3 * i + 2] * r1[3 * j + 2] for i in range(3) for j in range(3))


@functools.lru_cache(maxsize=64)
def tangent_plane(lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> LocalTangentPlane:
    """The :class:`LocalTangentPlane` at the origin (lat_deg, lon_deg, alt_m), built once per
    origin (cached): for callers that hold the origin as plain floats."""
    return LocalTangentPlane(GeodeticOrigin(lat_deg, lon_deg, alt_m))


def _ned_rotation(lat_deg: float, lon_deg: float) -> tuple[float, ...]:
    """Rotation ECEF -> NED at (lat, lon), row-major 3x3 (rows: north, east, down axes)."""
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    return (-sl * co, -sl * so, cl,
            -so, co, 0.0,
            -cl * co, -cl * so, -sl)


def geodetic_to_ned(lat_deg: float, lon_deg: float, h_m: float,
                    origin: GeodeticOrigin) -> tuple[float, float, float]:
    """Exact NED (m) about ``origin`` of a geodetic point (deg, deg, m)."""
    return LocalTangentPlane(origin).geodetic_to_ned(lat_deg, lon_deg, h_m)


def ned_to_geodetic(n_m: float, e_m: float, d_m: float,
                    origin: GeodeticOrigin) -> tuple[float, float, float]:
    """Geodetic (deg, deg, m) of a NED point (m) about ``origin``; inverse of the above."""
    return LocalTangentPlane(origin).ned_to_geodetic(n_m, e_m, d_m)


def geodetic_to_local(lat_deg: float, lon_deg: float, h_m: float,
                      origin: GeodeticOrigin) -> tuple[float, float, float]:
    """The mission's local ``(north_m, east_m, alt_m)`` of a geodetic point."""
    return LocalTangentPlane(origin).geodetic_to_local(lat_deg, lon_deg, h_m)


def local_to_geodetic(north_m: float, east_m: float, alt_m: float,
                      origin: GeodeticOrigin) -> tuple[float, float, float]:
    """Geodetic (deg, deg, m) of a point of the mission's local frame; inverse of the above."""
    return LocalTangentPlane(origin).local_to_geodetic(north_m, east_m, alt_m)
