"""The SITL session (``cpf sitl``): stand-ins and companions as OS processes over MAVLink/UDP.

1. Ports and keys: every ``aircraft[].link`` port left ``null`` is given a free UDP port on
   loopback (never assumed); without ``security.key_file`` a fresh signing key is written
   to ``DIR/session.key`` (mode 0600), and without ``security.signing_epoch_unix_s`` the
   wall clock at the start becomes the signing epoch; the mission with all that filled in
   is written to ``DIR/session_mission.yaml``, and that file is what every child loads (so
   every coordination link of a session is signed). A picked port is only free when
   picked: if a child cannot bind it (another program took it in between), the session
   starts again on fresh ports (:func:`run_session`).
2. Children (``sys.executable -m cpf_guidance ...``, each in its own process group, each
   killed by the kernel if the session dies, and told ``--exit-with-parent``): one ``cpf vehicle`` hosting every stand-in,
   and one ``cpf companion`` per aircraft, all started at once: a companion imports and
   loads the mission while the vehicle process trims its aircraft, then waits
   (``--wait-go``) for the session's line on its stdin, sent once the vehicle process is
   ready (its ports bound), before it binds or sends anything; a companion whose stdin
   closes without that line exits without starting. Lockstep by default (``--realtime``:
   the wall clock). Their stderr goes to
   ``DIR/logs/<name>.stderr``; their stdout carries one-line JSON reports (progress).
3. Supervision: a progress line on stderr (simulated time, real-time factor, events); the
   session ends when the vehicle process finishes (completed, or an aircraft failed), or on
   Ctrl-C / SIGTERM (INTERRUPTED), a child exiting early (CHILD_DIED), or ``timeout_s`` of
   wall time (TIMEOUT). A ``kill_companion`` fault: when the vehicle process reports that
   it has reached the kill's frame (it no longer talks to that companion), the session
   sends the companion SIGTERM; that exit is expected. Every child is then stopped: SIGTERM to its group, SIGKILL after a
   grace period; an ``atexit`` hook does the same if anything escapes.
4. The run folder: the in-process :class:`~cpf_guidance.session.runfolder.TeamLog` is rebuilt from
   what the processes logged (truth per frame from the vehicle process, AgentStatus per
   frame and counters and events from each companion) and goes through the same
   :func:`~cpf_guidance.session.runfolder.summarize` and :func:`write_run_folder` as ``cpf simulate``,
   with ``transport: "udp"``. Every process's rejects land in ``aircraft[].rejected_by_reason``
   of the aircraft whose port received them: the guard's and the coordinator's as they are,
   the coordination link's as ``link_*``, the companion's autopilot link's as
   ``autopilot_link_*``, the stand-in's as ``vehicle_*``. ``DIR/tlogs/`` holds ``autopilot_<id>.tlog`` (every frame
   of each autopilot link, both ways, as the stand-in saw it) and ``coord_<id>.tlog`` (each
   companion's coordination traffic, both ways), stamped with simulated time.
"""

from __future__ import annotations

import atexit
import errno
import json
import math
import os
import re
import select
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from cpf_guidance.core.types import seconds
from cpf_guidance.errors import InputError
from cpf_guidance.wire.udp import DatagramSocket, find_free_udp_ports
from cpf_guidance.mission import Mission, parse_mission, standin_boot_us
from cpf_guidance.results import RunOutcome
from cpf_guidance.process_results import (
    CompanionResult,
    ResultError,
    VehicleResult,
    read_result,
)
from cpf_guidance.session.inprocess import clock_outcome
from cpf_guidance.session.runfolder import TeamLog, summarize, write_run_folder
from cpf_guidance.runtime import alive, spawn, stop
from cpf_guidance.wire.signing import write_key
from cpf_guidance import records as R

__all__ = [
    "SessionOptions",
    "add_companion_result",
    "assign_ports",
    "build_team_log",
    "check_ports",
    "companion_results",
    "companions_entry",
    "late_coordination",
    "network_totals",
    "prepare_session",
    "read_companion_result",
    "read_vehicle_result",
    "run_session",
]

_LIVE: list[subprocess.Popen] = []


def _stop_all_atexit() -> None:
    for p in _LIVE:
        stop(p, timeout_s=2.0)
    _LIVE.clear()


atexit.register(_stop_all_atexit)


