#!/usr/bin/env python3
"""The SITL and the in-process roads as multiples of the physics floor, side by side.

By default it prints, in one run, the targets table: the floor (bare JSBSim: FGFDMExec.run()
of the same trimmed cpfuav with its inner-loop system file, for the same aircraft, JSBSim
rate and simulated time, nothing else in the loop; ``run_bare`` of bench_jsbsim_team.py) and
each road's cost as a multiple of it, beside its target (the floor is measured just before
and just after each road, the best of four bare runs, so that a machine whose speed drifts
is compared with itself):

- the lockstep SITL's frame loop (the vehicle's ``loop_wall_s``) of the base mission with 3
  aircraft at its guidance rate, the same at 50 Hz guidance, and with 10 aircraft (ring);
- the in-process JSBSim road (``cpf simulate``: the summary's ``loop_wall_s``);
- one Agent.step of the unicycle road (paper_fig3; its inputs recorded, then replayed and
  timed as a whole) against one JSBSim step of cpfuav;
- the SITL session's overhead (its wall time minus the loop: start-up, trim, run folder,
  plots) against one ``cpf --help`` (a fresh interpreter);
- the peak memory (wait4's max RSS) of ``cpf simulate paper_fig3 --model unicycle`` for
  2000 s against 100 s, without and with plots;

plus where a lockstep frame's time goes (the vehicle's phases, each process's CPU per frame)
and the lockstep's transport alone (a datagram to each of 3 forked processes and back, nothing
else: how fast this machine's processes wake up now, which moves the SITL figures and not the
floor; tables compare where it agrees). Each repetition measures
every figure once, interleaved, so machine noise hits them alike; the table is the median.
Children (SITL processes, ``cpf`` subprocesses) run this checkout's ``cpf_guidance``.

``--rtf`` prints instead the real-time factors of the SITL and the in-process autopilot road
for each team size N of ``--sizes`` (default 3 and 10), the same mission flown twice:

- ``cpf sitl`` (lockstep, one ``cpf vehicle`` process + N ``cpf companion`` processes over
  UDP on loopback): ``loop`` is the vehicle's frame loop (from the first frame to the last),
  ``total`` the whole session (process start-up, imports, JSBSim trim and the run folder
  included);
- ``run_inprocess(road="autopilot")`` (what ``cpf simulate`` runs for JSBSim: the same
  stand-ins and companion cores without sockets): ``loop`` is the run minus a two-frame run
  of the same mission (vehicle creation and imports cancel out), ``total`` the whole call.

Columns are real-time factors (simulated s per wall s) and the cost ratio SITL / in-process
(loop against loop). The N-aircraft mission is the base mission with aircraft added on
parallel offsets (ids 1..N, a ring topology beyond 3). Default base: the shipped default
mission (JSBSim), else ``mission_configs/paper_fig3.yaml`` at 20 Hz with unicycles::

    python tools/bench_sitl.py [--mission M.yaml] [--duration 60] [--repeat 3] [--only FIG ...]
                               [--set KEY=VALUE ...]
    python tools/bench_sitl.py --rtf [--model unicycle|jsbsim] [--sizes 3 10] ...
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tools"))

from cpf_guidance.mission import (
    apply_overrides,
    default_mission_path,
    mission_with,
    parse_mission,
    read_mission_data,
)
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.sitl import SessionOptions, run_session


def team_of(data: dict, n: int) -> dict:
    """The mission data with ``n`` aircraft: the first ones as they are, more added on the
    next parallel offsets (same spacing, along the same start line)."""
    d = copy.deepcopy(data)
    base = d["aircraft"]
    if n <= len(base):
        d["aircraft"] = base[:n]
    else:
        a0, a1 = base[0], base[min(1, len(base) - 1)]
        step = (a1.get("lateral_m", 0.0) - a0.get("lateral_m", 0.0)) or 20.0
        last = base[-1]
        for k in range(len(base), n):
            a = copy.deepcopy(last)
            a["id"] = max(x["id"] for x in d["aircraft"]) + 1
            a["lateral_m"] = last.get("lateral_m", 0.0) + step * (k - len(base) + 1)
            start = dict(a.get("start", {}))
            if "east_m" in start and "lateral_m" in last:
                start["east_m"] = start["east_m"] + (a["lateral_m"] - last["lateral_m"])
            a["start"] = start
            a.pop("link", None)
            if "gamma0_m" in a and a["gamma0_m"] is not None:
                a["gamma0_m"] = float(2 * k)
            d["aircraft"].append(a)
    topo = d.get("coordination", {}).get("topology")
    if isinstance(topo, dict) or n > 3:
        d.setdefault("coordination", {})["topology"] = "ring" if n > 3 else "complete"
    d["name"] = f"{d.get('name', 'mission')}_n{n}"
    return d


def bench(mission, model: str, repeat: int) -> dict:
    sitl_loop, sitl_total, inp_loop, inp_total, phases = [], [], [], [], []
    two_frames = mission_with(mission, session={**mission.session.model_dump(),
                                         "duration_s": 2.0 / mission.guidance.rate_hz})
    dur = mission.session.duration_s
    run_inprocess(two_frames, model, None, plots=False, road="autopilot")  # imports, caches
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench_sitl_") as tmp:
            t0 = time.perf_counter()
            s = run_session(SessionOptions(mission, Path(tmp) / "run", model=model,
                                           plots=False))
            sitl_total.append(dur / (time.perf_counter() - t0))
            if s["outcome"] != "completed":
                raise RuntimeError(f"sitl: {s['outcome']}: {s['reason']}")
            sitl_loop.append(s["session"]["loop_real_time_factor"])
            frames = max(s["session"]["frames"], 1)
            phases.append({k: v / frames * 1e6 for k, v in s["session"]["phases_s"].items()})
        t0 = time.perf_counter()
        run_inprocess(two_frames, model, None, plots=False, road="autopilot")
        t1 = time.perf_counter()
        run_inprocess(mission, model, None, plots=False, road="autopilot")
        t2 = time.perf_counter()
        inp_total.append(dur / (t2 - t1))
        inp_loop.append(dur / max((t2 - t1) - (t1 - t0), 1e-9))
    med = statistics.median
    return {"sitl_loop": med(sitl_loop), "sitl_total": med(sitl_total),
            "inproc_loop": med(inp_loop), "inproc_total": med(inp_total),
            "phases_us": {k: med(p[k] for p in phases) for k in phases[0]}}


# --------------------------------------------------------------------------- the targets
#: the figures of the targets table: (name, target as a text, bound, what the ratio is of)
TARGETS = (
    ("sitl_3_20hz", "SITL lockstep loop, 3 aircraft, 20 Hz", "<= 3x floor", 3.0),
    ("sitl_3_50hz", "the same at 50 Hz guidance (JSBSim 150 Hz)", "<= 3.5x floor", 3.5),
    ("sitl_10_ring", "SITL lockstep loop, 10 aircraft (ring)", "<= 4x floor", 4.0),
    ("inproc_3", "in-process JSBSim road (cpf simulate) loop, 3", "<= 2x floor", 2.0),
    ("unicycle_step", "unicycle Agent.step / one JSBSim step", "<= 1x", 1.0),
    ("session_overhead", "SITL session overhead / one `cpf --help`", "<= 6x", 6.0),
    ("memory", "peak memory 2000 s / 100 s run (no plots)", "<= 2x, < 400 MB", 2.0),
    ("memory_plots", "the same with plots", "<= 2x, < 400 MB", 2.0),
)


#: this machine's CPU cores (the bound of the loop's CPU time per frame)
CORES = os.cpu_count() or 1
#: the lockstep's shape alone (:func:`_lockstep_shape_s`) beside each SITL figure:
#: {key: (the figure whose mission it flies, pipelined)}
SHAPES = {f"{kind}_{n}": (fig, kind == "pipelined")
          for kind in ("shape", "pipelined")
          for n, fig in (("3", "sitl_3_20hz"), ("3_50", "sitl_3_50hz"), ("10", "sitl_10_ring"))}


def _child_env() -> dict[str, str]:
    """The environment of child processes: this checkout's cpf_guidance first."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _peak_rss_mb(cmd: list[str]) -> float:
    """Run ``cmd`` to its end; its peak resident memory (MB). Measured by ``/usr/bin/time``
    (GNU time's %M: the rusage of a child forked from a small process; a child forked from
    this one would count this process's memory at the fork)."""
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        p = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", rss.name, *cmd], cwd=ROOT,
                           env=_child_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
        if p.returncode not in (0, 1):
            raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}")
        return int(rss.read().split()[-1]) / 1024.0


