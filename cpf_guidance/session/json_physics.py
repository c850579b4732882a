"""The physics process of ``cpf sitl --autopilot arduplane --physics jsbsim``.

One OS process serves every ArduPlane SITL of the session (each started with ``--model
JSON:127.0.0.1``, :mod:`cpf_guidance.vehicles.ardupilot_json`): it steps each aircraft's
JSBSim airframe (:class:`~cpf_guidance.vehicles.json_aircraft.ServoFlownAircraft`, the
mission's airframe, environment and seeds) from its ArduPlane's servo outputs and answers
each servo packet with the state after the step.

Time is the physics': ArduPlane waits for each reply. The process advances in *rounds*:
a round is one physics step of ``dt_us`` (``1 / rate_hz``) for every aircraft, taken once
every ArduPlane has sent its servo packet for it (the first round waits for the last
ArduPlane to start, so every ArduPlane's clock is the physics clock) and once no companion
owes an acknowledgement (below). Replies go out in aircraft order.

Lockstep with the companions (and the session's pilot). Each companion's autopilot link
runs through this process (:class:`CompanionRelay`): ArduPlane's SERIAL1 is a
``udpclient`` to the relay's ArduPlane port, and the relay sends ArduPlane's datagrams on,
unchanged, to the companion's ``udpin`` port, and the companion's datagrams back to the
address ArduPlane writes from. The session's pilot link (SERIAL2) is relayed the same way,
and the pilot acknowledges its frames as a companion does: its commands (home, modes,
arming, the mission's mode changes) then land at simulated times that depend on nothing
but the telemetry. The
companion runs ``--lockstep`` (:mod:`cpf_guidance.wire.lockstep`): after each guidance step
(each new GLOBAL_POSITION_INT) it sends its commands and, last in the same datagram,
``CPF_LOCKSTEP_ACK(time_usec = that GLOBAL_POSITION_INT's time_boot_ms · 1000)``. The relay
takes the acks (and ``CPF_LOCKSTEP_SENT``) out of what it passes to ArduPlane, which does not
know them. Once a companion has acknowledged a frame (its first step), every
GLOBAL_POSITION_INT the relay hands it is owed an ack, and no round is taken while one is
owed: the world advances only when every companion has finished its frame, and its
commands are in ArduPlane's socket before ArduPlane's next step. Because a sender's
datagrams reach a loopback receiver's queue in the order they were sent, the relays are
drained after the servo sockets and before a round is decided: the telemetry ArduPlane
wrote before its servo packet is seen first. An ack owed for longer than
``ack_timeout_s`` of wall time (a companion killed) ends the wait for that companion
(counted); it then runs free.

The gate. What a companion or the pilot sends ArduPlane first (its stream requests) sets
the phase of the streams ArduPlane sends it, hence the times of every later frame. So a
relay hands ArduPlane nothing before the physics time :data:`GATE_US`, and the world does
not pass that time until every relay has had its side's ``CPF_LOCKSTEP_ACK(START)`` (sent
after its start-up requests; or ``gate_timeout_s`` of wall time has passed, counted): what
came before is delivered at the gate, in order, at the same simulated time in every run.
While it waits, a relay repeats ArduPlane's last HEARTBEAT to its side every 0.5 s (a
companion started late learns the autopilot's address from it: ArduPlane sends nothing
while the world waits).

Release. Each aircraft is held on its trimmed start state by the project's inner loops
(:class:`~cpf_guidance.vehicles.json_aircraft.ServoFlownAircraft`) until its ArduPlane's
HEARTBEAT, seen by the relay, says it is armed; from the next round on ArduPlane's outputs
fly it.

Nothing from the network stops it: a datagram on a servo port that is no servo packet is
counted by reason and ignored; a copy of a packet already pending replaces it (ArduPilot
re-sends its servos after 1 s without a reply). It prints JSON lines on stdout: ``ready``
(the relays' ArduPlane ports, once bound), ``released`` (ArduPlane armed, the aircraft is
its), ``lost`` (a flight lost: crash, stall, envelope), progress; at the end (SIGTERM,
SIGINT, its parent gone) it writes ``physics.json`` in its log folder, and all along the
truth of every aircraft at every guidance frame, ``physics_truth_<id>.rec``
(:mod:`cpf_guidance.records`).

Usage (what the session runs)::

    python -m cpf_guidance.session.json_physics MISSION --aircraft ID:INSTANCE:COMPANION_PORT
        [...] --log-dir DIR [--rate-hz 200] [--no-lockstep] [--exit-with-parent]

(``--aircraft ID:INSTANCE:COMPANION_PORT:PILOT_PORT`` relays the pilot's link too.)
"""

