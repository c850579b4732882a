"""The in-process team simulation (``cpf simulate``): every agent and vehicle in one process.

Per guidance frame k (t = k · frame, integer microseconds, as the lockstep SITL does):
deliver the coordination messages due (sent at frame k − 1 or earlier), then for each aircraft
in id order: estimate → ``Agent.step`` → command to the vehicle, messages onto the bus; then
advance every vehicle by one frame. No sockets; the agents are the ones a companion runs.
"""

from __future__ import annotations

import enum
import time
from pathlib import Path
from typing import Callable

from cpf_guidance.companion.clock import ClockMode
from cpf_guidance.companion.core import ONBOARD_COMPONENT_ID, CompanionConfig, CompanionCore
from cpf_guidance.session.bus import InMemoryBus
from cpf_guidance.core.agent import Agent
from cpf_guidance.core.types import seconds
from cpf_guidance.mission.faults import FaultTimeline, network_faults
from cpf_guidance.mission import Mission, MissionError, Problem, build_agent_params
from cpf_guidance.vehicles.base import TrimError
from cpf_guidance.vehicles.teams import VEHICLE_FACTORIES
from cpf_guidance.results import RunOutcome, agent_totals
from cpf_guidance.session.runfolder import TeamLog, summarize, write_run_folder
from cpf_guidance.standin.aircraft import build_standin
from cpf_guidance.standin.world import Delivery, StandInWorld, advance_all, failure_of
from cpf_guidance.wire.codec import LinkCodec

__all__ = ["run_inprocess"]


class Road(enum.Enum):
    """How commands and telemetry travel inside the process."""

    DIRECT = "direct"  # agent ↔ vehicle, no autopilot (the paper's setting)
    AUTOPILOT = "autopilot"  # agent ↔ companion core ↔ MAVLink messages ↔ stand-in ↔ vehicle


def run_inprocess(mission: Mission, model: str | None = None, out: Path | None = None, *,
                  plots: bool = True, progress: bool = False, road: Road | str | None = None,
                  stop: Callable[[], bool] | None = None) -> tuple[dict, TeamLog]:
    """Fly the whole team in this process; write the run folder if ``out`` is given.

    ``road`` defaults to DIRECT for the unicycle model and AUTOPILOT for JSBSim: then every
    aircraft flies behind the same ArduPlane-like stand-in and companion logic as in the SITL
    (telemetry quantized as MAVLink carries it, commands encoded and decoded), only without
    sockets, so the two give the same events. ``stop`` is asked after every frame; once it
    returns True (Ctrl-C, SIGTERM) the run ends there with outcome INTERRUPTED, its folder
    written as for any other ending. Returns (summary, log); the summary's ``outcome`` says
    why the run ended (NO_CLOCK: on the unix clock an aircraft never had a UNIX time).
    """
    model = model or mission.model.default
    road = Road(road) if road is not None else (Road.DIRECT if model == "unicycle"
                                                else Road.AUTOPILOT)
    wall0 = time.perf_counter()
    log = TeamLog(mission)
    try:
        vehicles = VEHICLE_FACTORIES[model](mission)
    except TrimError as exc:  # a failed trim names the aircraft; the run folder says so
        summary = summarize(log, model=model, transport="inproc",
                            wall_s=time.perf_counter() - wall0,
                            outcome=RunOutcome.TRIM_FAILED, reason=str(exc))
        if out is not None:
            write_run_folder(Path(out), log, summary, plots=False)
        return summary, log
    agents = {aid: Agent(build_agent_params(mission, aid)) for aid in sorted(vehicles)}
    bus = bus_for(mission)
    timeline = FaultTimeline(mission)
    if road is Road.DIRECT and timeline.needs_autopilot:
        raise MissionError([Problem("faults", "link cuts and mode changes need an autopilot: "
                                    "fly this mission on the autopilot road")])
    frame_us = mission.frame_us
    n_frames = int(round(mission.session.duration_s * 1_000_000 / frame_us))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_frames, unit="frame", desc=f"{mission.name} [{model}]",
                   mininterval=0.5, leave=False)
    runner = _direct_frames if road is Road.DIRECT else _autopilot_frames
    outcome, reason = RunOutcome.COMPLETED, ""
    shifts: dict[int, int] = {}  # guidance minus session time of each agent (autopilot road)
    frames = runner(mission, vehicles, agents, bus, log, n_frames, timeline, shifts)
    loop0 = time.perf_counter()
    try:
        for k, failed in frames:
            if bar is not None and k % 50 == 0:
                bar.update(50 if k else 1)
            if failed is not None:
                outcome, reason = failed.outcome, failed.reason
                break
            if stop is not None and stop():
                outcome = RunOutcome.INTERRUPTED
                reason = (f"interrupted (Ctrl-C or SIGTERM) at t = "
                          f"{seconds((k + 1) * frame_us):.2f} s")
                break
    except KeyboardInterrupt:  # the run folder keeps what was flown
        frames.close()
        flown = min(log.frames(aid) for aid in agents)
        outcome = RunOutcome.INTERRUPTED
        reason = f"interrupted (Ctrl-C) at t = {seconds(flown * frame_us):.2f} s"
    except BaseException:  # a bug: the time series flown so far is still written
        frames.close()
        if out is not None:
            Path(out).mkdir(parents=True, exist_ok=True)
            log.write_timeseries(Path(out) / "timeseries.csv")
        raise
    loop_wall_s = time.perf_counter() - loop0
    if bar is not None:
        bar.close()
    for aid, agent in agents.items():
        collect_totals(log, aid, agent, shifts.get(aid, 0))
    if outcome is RunOutcome.COMPLETED:
        outcome, reason = clock_outcome(log)
    summary = summarize(log, model=model, transport="inproc",
                        wall_s=time.perf_counter() - wall0, outcome=outcome, reason=reason,
                        extra={"road": road.value, "loop_wall_s": loop_wall_s,
                               "network": {"sent": bus.sent, "lost": bus.lost,
                                           "duplicated": bus.duplicated}})
    if out is not None:
        write_run_folder(Path(out), log, summary, plots=plots)
    return summary, log