def _cpf_help_s() -> float:
    """Wall time of one ``cpf --help`` (a fresh interpreter importing the CLI)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cpf_guidance", "--help"], cwd=ROOT, env=_child_env(),
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _echo_peers(n: int) -> tuple[list[socket.socket], list[int]]:
    """``n`` forked processes, each on its own pair of connected UDP sockets over loopback,
    each answering every datagram at once (its first 100 bytes back) until an empty one:
    the hub's sockets and the processes' pids (:func:`_stop_peers` ends them)."""
    hub, kids = [], []
    for _ in range(n):
        a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        a.bind(("127.0.0.1", 0))
        b.bind(("127.0.0.1", 0))
        a.connect(b.getsockname())
        b.connect(a.getsockname())
        pid = os.fork()
        if pid == 0:  # the peer: answer every datagram until an empty one
            a.close()
            while data := b.recv(2048):
                b.send(data[:100])
            os._exit(0)
        b.close()
        hub.append(a)
        kids.append(pid)
    return hub, kids


def _stop_peers(hub: list[socket.socket], kids: list[int]) -> None:
    for a in hub:
        a.send(b"")
        a.close()
    for pid in kids:
        os.waitpid(pid, 0)


def _lockstep_frames(hub: list[socket.socket], frames: int, at_answer=None, after_send=None,
                     size: int = 300) -> float:
    """Wall time of ``frames`` lockstep frames over ``hub`` (:func:`_echo_peers`): a datagram
    of ``size`` bytes to each peer, ``after_send()`` once they are out, then each answer
    awaited and ``at_answer(i)`` called with its peer's index as it comes."""
    poll = select.poll()
    for a in hub:
        poll.register(a.fileno(), select.POLLIN)
    index = {a.fileno(): (i, a) for i, a in enumerate(hub)}
    payload = bytes(size)
    t0 = time.perf_counter()
    for _ in range(frames):
        for a in hub:
            a.send(payload)
        if after_send is not None:
            after_send()
        left = len(hub)
        while left:
            for fd, _ in poll.poll(1000):
                i, a = index[fd]
                a.recv(2048)
                left -= 1
                if at_answer is not None:
                    at_answer(i)
    return time.perf_counter() - t0