@dataclass(frozen=True)
class SessionOptions:
    mission: Mission
    out: Path
    model: str | None = None  # default: mission.model.default
    realtime: bool = False
    plots: bool = True
    progress: bool = False
    timeout_s: float | None = None  # wall-time limit of the whole session
    gcs: tuple[str, ...] = ()
    host: str = "127.0.0.1"
    profile_dir: Path | None = None  # cProfile statistics of every child, for tools/
    stop_grace_s: float = 5.0
    start_timeout_s: float = 60.0
    lockstep_timeout_s: float | None = None  # the vehicle's (cpf vehicle --lockstep-timeout)


def secure(mission: Mission, out: Path) -> Mission:
    """The mission with a signing key (``out/session.key``, fresh, mode 0600, unless the
    mission names one) and a signing epoch (the wall clock now, unless set)."""
    sec = mission.security
    update = {}
    if sec.key_file is None:
        key_path = out / "session.key"
        write_key(key_path)
        update["key_file"] = str(key_path.resolve())
    if sec.signing_epoch_unix_s is None:
        update["signing_epoch_unix_s"] = int(time.time())
    if not update:
        return mission
    data = mission.model_dump(mode="json", by_alias=True)
    data["security"] = {**data["security"], **update}
    return parse_mission(data, "session mission")


def check_ports(mission: Mission, host: str = "127.0.0.1") -> None:
    """Every port the mission sets is free now (bound and released at once); InputError
    naming the port and its mission field if not, before any process starts."""
    for a in mission.aircraft:
        for name, where, port in (
                ("link.autopilot_port", host, a.link.autopilot_port),
                ("link.coordination_port", a.link.coordination_host, a.link.coordination_port)):
            if port is None:
                continue
            try:
                DatagramSocket.bind((where, port)).close()
            except OSError as exc:
                raise InputError(f"{mission.aircraft_field(a.id, name)}: cannot use UDP port "
                                 f"{port} on {where}: {exc.strerror or exc} (leave it null and "
                                 f"cpf sitl picks a free one)") from None


def assign_ports(mission: Mission, host: str = "127.0.0.1") -> Mission:
    """The mission with every unset link port given a free UDP port on ``host``."""
    need = sum((a.link.autopilot_port is None) + (a.link.coordination_port is None)
               for a in mission.aircraft)
    taken = {a.link.autopilot_port for a in mission.aircraft} | {
        a.link.coordination_port for a in mission.aircraft}
    free = [p for p in find_free_udp_ports(need + len(taken), host) if p not in taken][:need]
    data = mission.model_dump(mode="json", by_alias=True)
    for a in data["aircraft"]:
        link = a.setdefault("link", {})
        if link.get("autopilot_port") is None:
            link["autopilot_port"] = free.pop()
        if link.get("coordination_port") is None:
            link["coordination_port"] = free.pop()
    return parse_mission(data, "session mission")


class _Child:
    """A supervised child process; ``stdout_path``: its stdout goes to that file (a program
    that writes no JSON report lines), else it is read as JSON lines."""

    def __init__(self, name: str, argv: list[str], logs: Path, batch: bool = False,
                 cwd: Path | None = None, stdout_path: Path | None = None,
                 gated: bool = False) -> None:
        self.name = name
        self.argv = argv
        self.stderr_path = logs / f"{name}.stderr"
        self.proc = spawn(argv, stderr_path=self.stderr_path, batch=batch, cwd=cwd,
                          stdout_path=stdout_path, stdin_pipe=gated)
        _LIVE.append(self.proc)
        self._buf = b""
        self.last: dict[str, Any] = {}
        self.reports: list[dict[str, Any]] = []
        self.kills: list[dict[str, Any]] = []  # the vehicle's kill_companion reports

    def go(self) -> None:
        """Let a gated child (``--wait-go``) start: one line on its stdin, then EOF."""
        if self.proc.stdin is None:
            return
        try:
            self.proc.stdin.write(b"go\n")
            self.proc.stdin.close()
        except OSError:  # it exited already: the supervision sees it
            pass

    def fileno(self) -> int:
        assert self.proc.stdout is not None
        return self.proc.stdout.fileno()

    def read(self) -> None:
        """Take the JSON lines waiting on the child's stdout (non-blocking)."""
        if self.proc.stdout is None:
            return
        try:
            chunk = os.read(self.fileno(), 65536)
        except (BlockingIOError, ValueError, OSError):
            return
        if not chunk:
            return
        self._buf += chunk
        *lines, self._buf = self._buf.split(b"\n")
        for line in lines:
            try:
                d = json.loads(line)
            except ValueError:
                continue
            if "kill" in d:
                self.kills.append(d)
                continue
            self.last.update(d)
            if "ready" in d or "done" in d:
                self.reports.append(d)

    @property
    def running(self) -> bool:
        return alive(self.proc)

    def stderr_tail(self, n: int = 6) -> str:
        try:
            lines = self.stderr_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(lines[-n:])

    def stop(self, grace_s: float) -> int:
        code = stop(self.proc, grace_s)
        if self.proc in _LIVE:
            _LIVE.remove(self.proc)
        return code


