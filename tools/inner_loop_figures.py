"""Print the inner-loop figures of the JSBSim airframes (the numbers in the README).

For each airframe, at its cruise speed and 120 Hz: bank step 0 -> +30° and -30° held 30 s
(t63, overshoot, altitude deviation), airspeed steps +4 and -4 m/s (settling into
±0.5 m/s), and 600 s of light Tustin turbulence (bank and airspeed standard deviation,
largest altitude deviation). The start altitude is 100 m (cpfuav) or 300 m (c172p) above
an origin at 400 m.

Usage::

    python tools/inner_loop_figures.py [cpfuav c172p] [--turbulence-s 600]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cpf_guidance.mission.airframes import load_airframe  # noqa: E402
from cpf_guidance.core.geodesy import GeodeticOrigin, StartState  # noqa: E402
from cpf_guidance.vehicles.jsbsim import JsbsimAircraft  # noqa: E402
from cpf_guidance.vehicles.loop_checks import (  # noqa: E402
    airspeed_step,
    bank_step,
    turbulence_run,
)

START_ALT_M = {"cpfuav": 100.0, "c172p": 300.0}
ORIGIN = GeodeticOrigin(47.0, 8.0, 400.0)


def figures(name: str, turbulence_s: float, seed: int) -> None:
    spec = load_airframe(name)
    v = spec.airspeed_cruise_mps
    alt = START_ALT_M.get(name, 100.0)

    def make(seed_: int = 0) -> JsbsimAircraft:
        return JsbsimAircraft(spec, StartState(0.0, 0.0, alt, 0.3, v), ORIGIN, seed=seed_)

    print(f"## {name}: cruise {v:.1f} m/s, {alt:.0f} m above origin, 120 Hz")
    for sign in (1.0, -1.0):
        r = bank_step(make(), sign * math.radians(30.0), hold_s=30.0)
        print(f"bank 0 -> {sign * 30:+.0f} deg: t63 {r.t63_s:.2f} s, overshoot "
              f"{100 * r.overshoot:.1f} %, altitude dev (30 s) {r.alt_dev_max_m:.2f} m, "
              f"airspeed dev {r.airspeed_dev_max_mps:.2f} m/s, |beta| max "
              f"{math.degrees(r.beta_max_rad):.1f} deg")
    for dv in (4.0, -4.0):
        r = airspeed_step(make(), dv, window_s=30.0, band_mps=0.5)
        print(f"airspeed {dv:+.0f} m/s: settles within 0.5 m/s in {r.settle_s:.2f} s, "
              f"overshoot {r.overshoot_mps:.2f} m/s, altitude dev {r.alt_dev_max_m:.2f} m")
    ac = make(seed)
    ac.set_turbulence("tustin", "light")
    r = turbulence_run(ac, turbulence_s)
    status = "in envelope" if r.violation is None else f"LOST: {r.violation}"
    print(f"light Tustin turbulence {r.duration_s:.0f} s (seed {seed}): {status}, finite "
          f"{r.finite}, bank sd {math.degrees(r.roll_sd_rad):.2f} deg, altitude dev max "
          f"{r.alt_dev_max_m:.2f} m, airspeed sd {r.airspeed_sd_mps:.2f} m/s")
    print()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("airframes", nargs="*", default=["cpfuav", "c172p"])
    ap.add_argument("--turbulence-s", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args(argv)
    for name in args.airframes:
        figures(name, args.turbulence_s, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