def _transport_us(peers: int = 3, frames: int = 2000) -> float:
    """µs per frame of the lockstep's transport alone: this process sends a datagram to each
    of ``peers`` forked processes over UDP on loopback and waits for every answer, frame after
    frame, with nothing else done. It shows the machine's state (how fast its processes wake
    up), which moves the SITL figures and not the floor: compare tables only where it agrees."""
    hub, kids = _echo_peers(peers)
    try:
        return _lockstep_frames(hub, frames) / frames * 1e6
    finally:
        _stop_peers(hub, kids)


def _lockstep_shape_s(mission, pipelined: bool = False) -> float:
    """Wall time of the lockstep's shape with nothing else in it, for ``mission``'s aircraft,
    rates and time: per frame a datagram to each aircraft's own forked process, which answers
    at once (:func:`_echo_peers`), and each aircraft's bare JSBSim (``FGFDMExec.run()`` for
    its steps of the frame, as :func:`run_bare` steps it) flown at its process's answer, as
    ``cpf vehicle`` flies an aircraft at its companion's answer. No code in a SITL of one
    process per aircraft can bring its loop below this. ``pipelined``: every aircraft flown
    right after the datagrams went out, the answers awaited after (the physics overlapping
    the round trip; a frame of command delay, which this project's lockstep does not have)."""
    from bench_jsbsim_team import make_jsbsim_team

    hub, kids = _echo_peers(len(mission.aircraft))  # forked before JSBSim is loaded
    try:
        runs = [v.aircraft.fdm.run for v in make_jsbsim_team(mission).values()]
        per_frame = round(mission.model.jsbsim.rate_hz / mission.guidance.rate_hz)
        frames = round(mission.session.duration_s * mission.guidance.rate_hz)

        def fly(i: int) -> None:
            run = runs[i]
            for _ in range(per_frame):
                run()

        def fly_all() -> None:
            for i in range(len(runs)):
                fly(i)

        if pipelined:
            return _lockstep_frames(hub, frames, after_send=fly_all)
        return _lockstep_frames(hub, frames, at_answer=fly)
    finally:
        _stop_peers(hub, kids)