from __future__ import annotations

import argparse
import logging
import select
import socket
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, frame_size
from cpf_guidance.wire.lockstep import LOCKSTEP_ACK_ID, LOCKSTEP_SENT_ID, RCVBUF_BYTES, START
from cpf_guidance.mission import Mission, load_mission
from cpf_guidance.runtime import JsonLines, ParentWatch, StopSignals, log_to_stderr
from cpf_guidance.vehicles.jsbsim_team import make_jsbsim_vehicle
from cpf_guidance.records import RecordWriter, write_json
from cpf_guidance.vehicles.ardupilot_json import (
    ServoPacket,
    ServoReject,
    json_port,
    parse_servo_packet,
    sensor_json,
)
from cpf_guidance.vehicles.json_aircraft import ServoFlownAircraft

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_RATE_HZ",
    "TRUTH_COLUMNS",
    "CompanionRelay",
    "JsonPhysics",
    "PhysicsAircraft",
    "PhysicsOptions",
    "gpi_times_ms",
    "json_mission",
    "main",
    "split_frames",
]

DEFAULT_RATE_HZ = 200.0  # physics steps per second (JSBSim's rate on this road)
GATE_US = 3_000_000  # physics time at which the relays open (see the module docstring)
_GPI_ID = cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_HEARTBEAT_ID = cpfmav.MAVLINK_MSG_ID_HEARTBEAT
_ARMED = cpfmav.MAV_MODE_FLAG_SAFETY_ARMED
AUTOPILOT_COMPONENT_ID = 1
_STRIPPED = frozenset({LOCKSTEP_ACK_ID, LOCKSTEP_SENT_ID})  # ArduPlane knows none of them
TRUTH_COLUMNS = ("t_us", "released", "north_m", "east_m", "alt_m", "course_rad",
                 "groundspeed_mps", "airspeed_mps", "roll_rad", "pitch_rad", "yaw_rad",
                 "vd_mps", "throttle_norm", "aileron_norm", "elevator_norm", "rudder_norm",
                 "wind_n_mps", "wind_e_mps", "alpha_rad", "beta_rad")


# --------------------------------------------------------------------------- frames
def split_frames(data: bytes) -> list[tuple[int | None, bytes]]:
    """``data`` cut into MAVLink frames by their headers: (message id, bytes) each, in order;
    bytes that start no frame, and a frame the data ends inside of, come as (None, bytes).
    The pieces joined give ``data`` back. Never raises."""
    out: list[tuple[int | None, bytes]] = []
    i, n, junk = 0, len(data), 0
    while i < n:
        size = frame_size(data, i)
        whole = size is not None and i + size <= n and \
            ((data[i] == 0xFD and size >= 12) or (data[i] == 0xFE and size >= 8))
        if not whole:
            i += 1
            continue
        if junk < i:
            out.append((None, data[junk:i]))
        if data[i] == 0xFD:
            mid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        else:
            mid = data[i + 5]
        out.append((mid, data[i:i + size]))
        i += size
        junk = i
    if junk < n:
        out.append((None, data[junk:]))
    return out