class _Interrupted(Exception):
    pass


def _raise_interrupted(signum, frame):  # SIGTERM or SIGINT to the session: Ctrl-C
    raise _Interrupted(signum)


def prepare_session(mission: Mission, out: Path, host: str) -> tuple[Mission, Path]:
    """The run folder's ``logs/`` and ``tlogs/`` made (stale records removed), and the session
    mission (ports and key filled in, see the module) written to ``out/session_mission.yaml``;
    returns (that mission, its path)."""
    logs, tlogs = out / "logs", out / "tlogs"
    for d in (out, logs, tlogs):
        d.mkdir(parents=True, exist_ok=True)
    for stale in list(logs.glob("*.rec")) + list(logs.glob("*.json")):
        stale.unlink()
    mission = secure(assign_ports(mission, host), out)
    session_mission = out / "session_mission.yaml"
    session_mission.write_text(yaml.safe_dump(mission.model_dump(mode="json", by_alias=True),
                                              sort_keys=False))
    return mission, session_mission


#: how often a session starts again when another program took one of the ports it picked
#: before a child could bind it (see :func:`_port_taken`)
START_ATTEMPTS = 3


def _children_argv(opts: SessionOptions, model: str, mission: Mission, session_mission: Path
                   ) -> list[tuple[str, list[str]]]:
    """(name, argv) of the vehicle process, then of each companion."""
    logs, tlogs = Path(opts.out) / "logs", Path(opts.out) / "tlogs"
    py = [sys.executable, "-m", "cpf_guidance"]
    vehicle_argv = [*py, "vehicle", str(session_mission), "--model", model,
                    *(["--realtime", "--wait-companions"] if opts.realtime else ["--lockstep"]),
                    "--host", opts.host,
                    "--log-dir", str(logs), "--tlog-dir", str(tlogs), "--report-json",
                    "--exit-with-parent"]
    for g in opts.gcs:
        vehicle_argv += ["--gcs", g]
    if opts.lockstep_timeout_s is not None:
        vehicle_argv += ["--lockstep-timeout", repr(float(opts.lockstep_timeout_s))]
    if opts.profile_dir is not None:
        vehicle_argv += ["--profile", str(Path(opts.profile_dir) / "vehicle.prof")]
    out = [("vehicle", vehicle_argv)]
    for a in mission.aircraft:
        argv = [*py, "companion", "--mission", str(session_mission), "--aircraft",
                str(a.id), "--autopilot",
                f"udpout://{opts.host}:{a.link.autopilot_port}",
                "--log-dir", str(logs), "--tlog-dir", str(tlogs),
                "--no-autopilot-tlog", "--report-json", "--exit-with-parent",
                "--wait-go"]
        if not opts.realtime:
            argv.append("--lockstep")
        if opts.profile_dir is not None:
            argv += ["--profile", str(Path(opts.profile_dir) / f"companion_{a.id}.prof")]
        out.append((f"companion_{a.id}", argv))
    return out


def _picked_ports(given: Mission, session: Mission) -> set[int]:
    """The ports the session picked (those ``given`` left null)."""
    def ports(m: Mission) -> set[int]:
        return {p for a in m.aircraft for p in (a.link.autopilot_port, a.link.coordination_port)
                if p is not None}
    return ports(session) - ports(given)


_TAKEN = re.compile(r"cannot listen on UDP \S+?:(\d+)\b.*?: " + re.escape(
    os.strerror(errno.EADDRINUSE)))