def _inproc_loop_s(mission, model: str, road: str) -> float:
    """Wall time of the frame loop of ``cpf simulate`` (the summary's loop_wall_s; for a
    checkout whose summary lacks it, the run minus a two-frame run of the same mission)."""
    s, _ = run_inprocess(mission, model, None, plots=False, road=road)
    if s["outcome"] != "completed":
        raise RuntimeError(f"simulate {mission.name}: {s['outcome']}: {s['reason']}")
    if "loop_wall_s" in s:
        return float(s["loop_wall_s"])
    two = mission_with(mission, session={**mission.session.model_dump(),
                                      "duration_s": 2.0 / mission.guidance.rate_hz})
    t0 = time.perf_counter()
    run_inprocess(two, model, None, plots=False, road=road)
    return float(s["wall_s"]) - (time.perf_counter() - t0)


def _sitl(mission, model: str) -> tuple[float, float, dict]:
    """(loop wall s, whole session wall s, µs per frame of each phase) of one lockstep run."""
    with tempfile.TemporaryDirectory(prefix="bench_sitl_") as tmp:
        t0 = time.perf_counter()
        s = run_session(SessionOptions(mission, Path(tmp) / "run", model=model, plots=True))
        total = time.perf_counter() - t0
    if s["outcome"] != "completed":
        raise RuntimeError(f"sitl {mission.name}: {s['outcome']}: {s['reason']}")
    sess = s["session"]
    frames = max(sess["frames"], 1)
    per_frame = {k: v / frames * 1e6 for k, v in sess.get("phases_s", {}).items()}
    cpu = sess.get("loop_cpu_s", {})
    per_frame["vehicle_cpu"] = cpu.get("vehicle", math.nan) / frames * 1e6
    comps = [v for k, v in cpu.items() if k.startswith("companion_")]
    per_frame["companion_cpu"] = (sum(comps) / len(comps) if comps else math.nan) / frames * 1e6
    per_frame["all_cpu"] = (cpu.get("vehicle", math.nan) + sum(comps)) / frames * 1e6
    return sess["loop_wall_s"], total, per_frame


def _agent_step_s(mission, repeat: int = 3) -> float:
    """Wall time of one Agent.step of the unicycle in-process run of ``mission``: every
    step's inputs recorded in one run, then replayed on fresh agents, timed as a whole (no
    timer around each call), the best of ``repeat`` replays."""
    from cpf_guidance.core import agent as agent_mod
    from cpf_guidance.mission import build_agent_params

    calls = []
    step = agent_mod.Agent.step

    def recorded(self, t_s, est, inbox):
        calls.append((self.id, t_s, est, list(inbox)))
        return step(self, t_s, est, inbox)

    agent_mod.Agent.step = recorded
    try:
        run_inprocess(mission, "unicycle", None, plots=False, road="direct")
    finally:
        agent_mod.Agent.step = step
    best = math.inf
    for _ in range(repeat):
        agents = {aid: agent_mod.Agent(build_agent_params(mission, aid))
                  for aid in {c[0] for c in calls}}
        t0 = time.perf_counter()
        for aid, t_s, est, inbox in calls:
            agents[aid].step(t_s, est, inbox)
        best = min(best, time.perf_counter() - t0)
    return best / max(len(calls), 1)