def bus_for(mission: Mission) -> InMemoryBus:
    """The in-memory coordination network with the mission's faults, all and per link (one
    seeded stream per directed link, as the SITL's receivers draw them)."""
    return InMemoryBus(mission.frame_us, network=network_faults(mission))


def collect_totals(log: TeamLog, aid: int, agent: Agent, shift_us: int = 0) -> None:
    """Copy an agent's counters and events into the run log (both transports use it); the
    agent's times (its guidance clock) are moved back by ``shift_us`` into session time."""
    tot, log.events[aid] = agent_totals(agent, shift_us)
    tot.extra = log.totals[aid].extra
    log.totals[aid] = tot


_advance_all = advance_all  # (a module name: tests interrupt the direct road here)


def _direct_frames(mission, vehicles, agents, bus, log, n_frames, timeline, shifts):
    frame_us = mission.frame_us
    for k in range(n_frames):
        t_us = k * frame_us
        t_s = seconds(t_us)
        inbox = bus.deliver(t_us)
        for aid, agent in agents.items():
            veh = vehicles[aid]
            if timeline.killed(aid, t_us):  # the vehicle holds its last command
                log.add(aid, t_s, veh.truth(), None)
                continue
            cmd, outgoing = agent.step(t_s, veh.estimate(), inbox.get(aid, []))
            _send(bus, timeline, t_us, aid, outgoing)
            veh.apply(cmd)
            log.add(aid, t_s, veh.truth(), agent.status, cmd.altitude_m)
        failed = _advance_all(vehicles, frame_us)
        yield k, None if failed is None else failure_of(failed, vehicles[failed],
                                                        t_us + frame_us)


def _send(bus, timeline, t_us, aid, outgoing) -> None:
    if timeline.silenced(aid, t_us):
        bus.drop(outgoing)
    else:
        bus.send(t_us, aid, outgoing)


def _autopilot_frames(mission, vehicles, agents, bus, log, n_frames, timeline, shifts):
    """The stand-in world and the companion cores joined in memory: per frame, what the
    world sends each companion goes to its core (telemetry, or a tick while the link is
    cut; nothing once killed), the core's commands go back through bytes (the wire's float32
    rounding; telemetry is built from already-quantized fields and passes as objects, which
    is exact), then the world applies them, logs and advances."""
    o = mission.origin
    clock = ClockMode(mission.session.clock)
    world = StandInWorld(mission, {aid: build_standin(mission, aid, vehicles[aid])
                                   for aid in agents})
    cores = {aid: CompanionCore(agents[aid], CompanionConfig(
        aid, mission.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m, clock=clock))
        for aid in agents}
    up = {aid: LinkCodec(aid, ONBOARD_COMPONENT_ID) for aid in agents}
    down = {aid: LinkCodec(aid, 1) for aid in agents}

    def wire(aid, msgs):
        return [m for b in (up[aid].encode(x) for x in msgs)
                for m in down[aid].decode_datagram(b).messages]

    world.start({aid: wire(aid, core.startup_messages()) for aid, core in cores.items()})
    try:
        for k in range(n_frames):
            t_us = k * world.frame_us
            t_s = seconds(t_us)
            inbox = bus.deliver(t_us)
            world.begin_frame(t_us)
            status = {}
            for aid, fo in world.frame_out(t_us).items():
                core = cores[aid]
                if fo.kind is Delivery.NOTHING:
                    continue
                for m in fo.to_companion:
                    core.on_autopilot(m)
                if fo.kind is Delivery.TICK:
                    step = core.no_telemetry(fo.autopilot_us, inbox.get(aid, []))
                    _send(bus, timeline, t_us, aid, list(step.to_neighbours))
                    continue
                step = core.poll(inbox.get(aid, []))
                if step is None:
                    raise RuntimeError(f"aircraft {aid}: no telemetry for the frame at {t_s} s")
                status[aid] = step.status
                _send(bus, timeline, t_us, aid, list(step.to_neighbours))
                world.frame_in(aid, wire(aid, step.to_autopilot))
            world.apply(t_us)
            rows, failed = world.end_frame(t_us)
            for aid, row in rows.items():
                log.add(aid, t_s, row.truth, status.get(aid), row.altitude_cmd_m)
            yield k, failed
    finally:
        for aid, core in cores.items():
            boot_us = world.standin(aid).boot_us
            log.totals[aid].extra.update(core.report(boot_us))
            shifts[aid] = core.session_shift_us(boot_us)


def clock_outcome(log: TeamLog) -> tuple[RunOutcome, str]:
    """NO_CLOCK, naming the aircraft, when a companion on the unix clock never learnt a UNIX
    time (no GPS time from its autopilot for the whole run: it never flew); else
    COMPLETED. Read from the companions' ``clock`` reports in ``log.totals``."""
    never = [aid for aid, tot in log.totals.items()
             if isinstance(tot.extra.get("clock"), dict) and tot.extra["clock"]["mode"] == "unix"
             and tot.extra["clock"].get("offset_s") is None]
    if not never:
        return RunOutcome.COMPLETED, ""
    return RunOutcome.NO_CLOCK, (
        f"aircraft {', '.join(map(str, never))}: clock unix, but no UNIX time from the "
        f"autopilot for the whole run (SYSTEM_TIME without GPS time): never flew")
