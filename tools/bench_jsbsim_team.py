#!/usr/bin/env python3
"""Real-time factor of ``cpf simulate --model jsbsim`` against bare JSBSim, side by side.

For 1, 3 and 10 aircraft (the default mission's formation widened to N parallel lines 40 m
apart, chain topology, self-triggered; calm air) it measures, in one run and interleaved
so that machine noise hits both alike:

- ``simulate``: :func:`cpf_guidance.session.inprocess.run_inprocess` exactly as ``cpf simulate
  --model jsbsim --no-plots`` runs it (autopilot road: stand-in, ArduPlane-like endpoint,
  MAVLink messages, companion core, agents; the run folder written without plots). Its
  real-time factor is the summary's (simulated time / wall time of the run, vehicle
  construction and trim included, writing the folder excluded);
- ``bare``: the same aircraft (same airframe, trim, inner loops, environment) stepped with
  ``FGFDMExec.run()`` at the same JSBSim rate, frame by frame, with nothing else: the floor;

and prints both real-time factors and their ratio (best of ``--repeats``). ``--profile N``
adds a cProfile of the N-aircraft simulation, its own time grouped by where it is spent;
``--stages N`` times each stage of the road (the road's own calls wrapped with timers, no
profiler, so the shares are not distorted).

This is a benchmark: it reads the wall clock (time.perf_counter), which no simulation code
does. Usage::

    python tools/bench_jsbsim_team.py [--seconds 60] [--repeats 3] [--sizes 1 3 10]
                                      [--profile 3] [--stages 3]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cpf_guidance.mission import (  # noqa: E402
    Mission, default_mission_path, load_mission, mission_with,
)
from cpf_guidance.vehicles.jsbsim_team import make_jsbsim_team  # noqa: E402
from cpf_guidance.session.inprocess import run_inprocess  # noqa: E402


def team_mission(n: int, seconds: float) -> Mission:
    """The default mission with ``n`` aircraft on parallel lines 40 m apart."""
    base = load_mission(default_mission_path())
    aircraft = []
    for k in range(n):
        lateral = 40.0 * (k - (n - 1) / 2.0)
        aircraft.append({
            "id": k + 1, "airframe": "cpfuav", "lateral_m": lateral,
            "altitude_m": 100.0 + 10.0 * k,
            "start": {"north_m": -50.0 * (k % 3), "east_m": lateral + 10.0 * ((k % 2) * 2 - 1),
                      "heading_deg": 10.0 * ((k % 3) - 1), "airspeed_mps": 20.0},
        })
    coord = base.coordination.model_dump(mode="python")
    coord["topology"] = "chain"
    session = {"duration_s": seconds, "lockstep": True}
    return mission_with(base, name=f"bench_{n}", aircraft=aircraft, coordination=coord,
                        session=session)


def run_simulate(mission: Mission) -> float:
    """Wall time of one in-process JSBSim run (the summary's, construction included)."""
    with tempfile.TemporaryDirectory(prefix="cpf-bench-") as tmp:
        summary, _ = run_inprocess(mission, "jsbsim", Path(tmp) / "run", plots=False)
    if summary["outcome"] != "completed":
        raise RuntimeError(f"{mission.name}: {summary['outcome']} {summary['reason']}")
    return float(summary["wall_s"])


def run_bare(mission: Mission) -> float:
    """Wall time of stepping the same aircraft with FGFDMExec.run() and nothing else."""
    team = make_jsbsim_team(mission)
    runs = [v.aircraft.fdm.run for v in team.values()]
    per_frame = round(mission.model.jsbsim.rate_hz / mission.guidance.rate_hz)
    frames = round(mission.session.duration_s * mission.guidance.rate_hz)
    t0 = time.perf_counter()
    for _ in range(frames):
        for run in runs:
            for _ in range(per_frame):
                run()
    return time.perf_counter() - t0


#: where the time of a profiled run goes, by source file (first match wins)
GROUPS = (
    ("JsbsimAircraft state/commands/envelope", ("vehicles/jsbsim.py", "core/geodesy.py")),
    ("vehicle (vehicles/jsbsim_team.py)", ("vehicles/jsbsim_team.py",)),
    ("telemetry quantize (wire/telemetry.py)", ("wire/telemetry.py",)),
    ("ArduPlane endpoint (standin/ endpoint, modes, commands, streams)",
     ("standin/endpoint.py", "standin/modes.py", "standin/commands.py", "standin/streams.py")),
    ("codec (wire/codec.py)", ("wire/codec.py",)),
    ("pymavlink generated (wire/cpfmav.py)", ("wire/cpfmav.py",)),
    ("companion core (companion/core.py)", ("companion/core.py",)),
    ("stand-in (standin/aircraft.py)", ("standin/aircraft.py",)),
    ("estimation noise (vehicles/estimation.py)", ("vehicles/estimation.py",)),
    ("agent, coordination, paths (core/)", ("/core/",)),
    ("stand-in world (standin/world.py)", ("standin/world.py",)),
    ("run log (session/runfolder.py)", ("session/runfolder.py",)),
    ("team runner (session/inprocess.py, session/bus.py)",
     ("session/inprocess.py", "session/bus.py")),
)


def _group(filename: str, func: str) -> str:
    if "FGFDMExec" in func and "'run'" in func:
        return "JSBSim FGFDMExec.run (C++)"
    for name, keys in GROUPS:
        if any(k in filename for k in keys):
            return name
    return "other (builtins, struct, numpy, ...)"


def profile(mission: Mission) -> None:
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory(prefix="cpf-bench-") as tmp:
        prof.runcall(run_inprocess, mission, "jsbsim", Path(tmp) / "run", plots=False)
    stats = pstats.Stats(prof)
    totals: dict[str, float] = defaultdict(float)
    for (filename, _line, func), (_cc, _nc, tt, _ct, _callers) in stats.stats.items():
        totals[_group(filename, func)] += tt
    total = sum(totals.values())
    n_frames = round(mission.session.duration_s * mission.guidance.rate_hz)
    per = 1e6 / (n_frames * len(mission.aircraft))
    print(f"\ncProfile of {mission.name} ({len(mission.aircraft)} aircraft, "
          f"{mission.session.duration_s:g} s): own time by place, under the profiler "
          f"(which inflates Python calls against C++)")
    print(f"{'':44s} {'s':>7s} {'share':>7s} {'µs/aircraft-frame':>18s}")
    for name, tt in sorted(totals.items(), key=lambda kv: -kv[1]):
        print(f"{name:44s} {tt:7.3f} {100 * tt / total:6.1f}% {tt * per:18.1f}")
    print(f"{'total':44s} {total:7.3f} {100.0:6.1f}% {total * per:18.1f}")


#: the calls of the autopilot road timed by :func:`stages`: (label, module, class, method)
STAGES = (
    ("world: pilot and link states", "cpf_guidance.standin.world", "StandInWorld", "begin_frame"),
    ("world: telemetry and replies out", "cpf_guidance.standin.world", "StandInWorld", "frame_out"),
    ("world: commands applied", "cpf_guidance.standin.world", "StandInWorld", "apply"),
    ("world: log rows, vehicles advanced", "cpf_guidance.standin.world", "StandInWorld",
     "end_frame"),
    ("  of which: JSBSim vehicle advance", "cpf_guidance.vehicles.jsbsim_team", "JsbsimVehicle",
     "advance"),
    ("companion core: telemetry in", "cpf_guidance.companion.core", "CompanionCore",
     "on_autopilot"),
    ("companion core: guidance step", "cpf_guidance.companion.core", "CompanionCore", "poll"),
    ("commands: LinkCodec.encode", "cpf_guidance.wire.codec", "LinkCodec", "encode"),
    ("commands: LinkCodec.decode_datagram", "cpf_guidance.wire.codec", "LinkCodec",
     "decode_datagram"),
    ("bus: deliver", "cpf_guidance.session.bus", "InMemoryBus", "deliver"),
    ("run log: TeamLog.add", "cpf_guidance.session.runfolder", "TeamLog", "add"),
)


def stages(mission: Mission) -> None:
    """Wall time per frame of each stage of the autopilot road, without a profiler: the
    road's own calls (:data:`STAGES`) wrapped with a timer for one run of
    :func:`run_inprocess`, so the loop timed is the one ``cpf simulate`` runs."""
    import importlib

    pc = time.perf_counter
    spent: dict[str, float] = defaultdict(float)
    saved = []

    def timed(label, fn):
        def wrapper(*a, **kw):
            t0 = pc()
            try:
                return fn(*a, **kw)
            finally:
                spent[label] += pc() - t0
        return wrapper

    for label, module, cls, name in STAGES:
        owner = getattr(importlib.import_module(module), cls)
        saved.append((owner, name, getattr(owner, name)))
        setattr(owner, name, timed(label, getattr(owner, name)))
    try:
        t0 = pc()
        summary, _ = run_inprocess(mission, "jsbsim", None, plots=False)
        total = pc() - t0
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    n_frames = round(mission.session.duration_s * mission.guidance.rate_hz)
    loop = summary["loop_wall_s"]
    print(f"\nstages of the autopilot road, {mission.name} ({len(mission.aircraft)} aircraft, "
          f"{mission.session.duration_s:g} s): µs per frame (all aircraft), timers on")
    for label, *_ in STAGES:
        print(f"  {label:44s} {1e6 * spent[label] / n_frames:9.1f}")
    print(f"  {'frame loop (loop_wall_s)':44s} {1e6 * loop / n_frames:9.1f}")
    print(f"  {'run (trim, loop, summary)':44s} {1e6 * total / n_frames:9.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 3, 10])
    ap.add_argument("--profile", type=int, default=None, metavar="N",
                    help="also profile the simulation of N aircraft (cProfile)")
    ap.add_argument("--stages", type=int, default=None, metavar="N",
                    help="also time each stage of the road for N aircraft (no profiler)")
    args = ap.parse_args()
    missions = {n: team_mission(n, args.seconds) for n in args.sizes}
    best_sim = {n: float("inf") for n in args.sizes}
    best_bare = {n: float("inf") for n in args.sizes}
    for _ in range(args.repeats):
        for n, m in missions.items():
            best_sim[n] = min(best_sim[n], run_simulate(m))
            best_bare[n] = min(best_bare[n], run_bare(m))
    m0 = next(iter(missions.values()))
    print(f"JSBSim {m0.model.jsbsim.rate_hz:g} Hz, guidance {m0.guidance.rate_hz:g} Hz, "
          f"{args.seconds:g} s simulated, best of {args.repeats}")
    print(f"{'aircraft':>8s} {'simulate RTF':>13s} {'bare RTF':>9s} {'ratio':>6s} "
          f"{'simulate µs/ac-frame':>21s} {'bare µs/ac-frame':>17s}")
    for n in args.sizes:
        frames = args.seconds * m0.guidance.rate_hz * n
        s, b = best_sim[n], best_bare[n]
        print(f"{n:8d} {args.seconds / s:13.1f} {args.seconds / b:9.1f} {s / b:6.2f} "
              f"{1e6 * s / frames:21.1f} {1e6 * b / frames:17.1f}")
    if args.profile:
        profile(missions.get(args.profile, team_mission(args.profile, args.seconds)))
    if args.stages:
        stages(missions.get(args.stages, team_mission(args.stages, args.seconds)))


if __name__ == "__main__":
    main()