def _payload(frame: bytes, n: int) -> bytes:
    """The first ``n`` payload bytes of a frame (MAVLink 2 drops trailing zero bytes of a
    payload, which read as zeros)."""
    head = 10 if frame[0] == 0xFD else 6
    return frame[head:head + min(n, frame[1])].ljust(n, b"\0")


def autopilot_heartbeat(data: bytes) -> bytes | None:
    """The last HEARTBEAT frame of the autopilot (component 1) in ``data``, or None."""
    out = None
    for mid, frame in split_frames(data):
        if mid == _HEARTBEAT_ID and (frame[6] if frame[0] == 0xFD else frame[4]) == \
                AUTOPILOT_COMPONENT_ID:
            out = frame
    return out


def autopilot_armed(data: bytes) -> bool | None:
    """What the last autopilot HEARTBEAT (component 1) of ``data`` says of arming: True
    armed, False disarmed, None when ``data`` holds none."""
    frame = autopilot_heartbeat(data)
    if frame is None:
        return None
    return bool(_payload(frame, 7)[6] & _ARMED)  # custom_mode u32, type, autopilot, base_mode


def gpi_times_ms(data: bytes) -> list[int]:
    """time_boot_ms of every GLOBAL_POSITION_INT frame of ``data`` (its first payload field;
    MAVLink 2 drops trailing zero bytes of a payload, which read as zeros)."""
    return [int.from_bytes(_payload(frame, 4), "little")
            for mid, frame in split_frames(data) if mid == _GPI_ID]