def targets(args) -> int:
    """The issue's figures, each as a multiple of its floor, beside its target."""
    from bench_jsbsim_team import run_bare  # tools/: the floor of bench_jsbsim_team.py

    os.environ["PYTHONPATH"] = _child_env()["PYTHONPATH"]  # the SITL's children too
    path = Path(args.mission) if args.mission else default_mission_path()
    data = apply_overrides(read_mission_data(path), [*args.set,
                                                     f"session.duration_s={args.duration}"])
    m3 = parse_mission(team_of(data, 3), f"{path.name} with 3 aircraft")
    # 50 Hz guidance: JSBSim at 150 Hz, the first whole multiple from the default 120 Hz
    m3_50 = parse_mission(team_of(apply_overrides(data, ["guidance.rate_hz=50",
                                                         "model.jsbsim.rate_hz=150"]), 3),
                          f"{path.name} with 3 aircraft at 50 Hz")
    m10 = parse_mission(team_of(data, 10), f"{path.name} with 10 aircraft")
    model = "jsbsim"
    fig3 = ROOT / "mission_configs" / "paper_fig3.yaml"
    uni = parse_mission(apply_overrides(read_mission_data(fig3),
                                        [f"session.duration_s={args.duration}"]), fig3.name)
    runs: dict[str, list[float]] = {k: [] for k, *_ in TARGETS}
    extra: dict[str, list[float]] = {k: [] for k in (
        "floor_3", "floor_3_50", "floor_10", "help_s", "mem100", "mem2000", "mem100p",
        "mem2000p", "jsbsim_step_us", "agent_step_us", "sitl_total_s", "sitl_loop_s",
        "transport_us", "cpu_bound", *SHAPES)}
    phases = []
    sim = [sys.executable, "-m", "cpf_guidance", "simulate", str(fig3), "--model", "unicycle",
           "--quiet"]
    run_inprocess(mission_with(m3, session={**m3.session.model_dump(), "duration_s": 0.1}),
                  model, None, plots=False)  # imports, caches
    for r in range(args.repeat):
        print(f"  repeat {r + 1}/{args.repeat}", file=sys.stderr)
        # the floor is a minimum (noise only ever adds time): for each road the best of two
        # bare runs just before it and two just after, so that a machine whose speed drifts
        # (other jobs, a neighbour on the host) is compared with itself
        want = set(args.only or [k for k, *_ in TARGETS])
        nan = math.nan

        def beside(m, run):
            f0 = min(run_bare(m) for _ in range(2))
            value = run()
            return value, min(f0, *(run_bare(m) for _ in range(2)))

        loop = total = nan
        floor3 = floor3_50 = floor10 = nan
        if want & {"sitl_3_20hz", "session_overhead"}:
            (loop, total, ph), floor3 = beside(m3, lambda: _sitl(m3, model))
            phases.append(ph)
            # the processes' CPU in the loop shared over the machine's cores: a bound on the
            # loop's wall time that no scheduling of this code beats
            frames3 = args.duration * m3.guidance.rate_hz
            extra["cpu_bound"].append(ph["all_cpu"] * 1e-6 * frames3 / CORES / floor3)
        runs["sitl_3_20hz"].append(loop / floor3)
        if "sitl_3_50hz" in want:
            loop50, floor3_50 = beside(m3_50, lambda: _sitl(m3_50, model)[0])
            runs["sitl_3_50hz"].append(loop50 / floor3_50)
        else:
            runs["sitl_3_50hz"].append(nan)
        if "sitl_10_ring" in want:
            loop10, floor10 = beside(m10, lambda: _sitl(m10, model)[0])
            runs["sitl_10_ring"].append(loop10 / floor10)
        else:
            runs["sitl_10_ring"].append(nan)
        if "inproc_3" in want:
            inproc, floor_in = beside(m3, lambda: _inproc_loop_s(m3, model, "autopilot"))
            runs["inproc_3"].append(inproc / floor_in)
            floor3 = floor_in if math.isnan(floor3) else min(floor3, floor_in)
        else:
            runs["inproc_3"].append(nan)
        if math.isnan(floor3):
            floor3 = min(run_bare(m3) for _ in range(3))
        steps = (args.duration * m3.guidance.rate_hz * len(m3.aircraft)
                 * round(m3.model.jsbsim.rate_hz / m3.guidance.rate_hz))
        agent_s, floor_a = beside(m3, lambda: _agent_step_s(uni)) if "unicycle_step" in want \
            else (nan, nan)
        runs["unicycle_step"].append(agent_s / (floor_a / steps))
        help_s = _cpf_help_s() if "session_overhead" in want else nan
        transport = _transport_us() if want & {"sitl_3_20hz", "sitl_3_50hz", "sitl_10_ring"} \
            else nan
        runs["session_overhead"].append((total - loop) / help_s)
        for key, (fig, pipelined) in SHAPES.items():
            m = {"sitl_3_20hz": m3, "sitl_3_50hz": m3_50, "sitl_10_ring": m10}[fig]
            shape, floor = beside(m, lambda: _lockstep_shape_s(m, pipelined)) \
                if fig in want else (nan, nan)
            extra[key].append(shape / floor)
        mem = {(d, p): nan for d in (100, 2000) for p in (False, True)}
        if want & {"memory", "memory_plots"}:
            with tempfile.TemporaryDirectory(prefix="bench_mem_") as tmp:
                mem = {(d, p): _peak_rss_mb([*sim, "--duration", str(d), "--out",
                                             f"{tmp}/r{d}{p}", *([] if p else ["--no-plots"])])
                       for d in (100, 2000) for p in (False, True)}
        runs["memory"].append(mem[2000, False] / mem[100, False])
        runs["memory_plots"].append(mem[2000, True] / mem[100, True])
        for k, v in (("floor_3", floor3), ("floor_3_50", floor3_50), ("floor_10", floor10),
                     ("help_s", help_s), ("mem100", mem[100, False]),
                     ("mem2000", mem[2000, False]), ("mem100p", mem[100, True]),
                     ("mem2000p", mem[2000, True]), ("jsbsim_step_us",
                                                   (floor3 if math.isnan(floor_a) else floor_a)
                                                   / steps * 1e6),
                     ("agent_step_us", agent_s * 1e6), ("sitl_total_s", total),
                     ("sitl_loop_s", loop), ("transport_us", transport)):
            extra[k].append(v)
    med = statistics.median if args.repeat > 2 else min  # of one or two: the best
    e = {k: med(v) for k, v in extra.items()}
    print(f"{path.name}, {args.duration:g} s simulated, JSBSim {m3.model.jsbsim.rate_hz:g} Hz, "
          f"{'median' if args.repeat > 2 else 'best'} of {args.repeat}; the floor (best of 2 "
          f"just before and 2 just after each road): bare JSBSim (FGFDMExec.run() of the same "
          f"cpfuav, trimmed, inner-loop system) for the same aircraft, rate and time = "
          f"{e['floor_3']:.2f} s (3 aircraft), {e['floor_3_50']:.2f} s (3, 50 Hz guidance), "
          f"{e['floor_10']:.2f} s (10)")
    print(f"{'figure':<48} {'measured':>9}  {'target':<16} met")
    for key, name, target, bound in TARGETS:
        if args.only and key not in args.only:
            continue
        v = med(runs[key])
        ok = v <= bound and (key not in ("memory", "memory_plots")
                             or e["mem2000p" if key == "memory_plots" else "mem2000"] < 400)
        print(f"{name:<48} {v:>8.2f}x  {target:<16} {'yes' if ok else 'no'}")
    print(f"\none JSBSim step {e['jsbsim_step_us']:.1f} µs, one Agent.step "
          f"{e['agent_step_us']:.1f} µs; SITL session {e['sitl_total_s']:.1f} s of which the "
          f"loop {e['sitl_loop_s']:.1f} s, `cpf --help` {e['help_s']:.2f} s; peak memory "
          f"{e['mem100']:.0f} / {e['mem2000']:.0f} MB (100 / 2000 s, no plots), "
          f"{e['mem100p']:.0f} / {e['mem2000p']:.0f} MB with plots")
    print(f"the lockstep's transport alone (a datagram to each of 3 processes and back, nothing "
          f"else): {e['transport_us']:.0f} µs per frame; the SITL figures move with it, the "
          f"floor does not")
    if not all(math.isnan(e[k]) for k in SHAPES):
        print("the lockstep's shape with nothing else in it (each aircraft's bare JSBSim flown at "
              "the answer of its own forked process, which answers at once; a floor no code in a "
              "SITL of one process per aircraft can go below on this machine): "
              + ", ".join(f"{e[f'shape_{k}']:.2f}x" for k in ("3", "3_50", "10"))
              + " the floor (3 aircraft, 50 Hz, 10); the physics flown while the processes answer "
              "(a frame of command delay, not this lockstep): "
              + ", ".join(f"{e[f'pipelined_{k}']:.2f}x" for k in ("3", "3_50", "10")))
    if not phases:
        return 0
    print("where a lockstep frame of the SITL goes (3 aircraft, vehicle process, µs per frame; "
          "the phases in wall time; vehicle_cpu the process's CPU time in the loop, "
          "companion_cpu a companion's, the mean of the three, all_cpu the four's sum):")
    print("  " + ", ".join(f"{k} {med(p[k] for p in phases):.0f}" for k in phases[0]))
    print(f"the loop's CPU (the vehicle's and the companions', all_cpu) shared over this "
          f"machine's {CORES} cores: {e['cpu_bound']:.2f}x the floor; with this code no lockstep "
          f"loop of 3 aircraft goes faster here")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", help="base mission (default: the shipped default, else "
                    "paper_fig3 at 20 Hz)")
    ap.add_argument("--model", choices=["unicycle", "jsbsim"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 10])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--only", nargs="+", choices=[k for k, *_ in TARGETS], metavar="FIGURE",
                    help="measure only these figures of the targets table: "
                    + ", ".join(k for k, *_ in TARGETS))
    ap.add_argument("--rtf", action="store_true",
                    help="the real-time factor table of --sizes instead of the targets table")
    args = ap.parse_args(argv)
    if not args.rtf:
        return targets(args)
    sets = list(args.set)
    if args.mission:
        path = Path(args.mission)
    elif default_mission_path().exists():
        path = default_mission_path()
    else:
        path = ROOT / "mission_configs" / "paper_fig3.yaml"
        sets = ["guidance.rate_hz=20", "coordination.mu_m=0.01", *sets]
    data = apply_overrides(read_mission_data(path), [*sets,
                                                     f"session.duration_s={args.duration}"])
    rows = []
    for n in args.sizes:
        m = parse_mission(team_of(data, n), f"{path.name} with {n} aircraft")
        model = args.model or m.model.default
        r = bench(m, model, args.repeat)
        rows.append((n, model, m.guidance.rate_hz, r))
        print(f"  N={n} done", file=sys.stderr)
    print(f"base mission {path.name}, {args.duration:g} s simulated, median of {args.repeat}; "
          f"real-time factors (higher is faster)")
    print(f"{'N':>3} {'model':>8} {'rate':>5} | {'sitl loop':>9} {'sitl total':>10} | "
          f"{'inproc loop':>11} {'inproc total':>12} | {'cost sitl/inproc':>16}")
    for n, model, rate, r in rows:
        print(f"{n:>3} {model:>8} {rate:>5g} | {r['sitl_loop']:>9.1f} {r['sitl_total']:>10.1f} | "
              f"{r['inproc_loop']:>11.1f} {r['inproc_total']:>12.1f} | "
              f"{r['inproc_loop'] / r['sitl_loop']:>15.2f}×")
    print("\nwhere a lockstep frame of the SITL goes (vehicle process, µs per frame, median):")
    names = list(rows[0][3]["phases_us"])
    print(f"{'N':>3} | " + " ".join(f"{n:>16}" for n in names) + f" | {'frame':>7}")
    for n, _, _, r in rows:
        ph = r["phases_us"]
        print(f"{n:>3} | " + " ".join(f"{ph[k]:>16.0f}" for k in names)
              + f" | {sum(ph.values()):>7.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