def _port_taken(children: Sequence[_Child], vehicle: _Child, picked: set[int]) -> int | None:
    """The port, of those the session ``picked``, that a child could not bind because
    another program had taken it in between (the child says so on stderr and exits), as
    long as no frame has been flown; else None."""
    if "frame" in vehicle.last:
        return None
    for c in children:
        if c.running:
            continue
        for m in _TAKEN.finditer(c.stderr_tail()):
            if int(m.group(1)) in picked:
                return int(m.group(1))
    return None


def run_session(opts: SessionOptions) -> dict[str, Any]:
    """Run one SITL session and write its run folder; returns the summary.

    Free ports are picked by binding port 0 and closing again, so another program may take
    one before the child that needs it binds it (a busy machine, tests in parallel): then
    the session stops its children and starts again on fresh ports, at most
    :data:`START_ATTEMPTS` times in all."""
    out = Path(opts.out)
    model = opts.model or opts.mission.model.default
    wall0 = time.perf_counter()
    killed: dict[str, float] = {}  # companion name → simulated time of its kill
    outcome, reason = RunOutcome.COMPLETED, ""
    codes: dict[str, int] = {}
    # SIGINT too, explicitly: a session started with SIGINT ignored (a background job of a
    # script) still stops on Ctrl-C or kill -INT, as cpf simulate does
    old_term = signal.signal(signal.SIGTERM, _raise_interrupted)
    old_int = signal.signal(signal.SIGINT, _raise_interrupted)
    try:
        for attempt in range(1, START_ATTEMPTS + 1):
            mission, session_mission = prepare_session(opts.mission, out, opts.host)
            logs = out / "logs"
            children: list[_Child] = []
            killed.clear()
            outcome, reason = RunOutcome.COMPLETED, ""
            taken = None
            try:
                for name, argv in _children_argv(opts, model, mission, session_mission):
                    children.append(_Child(name, argv, logs, batch=not opts.realtime,
                                           gated=name != "vehicle"))
                vehicle = children[0]
                outcome, reason = _wait_ready(vehicle, opts.start_timeout_s)
                if outcome is RunOutcome.COMPLETED:
                    for c in children[1:]:
                        c.go()
                    outcome, reason = _supervise(vehicle, children, mission, opts, wall0,
                                                 killed)
                if outcome is RunOutcome.CHILD_DIED and attempt < START_ATTEMPTS:
                    taken = _port_taken(children, vehicle, _picked_ports(opts.mission, mission))
            except (KeyboardInterrupt, _Interrupted):
                outcome, reason = RunOutcome.INTERRUPTED, "interrupted (Ctrl-C or SIGTERM)"
            finally:
                previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # let the clean-up finish
                try:
                    codes = _stop_children(children, opts.stop_grace_s, frozenset(killed))
                finally:
                    signal.signal(signal.SIGINT, previous)
            if taken is None:
                break
            sys.stderr.write(f"sitl: UDP port {taken} was taken by another program before a "
                             f"child could bind it; starting again on fresh ports\n")
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    if opts.progress:
        sys.stderr.write("\n")
    wall_s = time.perf_counter() - wall0
    return _write_results(out, mission, model, opts, outcome, reason, wall_s, codes, killed)


def _wait_ready(vehicle: _Child, timeout_s: float) -> tuple[RunOutcome, str]:
    deadline = time.monotonic() + timeout_s
    while not vehicle.last.get("ready"):
        if not vehicle.running:
            vehicle.read()
            if vehicle.last.get("ready"):
                break
            return RunOutcome.CHILD_DIED, (f"vehicle process exited with code "
                                           f"{vehicle.proc.returncode} before it was ready: "
                                           f"{vehicle.stderr_tail()}")
        if time.monotonic() > deadline:
            return RunOutcome.TIMEOUT, f"vehicle process not ready within {timeout_s:g} s"
        select.select([vehicle], [], [], 0.1)
        vehicle.read()
    return RunOutcome.COMPLETED, ""


def _kill_companions(vehicle: _Child, children: list[_Child], killed: dict[str, float]
                     ) -> None:
    """The vehicle reached a kill_companion fault's frame: stop that companion (SIGTERM)."""
    by_name = {c.name: c for c in children}
    while vehicle.kills:
        d = vehicle.kills.pop(0)
        name = f"companion_{d['kill']}"
        c = by_name.get(name)
        if c is None or name in killed:
            continue
        killed[name] = seconds(int(d.get("t_us", 0)))
        if c.running:
            try:
                os.killpg(c.proc.pid, signal.SIGTERM)
            except (ProcessLookupError, PermissionError):
                pass