# --------------------------------------------------------------------------- relay
class CompanionRelay:
    """One companion's autopilot link through the physics (module docstring, "Lockstep").

    ``ap_sock`` is ArduPlane's SERIAL1 peer; ``companion_sock`` writes to the companion's
    ``udpin`` address. ``owed_us``: the time (time_boot_ms · 1000) of the newest
    GLOBAL_POSITION_INT handed to a lockstep companion and not yet acknowledged."""

    def __init__(self, aircraft_id: int, host: str, companion_port: int,
                 lockstep: bool) -> None:
        self.aircraft_id = aircraft_id
        self.ap_sock = self._socket(host)
        self.companion_sock = self._socket(host)
        self.companion_addr = (host, companion_port)
        self.ap_addr: tuple | None = None
        self.lockstep_wanted = lockstep
        self.in_lockstep = False  # the companion has acknowledged a frame
        self.owed_us: int | None = None
        self.owed_since = 0.0
        self.acked_us: int | None = None
        self.armed = False  # ArduPlane's last HEARTBEAT said armed
        self.started = False  # the other side's START came
        self.heartbeat: bytes | None = None  # ArduPlane's last HEARTBEAT frame
        self._heartbeat_sent = 0.0
        self.held: list[bytes] | None = [] if lockstep else None  # until the gate opens
        self.codec = LinkCodec(0, 0)
        self.counts: Counter = Counter()

    @staticmethod
    def _socket(host: str) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        except OSError:
            pass
        s.bind((host, 0))
        s.setblocking(False)
        return s

    @property
    def ap_port(self) -> int:
        return self.ap_sock.getsockname()[1]

    def from_autopilot(self, data: bytes, addr: tuple, now: float) -> list[int]:
        """ArduPlane's datagram: passed on; its GLOBAL_POSITION_INT times (ms)."""
        self.ap_addr = addr
        self.counts["from_autopilot"] += 1
        hb = autopilot_heartbeat(data)
        if hb is not None:
            self.heartbeat = hb
            self.armed = bool(autopilot_armed(hb))
        times = gpi_times_ms(data)
        # (a GLOBAL_POSITION_INT already acknowledged, sent again with the same time_boot,
        # is owed nothing: ArduPlane sends two in one loop when two of its streams fall due)
        if times and self.in_lockstep and max(times) * 1000 > (self.acked_us or -1):
            if self.owed_us is None:
                self.owed_since = now
            self.owed_us = max(times) * 1000
        try:
            self.companion_sock.sendto(data, self.companion_addr)
        except OSError:
            self.counts["send_errors"] += 1
        return times

    def from_companion(self, data: bytes) -> None:
        """The companion's datagram: its acks taken, the rest passed to ArduPlane."""
        self.counts["from_companion"] += 1
        keep = []
        for mid, frame in split_frames(data):
            if mid in _STRIPPED:
                if mid == LOCKSTEP_ACK_ID:
                    self._ack(frame)
                continue
            keep.append(frame)
        body = b"".join(keep)
        if not body:
            return
        if self.held is not None:
            self.held.append(body)
            return
        self._to_autopilot(body)

    def _to_autopilot(self, body: bytes) -> None:
        if self.ap_addr is None:
            self.counts["before_autopilot"] += 1
            return
        try:
            self.ap_sock.sendto(body, self.ap_addr)
        except OSError:
            self.counts["send_errors"] += 1

    def remind(self, now: float, every_s: float = 0.5) -> None:
        """At the gate, before the other side's START: ArduPlane's last HEARTBEAT again,
        every ``every_s`` of wall time (a ``udpin`` companion started late learns the
        autopilot's address from it; ArduPlane itself sends nothing while the world
        waits)."""
        if self.heartbeat is None or now - self._heartbeat_sent < every_s:
            return
        self._heartbeat_sent = now
        self.counts["gate_heartbeats"] += 1
        try:
            self.companion_sock.sendto(self.heartbeat, self.companion_addr)
        except OSError:
            self.counts["send_errors"] += 1

    def open(self) -> None:
        """The gate: what the other side sent so far goes to ArduPlane now, and from now on
        as it comes."""
        held, self.held = self.held or [], None
        for body in held:
            self._to_autopilot(body)
        self.counts["held_at_gate"] += len(held)

    def _ack(self, frame: bytes) -> None:
        for m in self.codec.decode_datagram(frame).messages:
            if m.get_msgId() != LOCKSTEP_ACK_ID:
                continue
            self.counts["acks"] += 1
            if int(m.flags) & START:
                self.started = True
                continue
            if not self.lockstep_wanted:
                continue
            t = int(m.time_usec)
            self.in_lockstep = True
            self.acked_us = t if self.acked_us is None else max(self.acked_us, t)
            if self.owed_us is not None and self.acked_us >= self.owed_us:
                self.owed_us = None

    def give_up(self) -> None:
        """Stop waiting for this companion (its ack is overdue: killed, or stuck)."""
        self.counts["ack_timeouts"] += 1
        self.in_lockstep = False
        self.owed_us = None

    def close(self) -> None:
        self.ap_sock.close()
        self.companion_sock.close()


# --------------------------------------------------------------------------- the process
@dataclass(frozen=True, slots=True)
class PhysicsAircraft:
    """One aircraft served: its id, its ArduPlane's instance (``-I``), the companion's
    autopilot port (None: no companion relayed) and the session pilot's port (None: no
    pilot relayed; else ArduPlane's SERIAL2 goes through the physics as well)."""

    aircraft_id: int
    instance: int
    companion_port: int | None = None
    pilot_port: int | None = None


@dataclass(frozen=True)
class PhysicsOptions:
    mission: Mission
    aircraft: tuple[PhysicsAircraft, ...]
    log_dir: Path
    host: str = "127.0.0.1"
    rate_hz: float = DEFAULT_RATE_HZ
    lockstep: bool = True
    ack_timeout_s: float = 5.0  # wall time a companion's ack may be overdue
    gate_timeout_s: float = 60.0  # wall time the gate waits for every START (processes start)
    exit_with_parent: bool = False


