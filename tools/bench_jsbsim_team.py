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
``--stages N`` times each stage of the road (a copy of the road's loop with timers, no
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
    ("JsbsimAircraft state/commands/envelope", ("vehicles/jsbsim.py", "geodesy.py")),
    ("vehicle (vehicles/jsbsim_team.py)", ("vehicles/jsbsim_team.py",)),
    ("telemetry quantize (wire/telemetry.py)", ("wire/telemetry.py",)),
    ("ArduPlane endpoint (standin/ endpoint, modes, commands, streams)",
     ("standin/endpoint.py", "standin/modes.py", "standin/commands.py", "standin/streams.py")),
    ("codec (wire/codec.py)", ("wire/codec.py",)),
    ("pymavlink generated (wire/cpfmav.py)", ("wire/cpfmav.py",)),
    ("companion core (companion/core.py)", ("companion/core.py",)),
    ("stand-in (standin/aircraft.py)", ("standin/aircraft.py",)),
    ("estimation noise (estimation.py)", ("estimation.py",)),
    ("agent, coordination, paths (core/)", ("/core/",)),
    ("run log (runfolder.py)", ("runfolder.py",)),
    ("team runner (simulate.py, bus.py)", ("simulate.py", "bus.py")),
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


def stages(mission: Mission) -> None:
    """Wall time per call of each stage of the autopilot road, without a profiler.

    The loop is a copy of ``simulate._autopilot_frames`` with a timer around each call;
    keep it in step with that function.
    """
    from cpf_guidance.mission.faults import LinkFaults
    from cpf_guidance.session.bus import InMemoryBus
    from cpf_guidance.core.agent import Agent
    from cpf_guidance.core.types import seconds
    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.companion.core import (
        ONBOARD_COMPONENT_ID, CompanionConfig, CompanionCore,
    )
    from cpf_guidance.mission import build_agent_params
    from cpf_guidance.session.runfolder import TeamLog
    from cpf_guidance.seeding import rng
    from cpf_guidance.standin.aircraft import build_standin

    pc = time.perf_counter
    vehicles = make_jsbsim_team(mission)
    agents = {aid: Agent(build_agent_params(mission, aid)) for aid in sorted(vehicles)}
    o = mission.origin
    st = {aid: build_standin(mission, aid, vehicles[aid]) for aid in agents}
    cores = {aid: CompanionCore(agents[aid], CompanionConfig(
        aid, mission.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m)) for aid in agents}
    up = {aid: LinkCodec(aid, ONBOARD_COMPONENT_ID) for aid in agents}
    down = {aid: LinkCodec(aid, 1) for aid in agents}
    log = TeamLog(mission)
    net = mission.network
    frame_us = mission.frame_us
    bus = InMemoryBus(frame_us, LinkFaults(net.loss, net.delay_s, net.jitter_s,
                                           net.duplicate, net.reorder),
                      rng=rng(mission.seed, 0, "network"))
    t: dict[str, float] = defaultdict(float)

    def to_standin(aid, t_us, msgs):
        a = pc()
        data = [up[aid].encode(x) for x in msgs]
        b = pc()
        dec = [m for x in data for m in down[aid].decode_datagram(x).messages]
        c = pc()
        replies = st[aid].command(t_us, dec)
        d = pc()
        for r in replies:
            cores[aid].on_autopilot(r)
        t["commands: LinkCodec.encode"] += b - a
        t["commands: LinkCodec.decode_datagram"] += c - b
        t["StandIn.command (endpoint: commands, demand)"] += d - c

    for aid in agents:
        to_standin(aid, 0, cores[aid].startup_messages())
    n_frames = round(mission.session.duration_s * 1_000_000 / frame_us)
    for k in range(n_frames):
        t_us = k * frame_us
        t_s = seconds(t_us)
        a = pc()
        inbox = bus.deliver(t_us)
        t["bus"] += pc() - a
        for aid in agents:
            core = cores[aid]
            a = pc()
            st[aid].sensed(t_us)
            b = pc()
            msgs = st[aid].telemetry(t_us)
            c = pc()
            for m in msgs:
                core.on_autopilot(m)
            d = pc()
            step = core.poll(inbox.get(aid, []))
            e = pc()
            bus.send(t_us, aid, list(step.to_neighbours))
            f = pc()
            t["StandIn.sensed (truth_input + estimation noise)"] += b - a
            t["StandIn.telemetry (endpoint: quantize, messages)"] += c - b
            t["CompanionCore.on_autopilot"] += d - c
            t["CompanionCore.poll (estimate, Agent.step, commands)"] += e - d
            t["bus"] += f - e
            to_standin(aid, t_us, step.to_autopilot)
            cmd = st[aid].last_command
            a = pc()
            truth = vehicles[aid].truth()
            b = pc()
            log.add(aid, t_s, truth, step.status, cmd.altitude_m)
            c = pc()
            t["JsbsimVehicle.truth"] += b - a
            t["TeamLog.add (row, cross-track)"] += c - b
        for veh in vehicles.values():
            a = pc()
            veh.advance(frame_us)
            veh.outcome()
            t["JsbsimVehicle.advance (JSBSim steps, envelope, state)"] += pc() - a
    per = 1e6 / (n_frames * len(agents))
    total = sum(t.values())
    print(f"\nstages of the autopilot road, {mission.name} ({len(agents)} aircraft, "
          f"{mission.session.duration_s:g} s), wall time without a profiler")
    print(f"{'':56s} {'µs/aircraft-frame':>18s} {'share':>7s}")
    for name, v in sorted(t.items(), key=lambda kv: -kv[1]):
        print(f"{name:56s} {v * per:18.1f} {100 * v / total:6.1f}%")
    print(f"{'total':56s} {total * per:18.1f}")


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