def _supervise(vehicle: _Child, children: list[_Child], mission: Mission,
               opts: SessionOptions, wall0: float, killed: dict[str, float]
               ) -> tuple[RunOutcome, str]:
    duration_s = mission.session.duration_s
    last_line = 0.0
    while True:
        ready, _, _ = select.select([c for c in children if c.proc.stdout is not None], [], [],
                                    0.1)
        for c in ready:
            c.read()
        _kill_companions(vehicle, children, killed)
        if "done" in vehicle.last or not vehicle.running:
            vehicle.read()
            _kill_companions(vehicle, children, killed)
            return _vehicle_outcome(vehicle)
        for c in children:
            if c is not vehicle and not c.running and c.name not in killed:
                c.read()
                return RunOutcome.CHILD_DIED, (f"{c.name} exited with code "
                                               f"{c.proc.returncode}: {c.stderr_tail()}")
        now = time.perf_counter()
        if opts.timeout_s is not None and now - wall0 > opts.timeout_s:
            return RunOutcome.TIMEOUT, f"session wall-time limit of {opts.timeout_s:g} s"
        if opts.progress and now - last_line > 0.2:
            last_line = now
            _progress(vehicle, children, duration_s)


def _vehicle_outcome(vehicle: _Child) -> tuple[RunOutcome, str]:
    done = vehicle.last.get("done")
    if done is None:
        try:
            vehicle.proc.wait(2.0)
        except subprocess.TimeoutExpired:
            pass
        vehicle.read()
        done = vehicle.last.get("done")
    if done is None:
        return RunOutcome.CHILD_DIED, (f"vehicle process exited with code "
                                       f"{vehicle.proc.returncode}: {vehicle.stderr_tail()}")
    return RunOutcome(done), ""


def _progress(vehicle: _Child, children: list[_Child], duration_s: float) -> None:
    t = seconds(int(vehicle.last.get("t_us", 0)))
    wall = float(vehicle.last.get("wall_s", 0.0))
    rtf = t / wall if wall > 0 else 0.0
    events = sum(int(c.last.get("events", 0)) for c in children if c is not vehicle)
    sys.stderr.write(f"\rsitl: t = {t:7.2f} / {duration_s:g} s  {rtf:6.1f}× real time  "
                     f"events {events}   ")
    sys.stderr.flush()


def _stop_children(children: Sequence[_Child], grace_s: float,
                   skip: frozenset[str] = frozenset()) -> dict[str, int]:
    """SIGTERM once to every child still running (a vehicle that reported its end, and the
    companions already sent theirs (``skip``, killed by a fault), are left to exit by
    themselves), then wait; SIGKILL what is left after ``grace_s``. One SIGTERM only: a
    second one could reach a child in interpreter shutdown, where it would kill it."""
    for c in children:
        if c.running and not (c.name == "vehicle" and "done" in c.last) and c.name not in skip:
            try:
                os.killpg(c.proc.pid, signal.SIGTERM)
            except (ProcessLookupError, PermissionError):
                pass
    deadline = time.monotonic() + grace_s
    codes: dict[str, int] = {}
    for c in children:
        try:
            c.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        codes[c.name] = c.stop(0.0)  # SIGKILL if still there; reaps the group
    return codes


# --------------------------------------------------------------------------- the run folder
def _add_rejects(tot, prefix: str, by_reason: dict[str, int]) -> None:
    """Rejects of one link, counted in an aircraft's totals under ``prefix``."""
    for k, n in by_reason.items():
        if n:
            key = f"{prefix}{k}"
            tot.rejected_by_reason[key] = tot.rejected_by_reason.get(key, 0) + n
            tot.messages_rejected += n


def add_companion_result(log: TeamLog, aid: int, res: CompanionResult,
                         shift_s: float | None = None) -> None:
    """A companion's result into aircraft ``aid``'s totals and events, with the rejects
    of its two links (rejected on the wire, before the coordinator saw them). ``shift_s``
    moves its times (its autopilot's clock) to session time: the events and the autopilot
    lost/back instants; None when the two clocks are one."""
    t = res.totals
    tot = replace(t, rejected_by_reason=dict(t.rejected_by_reason), extra=dict(t.extra))
    extra = dict(res.extra)
    events = list(res.events)
    if shift_s is not None:
        extra["autopilot_lost_s"] = [x + shift_s for x in res.autopilot_lost_s]
        extra["autopilot_back_s"] = [x + shift_s for x in res.autopilot_back_s]
        events = [replace(e, t_s=e.t_s + shift_s) for e in events]
    tot.extra.update(extra)
    log.totals[aid] = tot
    log.events[aid] = events
    _add_rejects(tot, "link_", res.coordination_link.rejects)
    _add_rejects(tot, "autopilot_link_", res.autopilot_link.rejects)