def json_mission(mission: Mission, rate_hz: float) -> Mission:
    """The mission with JSBSim stepped at ``rate_hz`` (the physics step of this road)."""
    jsb = mission.model.jsbsim.model_copy(update={"rate_hz": float(rate_hz)})
    return mission.model_copy(update={"model": mission.model.model_copy(update={"jsbsim": jsb})})


class _Served:
    """One aircraft's sockets and pending packet."""

    def __init__(self, spec: PhysicsAircraft, aircraft: ServoFlownAircraft, host: str,
                 truth: RecordWriter, relays: dict[str, CompanionRelay]) -> None:
        self.spec = spec
        self.aircraft = aircraft
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, json_port(spec.instance)))
        self.sock.setblocking(False)
        self.pending: tuple[ServoPacket, tuple] | None = None
        self.truth = truth
        self.relays = relays  # "companion" (SERIAL1), "pilot" (SERIAL2)
        self.rejects: Counter = Counter()
        self.packets = 0
        self.replaced = 0
        self.boot_offsets_us: list[int] = []  # ArduPlane's time_boot − physics time
        self.lost: str | None = None


class JsonPhysics:
    """The physics of a session (module docstring)."""

    def __init__(self, opts: PhysicsOptions) -> None:
        self.opts = opts
        mission = json_mission(opts.mission, opts.rate_hz)
        self.dt_us = int(round(1e6 / opts.rate_hz))
        if abs(self.dt_us * opts.rate_hz - 1e6) > 1e-6:
            raise ValueError(f"--rate-hz {opts.rate_hz:g}: not a whole number of µs")
        self.frame_us = mission.frame_us
        if self.frame_us % self.dt_us:
            raise ValueError(f"--rate-hz {opts.rate_hz:g}: the guidance frame "
                             f"({self.frame_us} µs) is not a whole number of steps")
        self.t_us = 0
        self.rounds = 0
        self.served: list[_Served] = []
        log_dir = Path(opts.log_dir)
        for spec in sorted(opts.aircraft, key=lambda a: a.aircraft_id):
            ac = ServoFlownAircraft(make_jsbsim_vehicle(mission, spec.aircraft_id), self.dt_us)
            truth = RecordWriter(log_dir / f"physics_truth_{spec.aircraft_id}.rec",
                                 TRUTH_COLUMNS, {"aircraft": spec.aircraft_id,
                                                 "rate_hz": opts.rate_hz})
            relays = {name: CompanionRelay(spec.aircraft_id, opts.host, port, opts.lockstep)
                      for name, port in (("companion", spec.companion_port),
                                         ("pilot", spec.pilot_port)) if port is not None}
            self.served.append(_Served(spec, ac, opts.host, truth, relays))
        self.wall0 = time.perf_counter()
        self.wall_first_round: float | None = None
        self.wait_acks_s = 0.0
        self.gate_open = not opts.lockstep
        self.gate_since: float | None = None
        self.gate_timeouts = 0

    # ------------------------------------------------------------------ input
    def _read_servos(self, s: _Served) -> None:
        while True:
            try:
                data, addr = s.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                s.rejects["socket_error"] += 1
                return
            p = parse_servo_packet(data)
            if isinstance(p, ServoReject):
                s.rejects[p.value] += 1
                continue
            s.packets += 1
            if s.pending is not None:
                s.replaced += 1
            s.pending = (p, addr)

    def _drain_relays(self, s: _Served, now: float) -> None:
        for name, r in s.relays.items():
            self._drain_relay(s, r, name == "companion", now)

    def _drain_relay(self, s: _Served, r: CompanionRelay, clock: bool, now: float) -> None:
        for sock, from_ap in ((r.ap_sock, True), (r.companion_sock, False)):
            while True:
                try:
                    data, addr = sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    r.counts["socket_errors"] += 1
                    break
                if from_ap:
                    for ms in r.from_autopilot(data, addr, now):
                        if clock:
                            s.boot_offsets_us.append(ms * 1000 - self.t_us)
                else:
                    r.from_companion(data)

    # ------------------------------------------------------------------ rounds
    def _owed(self, now: float) -> bool:
        owed = False
        for s in self.served:
            for name, r in s.relays.items():
                if r.owed_us is None:
                    continue
                if now - r.owed_since > self.opts.ack_timeout_s:
                    log.warning("aircraft %d: no lockstep ack for %g s (frame %s µs owed, "
                                "last ack %s µs, physics time %d µs); not waiting for its %s "
                                "any more", s.spec.aircraft_id, self.opts.ack_timeout_s,
                                r.owed_us, r.acked_us, self.t_us, name)
                    r.give_up()
                    continue
                owed = True
        return owed

    def _gate(self, now: float) -> bool:
        """True while the world must wait at the gate (module docstring)."""
        if self.gate_open or self.t_us < GATE_US:
            return False
        relays = [r for s in self.served for r in s.relays.values()]
        if self.gate_since is None:
            self.gate_since = now
        if not all(r.started for r in relays):
            if now - self.gate_since <= self.opts.gate_timeout_s:
                for r in relays:
                    if not r.started:
                        r.remind(now)
                return True
            self.gate_timeouts += 1
            log.warning("no START from every relayed link in %g s; opening the gate",
                        self.opts.gate_timeout_s)
        for r in relays:
            r.open()
        self.gate_open = True
        return False

    def _round(self, report: JsonLines) -> None:
        if self.wall_first_round is None:
            self.wall_first_round = time.perf_counter()
        for s in self.served:
            assert s.pending is not None
            packet, addr = s.pending
            s.pending = None
            ac = s.aircraft
            if not ac.released and any(r.armed for r in s.relays.values()):
                ac.release()
                report.now(released={"aircraft": s.spec.aircraft_id, "t_us": ac.released_t_us})
            ac.step(packet)
            outcome = ac.vehicle.outcome()
            if outcome is not None and s.lost is None:
                s.lost = outcome
                report.now(lost={"aircraft": s.spec.aircraft_id, "outcome": outcome,
                                 "detail": ac.vehicle.outcome_detail(), "t_us": ac.t_us})
            try:
                s.sock.sendto(sensor_json(ac.reply()), addr)
            except ValueError:  # non-finite: the flight is lost, ArduPlane gets nothing
                s.rejects["non_finite_state"] += 1
            except OSError:
                s.rejects["send_error"] += 1
        self.t_us += self.dt_us
        self.rounds += 1
        if self.t_us % self.frame_us == 0:
            for s in self.served:
                self._record(s)
            report.maybe(t_s=self.t_us / 1e6,
                         released=[s.spec.aircraft_id for s in self.served
                                   if s.aircraft.released])

    def _record(self, s: _Served) -> None:
        ac = s.aircraft
        st = ac.vehicle.state
        s.truth.write((self.t_us, 1.0 if ac.released else 0.0, st.north_m, st.east_m,
                       st.alt_m, st.course_rad, st.groundspeed_mps, st.airspeed_mps,
                       st.roll_rad, st.pitch_rad, st.yaw_rad, st.vd_mps, st.throttle_norm,
                       st.aileron_norm, st.elevator_norm, st.rudder_norm, st.wind_n_mps,
                       st.wind_e_mps, st.alpha_rad, st.beta_rad))

    def run(self, signals: StopSignals, report: JsonLines) -> None:
        parent = ParentWatch(self.opts.exit_with_parent)
        def ports(name: str) -> dict[str, int]:
            return {str(s.spec.aircraft_id): s.relays[name].ap_port
                    for s in self.served if name in s.relays}
        report.now(ready={"serial1_ports": ports("companion"), "serial2_ports": ports("pilot"),
                          "servo_ports": {str(s.spec.aircraft_id): json_port(s.spec.instance)
                                          for s in self.served},
                          "dt_us": self.dt_us})
        watch = [signals]
        for s in self.served:
            watch.append(s.sock)
            for r in s.relays.values():
                watch += [r.ap_sock, r.companion_sock]
        waiting_since: float | None = None
        while not signals.stopped and not parent.orphaned():
            ready, _, _ = select.select(watch, [], [], 0.25)
            if signals.stopped:
                break
            now = time.monotonic()
            for s in self.served:
                self._read_servos(s)
            for s in self.served:
                self._drain_relays(s, now)
            if any(s.pending is None for s in self.served):
                continue
            if self._gate(now) or self._owed(now):
                if waiting_since is None:
                    waiting_since = now
                continue
            if waiting_since is not None:
                self.wait_acks_s += now - waiting_since
                waiting_since = None
            self._round(report)

    def result(self) -> dict:
        wall = time.perf_counter() - (self.wall_first_round or self.wall0)
        sim_s = self.t_us / 1e6
        out: dict = {"t_us": self.t_us, "rounds": self.rounds, "dt_us": self.dt_us,
                     "rate_hz": self.opts.rate_hz, "wall_s": wall,
                     "speed": sim_s / wall if wall > 0 else None,
                     "waiting_for_acks_s": self.wait_acks_s, "gate_timeouts": self.gate_timeouts,
                     "aircraft": {}}
        for s in self.served:
            offs = sorted(s.boot_offsets_us)
            d = {"packets": s.packets, "replaced": s.replaced, "rejects": dict(s.rejects),
                 "released_t_us": s.aircraft.released_t_us, "lost": s.lost,
                 "lost_detail": s.aircraft.vehicle.outcome_detail(),
                 "boot_offset_us": ({"min": offs[0], "median": offs[len(offs) // 2],
                                     "max": offs[-1]} if offs else None)}
            for name, r in s.relays.items():
                d[f"{name}_relay"] = dict(r.counts)
            out["aircraft"][str(s.spec.aircraft_id)] = d
        return out

    def close(self) -> None:
        for s in self.served:
            s.truth.close()
            s.sock.close()
            for r in s.relays.values():
                r.close()


# --------------------------------------------------------------------------- command line
def _aircraft_arg(text: str) -> PhysicsAircraft:
    parts = text.split(":")
    try:
        if len(parts) == 2:
            return PhysicsAircraft(int(parts[0]), int(parts[1]))
        if len(parts) in (3, 4):
            return PhysicsAircraft(*(int(p) for p in parts))
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(
        f"{text!r}: expected ID:INSTANCE[:COMPANION_PORT[:PILOT_PORT]]")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cpf_guidance.session.json_physics",
                                 description="JSBSim physics for ArduPilot's JSON SITL backend")
    ap.add_argument("mission")
    ap.add_argument("--aircraft", type=_aircraft_arg, action="append", required=True)
    ap.add_argument("--log-dir", type=Path, required=True)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--rate-hz", type=float, default=DEFAULT_RATE_HZ)
    ap.add_argument("--no-lockstep", action="store_true")
    ap.add_argument("--ack-timeout-s", type=float, default=5.0)
    ap.add_argument("--exit-with-parent", action="store_true")
    args = ap.parse_args(argv)
    log_to_stderr(__name__, "json physics: ")
    try:
        mission = load_mission(args.mission)
        opts = PhysicsOptions(mission, tuple(args.aircraft), args.log_dir, host=args.host,
                              rate_hz=args.rate_hz, lockstep=not args.no_lockstep,
                              ack_timeout_s=args.ack_timeout_s,
                              exit_with_parent=args.exit_with_parent)
        physics = JsonPhysics(opts)
    except (ValueError, OSError, RuntimeError) as exc:
        log.error("%s", exc)
        return 2
    signals = StopSignals()
    try:
        physics.run(signals, JsonLines())
    finally:
        signals.restore()
        write_json(args.log_dir / "physics.json", physics.result())
        physics.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
