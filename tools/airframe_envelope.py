"""Measure an airframe's trimmed level-flight envelope with JsbsimAircraft.

For a grid of true airspeeds, try the trim into straight and level flight at one altitude
(the same trim every run uses: cpf_guidance.vehicles.jsbsim), print alpha, pitch,
throttle and elevator of each trim, then bisect the lowest and highest trimmable airspeed
to 0.05 m/s. A trim "fails" when JSBSim's trim fails or when it ends beyond the airframe's
stall alpha (TrimError).

``--ceiling LO HI`` instead bisects (to 50 m) the highest altitude above mean sea level
between LO and HI at which the airspeeds the guidance may command (min, cruise, max) all
still trim, and names the one that fails above it: the airframe's ``envelope.altitude_max_m``.

Usage::

    python tools/airframe_envelope.py cpfuav [--alt 100] [--origin-alt 0] [--lo 5 --hi 40]
    python tools/airframe_envelope.py cpfuav --ceiling 0 8000
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cpf_guidance.mission.airframes import AirframeSpec, load_airframe  # noqa: E402
from cpf_guidance.core.geodesy import GeodeticOrigin, StartState  # noqa: E402
from cpf_guidance.vehicles.jsbsim import JsbsimAircraft, TrimError  # noqa: E402


def try_trim(spec: AirframeSpec, v: float, alt_m: float,
             origin: GeodeticOrigin) -> JsbsimAircraft | None:
    """The aircraft trimmed at ``v`` m/s, or None when the trim fails."""
    try:
        return JsbsimAircraft(spec, StartState(0.0, 0.0, alt_m, 0.0, v), origin)
    except TrimError:
        return None


def boundary(spec: AirframeSpec, good: float, bad: float, alt_m: float,
             origin: GeodeticOrigin, tol: float = 0.05) -> float:
    """Bisect between a trimmable and an untrimmable speed; return the trimmable side."""
    while abs(bad - good) > tol:
        mid = 0.5 * (good + bad)
        if try_trim(spec, mid, alt_m, origin) is None:
            bad = mid
        else:
            good = mid
    return good


def untrimmable(spec: AirframeSpec, alt_msl_m: float, lat_deg: float) -> list[float]:
    """The envelope's airspeeds (min, cruise, max) that do not trim at ``alt_msl_m``
    (100 m above an origin 100 m lower)."""
    origin = GeodeticOrigin(lat_deg, 8.0, alt_msl_m - 100.0)
    return [v for v in (spec.airspeed_min_mps, spec.airspeed_cruise_mps, spec.airspeed_max_mps)
            if try_trim(spec, v, 100.0, origin) is None]


def ceiling(spec: AirframeSpec, lo_m: float, hi_m: float, lat_deg: float) -> int:
    if untrimmable(spec, lo_m, lat_deg) or not untrimmable(spec, hi_m, lat_deg):
        print(f"the envelope must trim at {lo_m:g} m and not at {hi_m:g} m")
        return 1
    while hi_m - lo_m > 50.0:
        mid = 0.5 * (lo_m + hi_m)
        if untrimmable(spec, mid, lat_deg):
            hi_m = mid
        else:
            lo_m = mid
    failing = ", ".join(f"{v:g}" for v in untrimmable(spec, hi_m, lat_deg))
    print(f"{spec.name}: {spec.airspeed_min_mps:g}, {spec.airspeed_cruise_mps:g} and "
          f"{spec.airspeed_max_mps:g} m/s trim up to {lo_m:.0f} m MSL (ISA); at {hi_m:.0f} m "
          f"{failing} m/s does not")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("airframe")
    ap.add_argument("--alt", type=float, default=100.0, help="altitude above origin, m")
    ap.add_argument("--origin-alt", type=float, default=0.0,
                    help="origin height above the ellipsoid, m (0 = sea level, ISA)")
    ap.add_argument("--lat", type=float, default=47.0)
    ap.add_argument("--lo", type=float, default=None, help="lowest grid speed, m/s")
    ap.add_argument("--hi", type=float, default=None, help="highest grid speed, m/s")
    ap.add_argument("--step", type=float, default=None, help="grid step, m/s")
    ap.add_argument("--ceiling", type=float, nargs=2, metavar=("LO_M", "HI_M"),
                    help="bisect the highest altitude MSL where the envelope trims")
    args = ap.parse_args(argv)
    if args.ceiling:
        return ceiling(load_airframe(args.airframe), *args.ceiling, args.lat)

    spec = load_airframe(args.airframe)
    origin = GeodeticOrigin(args.lat, 8.0, args.origin_alt)
    lo = args.lo if args.lo is not None else 0.6 * spec.stall_speed_mps
    hi = args.hi if args.hi is not None else 1.6 * spec.airspeed_max_mps
    step = args.step if args.step is not None else round(max(0.5, (hi - lo) / 30), 1)
    print(f"# {spec.name}: trimmed straight and level flight at {args.alt:.0f} m above an "
          f"origin at {args.origin_alt:.0f} m (ISA), lat {args.lat}")
    print(f"{'V m/s':>7} {'alpha°':>7} {'pitch°':>7} {'throttle':>8} {'elev':>7} "
          f"{'p.trim':>7}")
    grid = [lo + i * step for i in range(int((hi - lo) / step) + 1)]
    ok: list[float] = []
    for v in grid:
        ac = try_trim(spec, v, args.alt, origin)
        if ac is None:
            print(f"{v:7.2f}   trim fails")
            continue
        ok.append(v)
        f = ac.fdm
        print(f"{v:7.2f} {math.degrees(f['aero/alpha-rad']):7.2f} "
              f"{math.degrees(f['attitude/theta-rad']):7.2f} "
              f"{f['fcs/throttle-cmd-norm']:8.3f} {f['fcs/elevator-pos-norm']:7.3f} "
              f"{f['fcs/pitch-trim-cmd-norm']:7.3f}")
    if not ok:
        print("no trimmable speed on the grid")
        return 1
    vmin, vmax = min(ok), max(ok)
    below = [v for v in grid if v < vmin]
    above = [v for v in grid if v > vmax]
    vmin = boundary(spec, vmin, below[-1], args.alt, origin) if below else vmin
    vmax = boundary(spec, vmax, above[0], args.alt, origin) if above else vmax
    cruise = try_trim(spec, spec.airspeed_cruise_mps, args.alt, origin)
    print()
    print(f"lowest trimmable airspeed : {vmin:.2f} m/s" + ("" if below else " (grid edge)"))
    print(f"highest trimmable airspeed: {vmax:.2f} m/s" + ("" if above else " (grid edge)"))
    if cruise is not None:
        f = cruise.fdm
        print(f"cruise {spec.airspeed_cruise_mps:.1f} m/s: throttle "
              f"{f['fcs/throttle-cmd-norm']:.3f}, alpha {math.degrees(f['aero/alpha-rad']):.2f}°")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