def read_vehicle_result(logs: Path, missing: dict[str, Any]) -> VehicleResult | None:
    """``vehicle.json`` of a session's logs; None if there is none, or (said in
    ``missing["vehicle"]``) if it is not a vehicle result."""
    try:
        return read_result(logs / "vehicle.json", VehicleResult)
    except ResultError as exc:
        missing["vehicle"] = f"unreadable result: {exc}"
        return None


def read_companion_result(logs: Path, aid: int, missing: dict[str, Any]
                          ) -> CompanionResult | None:
    """``companion_<aid>.json`` of a session's logs; None, and why in
    ``missing["companion_<aid>"]``, if there is none or it is not a companion result."""
    try:
        res = read_result(logs / f"companion_{aid}.json", CompanionResult)
    except ResultError as exc:
        missing[f"companion_{aid}"] = f"unreadable result: {exc}"
        return None
    if res is None:
        missing[f"companion_{aid}"] = "no result (process killed?)"
    return res


def build_team_log(mission: Mission, logs: Path, vehicle: VehicleResult | None
                   ) -> tuple[TeamLog, dict[str, Any]]:
    """The TeamLog of a session from its processes' logs (``vehicle``: its vehicle.json),
    and what was missing.

    Every reject of every process lands in the aircraft's totals (see the module)."""
    log = TeamLog(mission)
    missing: dict[str, Any] = {}
    for a in mission.aircraft:
        aid = a.id
        truth_path = logs / f"truth_{aid}.rec"
        statuses: dict[int, Any] = {}
        try:
            _, srows = R.read_records(logs / f"status_{aid}.rec")
            for row in srows:
                statuses[int(row[0])] = R.status_from_row(row)
        except (OSError, ValueError) as exc:
            missing[f"status_{aid}"] = f"no status records ({exc.__class__.__name__})"
        try:
            header, rows = R.read_records(truth_path)
        except (OSError, ValueError) as exc:
            missing[f"truth_{aid}"] = f"no truth records ({exc.__class__.__name__})"
        else:
            cols = header["columns"][2:]
            for row in rows:
                t_us = int(row[0])
                truth = {c: float(v) for c, v in zip(cols, row[2:], strict=True)}
                log.add(aid, seconds(t_us), truth, statuses.get(t_us), float(row[1]))
        res = read_companion_result(logs, aid, missing)
        if res is not None:
            if not res.final:  # the status it rewrites every few seconds
                t_s = seconds(max(res.t_autopilot_us - standin_boot_us(mission, aid), 0))
                missing[f"companion_{aid}"] = (f"no final result (process killed?): its last "
                                               f"status, from t = {t_s:.2f} s, is used")
            add_companion_result(log, aid, res)
        standin = vehicle.aircraft.get(aid) if vehicle is not None else None
        if standin is not None:
            _add_rejects(log.totals[aid], "vehicle_", standin.rejects)
    return log, missing


def _kernel_drops(companions: Mapping[int, CompanionResult], vres: VehicleResult | None
                  ) -> int | None:
    """Datagrams the kernel dropped on any socket of the session (full receive buffers);
    None if unknown. Zero means every datagram sent on loopback was received."""
    counts = [n for c in companions.values()
              for n in (c.coordination_link.kernel_drops, c.autopilot_link.kernel_drops)]
    if vres is not None:
        counts += [a.kernel_drops for a in vres.aircraft.values()]
    return None if not counts or any(n is None for n in counts) else sum(counts)


