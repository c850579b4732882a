"""Per-step cost of JsbsimAircraft.step() against a bare FGFDMExec.run(), side by side.

For each airframe, trimmed at cruise and engaged, it times (µs per JSBSim step, best of
several repeats, all variants interleaved in every repeat so that machine noise hits them
alike):

- ``bare run()``: ``fdm.run()`` in a Python loop on the same FGFDMExec (the floor);
- ``step(1)``: one ``JsbsimAircraft.step()`` call per JSBSim step;
- ``step(12)``: one call per 12 steps (a 10 Hz guidance frame at 120 Hz);
- ``step(1)+state()``: the state read at every step;
- ``frame@10Hz``: ``set_commands`` + ``step(12)`` + ``state()`` + ``check_envelope()`` per
  10 Hz frame, i.e. what a simulation loop does, per JSBSim step.

and, for c172p, the JSBSim package's untouched c172p (no inner loops) under ``bare run()``,
to show what the inner-loop system itself costs.

This is a benchmark: it reads the wall clock (time.perf_counter), which no simulation code
does. Usage::

    python tools/bench_jsbsim_aircraft.py [--seconds 20] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jsbsim  # noqa: E402

from cpf_guidance.mission.airframes import load_airframe  # noqa: E402
from cpf_guidance.core.geodesy import GeodeticOrigin, StartState  # noqa: E402
from cpf_guidance.vehicles.jsbsim import JsbsimAircraft  # noqa: E402

ORIGIN = GeodeticOrigin(47.0, 8.0, 400.0)
START_ALT_M = {"cpfuav": 100.0, "c172p": 300.0}


def make(name: str) -> JsbsimAircraft:
    spec = load_airframe(name)
    return JsbsimAircraft(spec, StartState(0.0, 0.0, START_ALT_M.get(name, 100.0), 0.3,
                                           spec.airspeed_cruise_mps), ORIGIN)


def variants(name: str) -> dict[str, Callable[[int], None]]:
    """The timed loops for one airframe, each on its own trimmed aircraft."""
    out: dict[str, Callable[[int], None]] = {}

    bare_ac = make(name)
    run = bare_ac.fdm.run

    def bare(n: int) -> None:
        for _ in range(n):
            run()

    out["bare run()"] = bare
    ac1 = make(name)

    def step1(n: int) -> None:
        for _ in range(n):
            ac1.step(1)

    out["step(1)"] = step1
    ac12 = make(name)

    def step12(n: int) -> None:
        for _ in range(n // 12):
            ac12.step(12)

    out["step(12)"] = step12
    acs = make(name)

    def step_state(n: int) -> None:
        for _ in range(n):
            acs.step(1)
            acs.state()

    out["step(1)+state()"] = step_state
    acf = make(name)
    s0 = acf.state()

    def frames(n: int) -> None:
        for _ in range(n // 12):
            acf.set_commands(0.1, s0.alt_m, s0.airspeed_mps)
            acf.step(12)
            acf.state()
            acf.check_envelope()

    out["frame@10Hz"] = frames

    if name == "c172p":  # the package's own c172p, without the inner loops
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        fdm.set_dt(1 / 120)
        fdm.load_model("c172p")
        fdm["ic/h-sl-ft"] = 2300
        fdm["ic/vt-fps"] = 164
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1
        fdm["simulation/do_simple_trim"] = 1
        run0 = fdm.run

        def bare0(n: int) -> None:
            for _ in range(n):
                run0()

        out["bare run(), no loops"] = bare0
    return out


def bench(names: list[str], steps: int, repeats: int) -> dict[str, dict[str, float]]:
    """Best-of-``repeats`` µs per JSBSim step, the variants interleaved in every repeat."""
    loops = {name: variants(name) for name in names}
    best = {name: {k: float("inf") for k in v} for name, v in loops.items()}
    for _ in range(repeats):
        for name, v in loops.items():
            for key, fn in v.items():
                t0 = time.perf_counter()
                fn(steps)
                dt = (time.perf_counter() - t0) / steps * 1e6
                best[name][key] = min(best[name][key], dt)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("airframes", nargs="*", default=["cpfuav", "c172p"])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated s per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    steps = int(args.seconds * 120)
    results = bench(args.airframes, steps, args.repeats)
    rows = sorted({k for r in results.values() for k in r}, key=lambda k: (
        ["bare run(), no loops", "bare run()", "step(1)", "step(12)", "step(1)+state()",
         "frame@10Hz"].index(k)))
    print(f"µs per JSBSim step at 120 Hz, best of {args.repeats} x {args.seconds:.0f} s "
          f"(python {sys.version.split()[0]}, jsbsim {jsbsim.__version__})")
    print(f"{'':24}" + "".join(f"{n:>12}" for n in results) +
          "".join(f"{n + ' /bare':>14}" for n in results))
    for row in rows:
        cells = "".join(f"{results[n].get(row, float('nan')):12.2f}" for n in results)
        ratios = "".join(f"{results[n].get(row, float('nan')) / results[n]['bare run()']:14.2f}"
                         for n in results)
        print(f"{row:24}{cells}{ratios}")
    for n, r in results.items():
        print(f"{n}: real-time factor of step(12) alone: {1e6 / 120 / r['step(12)']:.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