def _recovery(companions: Mapping[int, CompanionResult], vres: VehicleResult | None
              ) -> dict[str, Any]:
    """What the lockstep recovery did (cpf_guidance/wire/lockstep.py, "Recovery"): frame
    datagrams sent again by the stand-ins, coordination messages sent again on request,
    those given up on, and what the test hook lost (none outside tests)."""
    links = [c.coordination_link for c in companions.values()]
    drops = dict(vres.test_drops) if vres is not None else {}
    for c in companions.values():
        drops.update(c.companion.test_drops)
    standins = vres.aircraft.values() if vres is not None else ()
    return {"retransmissions": sum(a.retransmissions for a in standins),
            "coordination_resent": sum(c.resent for c in links),
            "coordination_unrecovered": sum(c.unrecovered for c in links),
            "test_drops": dict(sorted(drops.items()))}


def companion_results(mission: Mission, logs: Path) -> dict[int, CompanionResult]:
    """aircraft id → what its companion reported at its end (companion_<id>.json); an
    aircraft without a readable one is left out (:func:`read_companion_result` says why)."""
    out = {}
    for a in mission.aircraft:
        r = read_companion_result(logs, a.id, {})
        if r is not None:
            out[a.id] = r
    return out


def companions_entry(companions: Mapping[int, CompanionResult]) -> dict[str, Any]:
    """``summary.json``'s ``session.companions``: each one's
    :meth:`~cpf_guidance.process_results.CompanionResult.session_entry` by aircraft id."""
    return {str(aid): c.session_entry() for aid, c in companions.items()}


def late_coordination(companions: Mapping[int, CompanionResult]) -> int:
    """Coordination messages that arrived after the step they were meant for."""
    return sum(c.coordination_link.late for c in companions.values())


def network_totals(companions: Mapping[int, CompanionResult]) -> dict[str, int]:
    """Coordination messages sent, lost (silenced ones counted as both) and duplicated."""
    links = [c.coordination_link for c in companions.values()]
    return {"sent": sum(c.sent + c.silenced for c in links),
            "lost": sum(c.lost + c.silenced for c in links),
            "duplicated": sum(c.duplicated for c in links)}


def _write_results(out: Path, mission: Mission, model: str, opts: SessionOptions,
                   outcome: RunOutcome, reason: str, wall_s: float,
                   codes: dict[str, int], killed: dict[str, float]) -> dict[str, Any]:

    logs = out / "logs"
    vmissing: dict[str, Any] = {}
    vres = read_vehicle_result(logs, vmissing)
    log, missing = build_team_log(mission, logs, vres)
    missing.update(vmissing)
    reported = vres.outcome if vres is not None else None
    if outcome is RunOutcome.COMPLETED and reported not in (None, RunOutcome.COMPLETED):
        outcome = reported
    if not reason and vres is not None:
        reason = vres.reason
    if outcome is RunOutcome.COMPLETED:
        outcome, reason = clock_outcome(log)
    companions = companion_results(mission, logs)
    loop = vres.loop_wall_s if vres is not None else 0.0
    frames = vres.frames if vres is not None else 0
    sim_s = frames * mission.frame_us / 1e6
    session = {
        "lockstep": not opts.realtime,
        "loop_wall_s": loop,
        "loop_cpu_s": {"vehicle": vres.loop_cpu_s if vres is not None else 0.0,
                       **{f"companion_{aid}": c.loop_cpu_s for aid, c in companions.items()}},
        "loop_real_time_factor": sim_s / loop if loop > 0 else math.nan,
        "frames": frames,
        "phases_s": dict(vres.phases_s) if vres is not None else {},
        "exit_codes": codes,
        "ports": {str(a.id): {"autopilot": a.link.autopilot_port,
                              "coordination": a.link.coordination_port}
                  for a in mission.aircraft},
        "tlogs": sorted(p.name for p in (out / "tlogs").glob("*.tlog")),
        "missing": missing,
        "vehicle": vres.to_json()["aircraft"] if vres is not None else {},
        "companions": companions_entry(companions),
        "late_coordination": late_coordination(companions),
        "killed": {k.removeprefix("companion_"): t for k, t in killed.items()},
        "signed": {"coordination": all(c.coordination_link.signed
                                       for c in companions.values()),
                   "autopilot_link": mission.security.sign_autopilot_link},
        "kernel_drops": _kernel_drops(companions, vres),
        **_recovery(companions, vres),
    }
    network = network_totals(companions)
    summary = summarize(log, model=model, transport="udp", wall_s=wall_s, outcome=outcome,
                        reason=reason, extra={"road": "autopilot", "network": network,
                                              "session": session})
    write_run_folder(out, log, summary, plots=opts.plots)
    return summary
