"""The companion process (``cpf companion``): one aircraft's guidance next to its autopilot.

The same command flies an autopilot stand-in in a ``cpf sitl`` session and a real ArduPlane
on a companion computer (README, "Drop-in companion"). It holds three things:

- an :class:`AutopilotLink`: the link to the autopilot, over UDP (``udpout://HOST:PORT``
  sends to the autopilot's port; ``udpin://HOST:PORT`` listens and answers the address the
  autopilot's messages come from), TCP (``tcp://HOST:PORT``) or a serial port
  (``serial:///dev/ttyX:BAUD``), see :mod:`cpf_guidance.wire.endpoints`. Only messages from
  the autopilot's system and component id, and from the autopilot's address (udpout: the
  URL's; udpin: the first one heard, until it has been silent for ``peer_relearn_s``), reach
  the guidance. Traffic of other systems (a GCS's command to component 0, which ArduPilot
  routes to every link) and the autopilot's messages addressed to another system are
  counted apart as ``not_for_us``: not rejects. Signed when the mission says
  ``security.sign_autopilot_link``.
- a :class:`~cpf_guidance.companion.core.CompanionCore`: the stream requests, GUIDED
  engagement, the guidance agent on its clock (``--clock``, else the mission's
  ``session.clock``: the autopilot's time_boot_ms, or UNIX time from the autopilot's GPS
  time, :mod:`cpf_guidance.companion.clock`), the commands. It never arms, takes off or
  changes mode.
- a :class:`~cpf_guidance.companion.neighbours.NeighbourLink`: coordination with each neighbour
  by explicit ``sendto`` to the address the mission gives it (``aircraft[].link``), signed
  with the mission's key when it names one (``security.key_file``), with the mission's
  coordination faults injected on receipt (``network``) and its ``silence`` faults on send.

The loop blocks in ``poll`` on the two sockets and a signal pipe. For every datagram from
the autopilot it feeds each message to the core and, when a guidance step is due, drains the
coordination inbox, steps, then sends the coordination datagrams, then one datagram of
commands (plus a 1 Hz HEARTBEAT, and in lockstep the CPF_LOCKSTEP_ACK last; see
:mod:`cpf_guidance.wire.lockstep`). The wall clock is used only for link housekeeping
(re-sending the stream requests until telemetry flows, heartbeats while it does not,
estimating the autopilot's time when it has gone silent, log flushing, the grace of a
lockstep mismatch text), never by the guidance. Every decision on what comes in
(engagement, the autopilot lost after
:data:`~cpf_guidance.companion.core.AUTOPILOT_TIMEOUT_US` of its clock, a clock going back,
news held until a step can take it) is the core's.

Three clocks, never mixed up:

- the autopilot's time (time_boot_ms · 1000, :attr:`CompanionProcess.t_us`) names a frame
  towards the autopilot (the lockstep ack and tick), paces the heartbeat and measures the
  autopilot's silence;
- the guidance time (the core's clock) runs the guidance, stamps the coordination messages
  and orders the coordination inbox;
- the session time, the autopilot's time minus the stand-in's boot time the mission gives
  (``aircraft[].standin.boot_s``, a SITL artefact: 0, i.e. the autopilot's time, next to a
  real autopilot), places the mission's fault timeline, drives the signing clock and stamps
  the logs, so that a session's run folder is in simulated time.

In lockstep, a ``CPF_LOCKSTEP_TICK`` in place of telemetry (the mission cut the autopilot
link, :mod:`cpf_guidance.wire.lockstep`) gives it the time: the core hears a frame without
telemetry (:meth:`~cpf_guidance.companion.core.CompanionCore.no_telemetry`), and the frame is
acknowledged.

Nothing received from the network can stop it: undecodable bytes, other systems' messages,
unknown senders, unsigned or replayed frames, telemetry that gives a non-finite estimate and
a clock that jumps back are counted and dropped. SIGINT/SIGTERM end it cleanly, with its
logs written; so does its parent process exiting, but only with ``exit_with_parent``
(``--exit-with-parent``, what ``cpf sitl`` asks of its children): a companion started by a
person, systemd or a script outlives its launcher. The one message that may stop it is its
autopilot stand-in saying that their lockstep settings differ
(:mod:`cpf_guidance.wire.lockstep`): exit status 2, but only if no telemetry from the
autopilot has followed within :data:`~cpf_guidance.wire.lockstep.MISMATCH_GRACE_S` of the
first such text (a genuine mismatched stand-in sends it none) and the text came again (a
genuine one answers each of the companion's datagrams). Next to a working autopilot
such a text is forged or stray: it is ignored, counted (``mismatch_texts_ignored``) and said
once on stderr.

It says on stderr (``logging``, one line each) when it starts, engages, disengages (the
autopilot left GUIDED, or was lost), rejoins, and waits for a clock or for GUIDED. With a
log folder it rewrites its status (``companion_<id>.json``, the result's fields with
``final: false``) every ``status_every_s`` of wall time, atomically, so a SIGKILL loses at
most that much; at the end it writes the result (``final: true``).
"""

from __future__ import annotations

import logging
import select
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from cpf_guidance.core.agent import Agent
from cpf_guidance.core.rejects import RejectReason
from cpf_guidance.errors import InputError
from cpf_guidance.mission.faults import FaultTimeline, network_faults
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, SigningConfig
from cpf_guidance.wire.endpoints import SerialUrl, is_stream, open_endpoint, parse_endpoint
from cpf_guidance.companion.core import (
    ONBOARD_COMPONENT_ID,
    CompanionConfig,
    CompanionCore,
    EngageState,
)
from cpf_guidance.wire.arduplane import PlaneMode
from cpf_guidance.wire.drops import Datagram, DropPlan, drop_plan_from_env
from cpf_guidance.wire.lockstep import (
    COORD_GIVE_UP_S,
    LOCKSTEP_SENT_ID,
    LOCKSTEP_TICK_ID,
    MISMATCH_GRACE_S,
    RCVBUF_BYTES,
    RESEND,
    frame_time_us,
    lockstep_ack,
    lockstep_sent,
    mismatch_from,
)
from cpf_guidance.companion.neighbours import NeighbourLink
from cpf_guidance.companion.clock import ClockMode
from cpf_guidance.wire.udp import Address, LinkUrl, Scheme, TlogWriter
from cpf_guidance.mission import Mission, build_agent_params, mission_graph, standin_boot_us
from cpf_guidance.process_results import (
    AutopilotLinkResult,
    CompanionCounts,
    CompanionResult,
    CompanionStop,
    CoordinationLinkResult,
    StopCause,
    StreamCounts,
)
from cpf_guidance.records import STATUS_COLUMNS, RecordWriter, status_row, write_json
from cpf_guidance.results import agent_totals
from cpf_guidance.runtime import JsonLines, ParentWatch, StopSignals
from cpf_guidance.wire.signing import read_key, signing_config

__all__ = [
    "AutopilotLink",
    "CompanionOptions",
    "CompanionProcess",
    "neighbour_addresses",
    "run_companion",
]

_GPI = cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_STATUSTEXT = cpfmav.MAVLINK_MSG_ID_STATUSTEXT
_Sent = cpfmav.mavlink_map[LOCKSTEP_SENT_ID]  # a decoded message's class is its id's
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CompanionOptions:
    """What ``cpf companion`` is told on its command line."""

    mission: Mission
    aircraft_id: int
    autopilot_url: str
    autopilot_system_id: int | None = None  # default: the aircraft id
    autopilot_component_id: int = 1
    lockstep: bool = False
    coordination_bind: str | None = None  # default: the mission's coordination_host
    log_dir: Path | None = None  # status records and the end-of-run result
    tlog_dir: Path | None = None  # coordination (and autopilot) .tlog
    autopilot_tlog: bool = True
    report_json: bool = False  # JSON progress lines on stdout (for cpf sitl)
    startup_retry_s: float = 2.0
    peer_relearn_s: float = 2.0  # udpin: a new autopilot address is taken after this silence
    clock: ClockMode | None = None  # the guidance's time base; None: the mission's session.clock
    exit_with_parent: bool = False  # stop when the process that started this one exits
    status_every_s: float = 2.0  # wall time between two writes of the status file (log_dir)


def neighbour_addresses(mission: Mission, aid: int) -> dict[int, Address]:
    """aircraft id → coordination address of each neighbour of ``aid`` (ports must be set)."""
    out: dict[int, Address] = {}
    missing = []
    for j in mission_graph(mission).neighbours(aid):
        link = mission.aircraft_by_id(j).link
        if link.coordination_port is None:
            missing.append(j)
        else:
            out[j] = (link.coordination_host, link.coordination_port)
    if missing:
        fields = ", ".join(mission.aircraft_field(j, "link.coordination_port") for j in missing)
        raise InputError(f"aircraft {aid}: the coordination port of its neighbour"
                         f"{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} "
                         f"is null: set {fields} in the mission (cpf sitl fills them in its "
                         f"session mission)")
    return out


class AutopilotLink:
    """The companion's MAVLink link to its autopilot (see the module docstring)."""

    def __init__(self, url: str | LinkUrl | SerialUrl, system_id: int, component_id: int,
                 autopilot_system_id: int, autopilot_component_id: int = 1,
                 tlog: TlogWriter | None = None, signing: SigningConfig | None = None,
                 peer_relearn_s: float = 2.0, drops: DropPlan | None = None) -> None:
        try:
            u = parse_endpoint(url) if isinstance(url, str) else url
        except ValueError as exc:
            raise InputError(f"--autopilot {url}: {exc}") from None
        self.url = u
        self.codec = LinkCodec(system_id, component_id, signing)
        try:
            self.sock = open_endpoint(u, rcvbuf=RCVBUF_BYTES)
        except OSError as exc:
            raise InputError(f"--autopilot {u}: cannot listen on UDP {u.address[0]}:"
                             f"{u.address[1]}: {exc.strerror or exc}") from None
        self.stream = is_stream(self.sock)  # TCP, serial: bytes, not datagrams
        self.drops = drops
        self._answer: tuple[tuple, bytes] | None = None  # lockstep: the last frame answer
        self.peer: Address | None = self.sock.default_peer
        self.learn_peer = isinstance(u, LinkUrl) and u.scheme is Scheme.UDPIN
        self.peer_relearn_s = peer_relearn_s
        self._peer_heard = 0.0  # monotonic time the peer was last heard (udpin)
        self.autopilot = (autopilot_system_id, autopilot_component_id)
        self.tlog = tlog
        self.not_for_us: Counter = Counter()  # message type → count (others' traffic)
        self.wrong_address = 0  # the autopilot's identity from another address (dropped)

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, t_us: int, msgs: Sequence[cpfmav.MAVLink_message],
             kind: Datagram | None = None) -> bool:
        """All of ``msgs`` in one datagram; False if there is no peer yet or it was dropped.
        ``kind`` names a lockstep datagram for the test hook (:mod:`~cpf_guidance.wire.drops`)
        and, for :attr:`Datagram.ACK`, keeps it for :meth:`resend_answer`."""
        if self.peer is None or not msgs:
            return False
        frames = [self.codec.encode(m) for m in msgs]
        if self.tlog is not None:
            self.tlog.write_frames(t_us, frames)
        data = b"".join(frames)
        if kind is Datagram.ACK:
            self._answer = (tuple(msgs), data)
        return self._sendto(data, kind)

    def _sendto(self, data: bytes, kind: Datagram | None) -> bool:
        assert self.peer is not None
        if kind is not None and self.drops is not None and self.drops.drop(
                kind, self.codec.system_id):
            return True  # lost on its way (the test hook)
        return self.sock.sendto(data, self.peer)

    def resend_answer(self) -> bool:
        """The last frame answer again (lockstep: the stand-in re-sent that frame): the same
        bytes, or on a signed link the same messages signed anew (a copy of a frame the
        stand-in already had would be refused as a replay). Not logged again."""
        if self._answer is None or self.peer is None:
            return False
        msgs, data = self._answer
        if self.codec.signing is not None:
            data = b"".join(self.codec.encode(m) for m in msgs)
        return self._sendto(data, Datagram.ACK)

    def receive(self, t_us: int) -> list[list[cpfmav.MAVLink_message]]:
        """The autopilot's messages of each datagram (each read of a stream) waiting now:
        from its system and component, not addressed to another system (no target,
        broadcast 0, or this companion). Each datagram is logged in one write."""
        out = []
        sysid, compid = self.autopilot
        me = self.codec.system_id
        decode = self.codec.decode_stream if self.stream else self.codec.decode_datagram
        tlog, recv = self.tlog, self.sock.recv
        while (item := recv()) is not None:
            data, addr = item
            msgs = decode(data).messages
            if tlog is not None:
                tlog.write_frames(t_us, [m.get_msgbuf() for m in msgs])
            mine = []
            for m in msgs:
                h = m.get_header()
                if h.srcSystem == sysid and h.srcComponent == compid \
                        and getattr(m, "target_system", 0) in (0, me):
                    mine.append(m)
                else:
                    self.not_for_us[m.get_type()] += 1
            if not mine:
                continue
            if addr != self.peer:
                now = time.monotonic()
                if not self.learn_peer or (self.peer is not None and
                                           now - self._peer_heard < self.peer_relearn_s):
                    self.wrong_address += len(mine)  # a forger, or a second autopilot
                    continue
                self.peer = addr
            if self.learn_peer:
                self._peer_heard = time.monotonic()
            out.append(mine)
        return out

    def rejects_by_reason(self) -> dict[str, int]:
        """What this link refused, by reason (codec rejects, the autopilot's identity from a
        wrong address); others' traffic is not refused, it is :attr:`not_for_us`."""
        return self.codec.counters.rejects_by_reason(
            ((RejectReason.WRONG_ADDRESS, self.wrong_address),))

    def close(self) -> None:
        self.sock.close()


@dataclass(frozen=True)
class MismatchText:
    """Mismatch STATUSTEXTs from the autopilot not followed by telemetry yet: whether the
    stand-in said it runs in lockstep (the first text's), when the first came (monotonic
    s), and how many have come."""

    standin_lockstep: bool
    first_s: float
    texts: int = 1


class CompanionProcess:
    """The companion's state and its loop; :func:`run_companion` builds and runs one."""

    def __init__(self, opts: CompanionOptions) -> None:
        m = opts.mission
        aid = opts.aircraft_id
        self.opts = opts
        self.aid = aid
        spec = m.aircraft_by_id(aid)
        o = m.origin
        self.agent = Agent(build_agent_params(m, aid))
        clock = opts.clock if opts.clock is not None else ClockMode(m.session.clock)
        self.cfg = CompanionConfig(aid, m.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m,
                                   autopilot_system_id=opts.autopilot_system_id,
                                   autopilot_component_id=opts.autopilot_component_id,
                                   clock=clock)
        self.boot_us = standin_boot_us(m, aid)  # autopilot time − session time (SITL)
        self.core = CompanionCore(self.agent, self.cfg)
        neighbours = neighbour_addresses(m, aid)
        bind_port = spec.link.coordination_port
        if bind_port is None:
            if neighbours:
                raise InputError(f"{m.aircraft_field(aid, 'link.coordination_port')}: not set "
                                 f"(null): this aircraft has neighbours, who send to it")
            bind_port = 0
        bind = (opts.coordination_bind or spec.link.coordination_host, bind_port)
        tl = opts.tlog_dir
        self._tlogs: list[TlogWriter] = []
        coord_tlog = self._tlog(tl / f"coord_{aid}.tlog") if tl else None
        ap_tlog = self._tlog(tl / f"companion_autopilot_{aid}.tlog") if (
            tl and opts.autopilot_tlog) else None
        sec = m.security
        self._wall0_unix_us = time.time_ns() // 1000
        self._wall0 = time.monotonic()
        self.signing_epoch = sec.signing_epoch_unix_s
        key = read_key(sec.key_file) if sec.key_file is not None else None
        if sec.sign_autopilot_link and key is None:
            raise InputError("security.sign_autopilot_link needs security.key_file")

        def signing() -> SigningConfig | None:
            return None if key is None else signing_config(
                key, self.signing_epoch, lockstep=opts.lockstep, now_unix_us=self._wall0_unix_us)

        drops = drop_plan_from_env() if opts.lockstep else None  # a test hook, off by default
        self.drops = drops
        self.autopilot = AutopilotLink(opts.autopilot_url, aid, ONBOARD_COMPONENT_ID,
                                       self.cfg.target_system, opts.autopilot_component_id,
                                       ap_tlog, signing() if sec.sign_autopilot_link else None,
                                       opts.peer_relearn_s, drops)
        try:
            self.neighbours = NeighbourLink(aid, bind, neighbours,
                                            component_id=ONBOARD_COMPONENT_ID,
                                            lockstep=opts.lockstep, tlog=coord_tlog,
                                            signing=signing(), faults=network_faults(m),
                                            drops=drops)
        except OSError as exc:
            self.autopilot.close()
            host = " (host from --coordination-bind)" if opts.coordination_bind else ""
            raise InputError(f"{m.aircraft_field(aid, 'link.coordination_port')}: cannot "
                             f"listen on UDP {bind[0]}:{bind[1]}{host}: "
                             f"{exc.strerror or exc}") from None
        self.timeline = FaultTimeline(m)
        self.ticks = 0
        self.status = None
        if opts.log_dir is not None:
            self.status = RecordWriter(opts.log_dir / f"status_{aid}.rec", STATUS_COLUMNS,
                                       {"aircraft": aid})
        self.report = JsonLines() if opts.report_json else None
        self.t_us = 0  # the autopilot's time as last seen
        self._said_state = EngageState.WAITING_TELEMETRY  # the state last said on stderr
        self._mismatch_text: MismatchText | None = None  # mismatch texts, no telemetry since
        self.mismatch_texts_ignored = 0  # mismatch texts followed by telemetry
        self._status_seq = 0
        self._next_status = 0.0  # monotonic time of the next status file write
        self.next_heartbeat_us = 0
        self.stopped_by = CompanionStop(StopCause.RUNNING)
        self._streaming = False  # telemetry has arrived since the last (re)start
        self._startup_wall: float | None = None
        self._last_gpi_wall: float | None = None
        self._last_hb_wall = 0.0
        # lockstep recovery (cpf_guidance.wire.lockstep, "Recovery")
        self._answered_us: int | None = None  # the stand-in's time of the last frame answered
        self._held = None  # (frame µs, messages, wall time): waiting for coordination
        self._held_retry = None
        self.answers_resent = 0  # frames the stand-in sent again, answered again
        self.frame_copies = 0  # copies of a frame datagram not answered (held, or older)
        self.held_frames = 0  # frames taken only once missing coordination had come
        self._loop_cpu_s = 0.0  # CPU time of the runs of the loop that have ended
        self._loop_cpu0: float | None = None  # process time at the start of the run going on

    def _tlog(self, path: Path) -> TlogWriter:
        w = TlogWriter(path)
        self._tlogs.append(w)
        return w

    # ------------------------------------------------------------------ sending
    def _session_us(self, autopilot_us: int) -> int:
        """Session time of an autopilot time (see the module: the SITL's simulated time;
        0 before the autopilot's first telemetry)."""
        return max(autopilot_us - self.boot_us, 0)

    def _signing_clock(self, autopilot_us: int) -> None:
        """Signing time stamps follow the session clock (epoch + session time), or the wall
        clock when the mission gives no epoch (next to a real autopilot)."""
        t_us = self._session_us(autopilot_us)
        if self.signing_epoch is None:
            t_us = int((time.monotonic() - self._wall0) * 1e6)
        self.autopilot.codec.advance_signing_clock(t_us)
        self.neighbours.codec.advance_signing_clock(t_us)

    def _send_coord(self, autopilot_us: int, outbound) -> int:
        """Coordination datagrams of the frame at ``autopilot_us`` (none while silenced)."""
        if not outbound:
            return 0
        t_us = self._session_us(autopilot_us)
        if self.timeline.silenced(self.aid, t_us):
            self.neighbours.silence(outbound)
            return 0
        return self.neighbours.send(t_us, outbound)

    def _send_autopilot(self, autopilot_us: int, msgs, kind: Datagram | None = None) -> bool:
        return self.autopilot.send(self._session_us(autopilot_us), msgs, kind)

    def _answer(self, autopilot_us: int, msgs: list, coord_sent: int) -> None:
        """Lockstep: the frame's answer, one datagram: ``msgs``, the coordination counts of
        the links that changed (CPF_LOCKSTEP_SENT), the ack last."""
        ts, tc = self.cfg.target_system, self.cfg.autopilot_component_id
        counts = [lockstep_sent(self.aid, dest, n, ts, tc)
                  for dest, n in self.neighbours.sent_counts_changed()]
        self._answered_us = autopilot_us
        self._send_autopilot(autopilot_us, [*msgs, *counts, lockstep_ack(
            autopilot_us, ts, tc, coord_sent=coord_sent)], Datagram.ACK)

    # ------------------------------------------------------------------ messages
    def _heartbeat(self) -> cpfmav.MAVLink_message:
        return cpfmav.MAVLink_heartbeat_message(
            cpfmav.MAV_TYPE_ONBOARD_CONTROLLER, cpfmav.MAV_AUTOPILOT_INVALID, 0, 0,
            cpfmav.MAV_STATE_ACTIVE, 3)

    def _startup(self, now: float) -> None:
        msgs = self.core.startup_messages()
        if self.opts.lockstep:
            msgs.append(lockstep_ack(0, self.cfg.target_system, self.cfg.autopilot_component_id,
                                     start=True))
        self._signing_clock(self.t_us)
        if self._send_autopilot(self.t_us, msgs, Datagram.START if self.opts.lockstep else None):
            self._startup_wall = now

    def _housekeeping(self, now: float) -> None:
        """Stream requests until telemetry flows (and again when it stops); heartbeats; a
        silent autopilot declared lost (real time only: in lockstep nothing moves without
        it)."""
        if self.autopilot.peer is None:
            return
        core = self.core
        if (not self.opts.lockstep and self._last_gpi_wall is not None
                and core.state is not EngageState.AUTOPILOT_LOST):
            # the autopilot's clock has stopped with it: extrapolate it by the wall clock
            t_us = self.t_us + int((now - self._last_gpi_wall) * 1e6)
            step = core.no_telemetry(t_us)
            if step.state is EngageState.AUTOPILOT_LOST:
                self._signing_clock(t_us)
                self._send_coord(t_us, step.to_neighbours)
                self._say_state(f"nothing heard for {now - self._last_gpi_wall:.1f} s")
        if self._streaming and not self.opts.lockstep and self._last_gpi_wall is not None \
                and now - self._last_gpi_wall > self.opts.startup_retry_s:
            self._streaming = False  # telemetry stopped: ask again (autopilot rebooted?)
        if self._streaming:
            return
        if self._startup_wall is None or now - self._startup_wall >= self.opts.startup_retry_s:
            self._startup(now)
        if not self.opts.lockstep and now - self._last_hb_wall >= 1.0:
            self._last_hb_wall = now
            self._signing_clock(self.t_us)
            self._send_autopilot(self.t_us, [self._heartbeat()])

    def _feed(self, msgs: list[cpfmav.MAVLink_message], now: float) -> int | None:
        """Feed a datagram's messages to the core; the time of a lockstep tick, if any."""
        core = self.core
        tick = None
        for m in msgs:
            mid = m.get_msgId()
            if mid == LOCKSTEP_TICK_ID:
                if self.opts.lockstep:
                    tick = int(m.time_usec)
                    if self._mismatch_text is not None:
                        self._ignore_mismatch_text()
                continue
            if mid == _STATUSTEXT:
                standin_lockstep = mismatch_from(m)
                if standin_lockstep is not None and standin_lockstep != self.opts.lockstep:
                    t = self._mismatch_text
                    self._mismatch_text = MismatchText(standin_lockstep, now) if t is None \
                        else replace(t, texts=t.texts + 1)
            if core.on_autopilot(m) and mid == _GPI:  # taken (time did not go back)
                self.t_us = core.heard_autopilot_us
                self._streaming = self._startup_wall is not None  # at the rates we asked
                self._last_gpi_wall = now
                if self._mismatch_text is not None:
                    self._ignore_mismatch_text()
        return tick

    def _ignore_mismatch_text(self) -> None:
        """Telemetry taken after mismatch texts: they were not a genuine stand-in's (it
        sends a companion of the other lockstep kind none), so they are ignored and
        counted; said once on stderr."""
        t = self._mismatch_text
        assert t is not None
        self._mismatch_text = None
        if self.mismatch_texts_ignored == 0:
            log.warning("aircraft %d: ignored a lockstep mismatch text from the autopilot's "
                        "address (it said the autopilot runs %s): telemetry followed it, so "
                        "the autopilot is talking to this companion (counted as "
                        "mismatch_texts_ignored; said once)", self.aid,
                        "in lockstep" if t.standin_lockstep else "in real time")
        self.mismatch_texts_ignored += t.texts

    def _mismatch_confirmed(self, now: float) -> bool:
        """Whether mismatch texts have had no telemetry after them for
        :data:`MISMATCH_GRACE_S` and came more than once: the stand-in's lockstep setting is
        not this companion's. A genuine stand-in answers each of the companion's datagrams
        with one (its START or stream requests, re-sent every ``startup_retry_s``, and its
        heartbeats), so it says so again within the grace; one text alone, forged or stray,
        never stops the companion, even before its autopilot has sent any telemetry."""
        t = self._mismatch_text
        return t is not None and t.texts >= 2 and now - t.first_s >= MISMATCH_GRACE_S

    def _tick(self, t_us: int) -> None:
        """Lockstep, autopilot link cut: frame ``t_us`` (the stand-in's autopilot time)
        without telemetry (see :mod:`cpf_guidance.wire.lockstep`): the core's
        :meth:`~cpf_guidance.companion.core.CompanionCore.no_telemetry`, as on the
        in-process road."""
        self.ticks += 1
        self._signing_clock(t_us)
        step = self.core.no_telemetry(t_us)
        n = self._send_coord(t_us, step.to_neighbours)
        self._say_state(f"no telemetry for {(t_us - self.t_us) / 1e6:.1f} s of its clock")
        self._answer(t_us, [], n)

    def _step(self) -> None:
        core = self.core
        t_us = core.due_t_us  # None: no guidance this frame (no time base yet)
        inbox = self.neighbours.drain(t_us) if t_us is not None else []
        step = core.poll(inbox)
        assert step is not None
        ap_us = step.autopilot_us
        if self.status is not None:
            self.status.write(status_row(self._session_us(ap_us), step.status))
        self._say_state()
        self._signing_clock(ap_us)
        n = self._send_coord(ap_us, step.to_neighbours)
        out = list(step.to_autopilot)
        if ap_us >= self.next_heartbeat_us:
            out.append(self._heartbeat())
            self.next_heartbeat_us = ap_us + 1_000_000
        if self.opts.lockstep:
            self._answer(ap_us, out, n)
        else:
            self._send_autopilot(ap_us, out)
        if self.report is not None and self.report.due():
            self.report.now(aircraft=self.aid, t_us=self._session_us(ap_us),
                            state=step.state.value, events=self.agent.coord.counters.events)

    def _say_state(self, detail: str = "") -> None:
        """One line on stderr when the engagement state has changed since the last one said:
        engaged, disengaged (out of GUIDED, autopilot lost), rejoined, waiting."""
        state, was = self.core.state, self._said_state
        if state is was:
            return
        self._said_state = state
        E = EngageState
        if state is E.ENGAGED:
            line = ("rejoined: back in GUIDED, commanding and coordinating again"
                    if was in (E.DISENGAGED, E.AUTOPILOT_LOST) else
                    "engaged: the autopilot is in GUIDED; commanding roll, airspeed and altitude")
        elif state is E.DISENGAGED:
            line = ("autopilot back, not in GUIDED: waiting for GUIDED to rejoin"
                    if was is E.AUTOPILOT_LOST else
                    f"disengaged: the autopilot left GUIDED (now {self._mode_name()}); not "
                    f"commanding, neighbours told")
        elif state is E.AUTOPILOT_LOST:
            line = "disengaged: autopilot lost" + (f" ({detail})" if detail else "") + \
                   "; not commanding, neighbours told"
        elif state is E.WAITING_CLOCK:
            line = ("waiting for a clock: clock unix, and the autopilot gives no UNIX time yet "
                    "(SYSTEM_TIME.time_unix_usec = 0: no GPS time); not flying until it comes")
        elif state is E.WAITING_GUIDED:
            line = (f"autopilot {'back' if was is E.AUTOPILOT_LOST else 'heard'} (mode "
                    f"{self._mode_name()}): waiting for GUIDED to engage")
        else:
            line = f"{state.value}"
        log.info("aircraft %d: %s", self.aid, line)

    def _mode_name(self) -> str:
        mode = self.core.autopilot_mode
        if mode is None:
            return "unknown"
        try:
            return PlaneMode(mode).name
        except ValueError:
            return f"custom_mode {mode}"

    def write_status(self, final: bool) -> None:
        """The status file (``companion_<id>.json``: :meth:`result`), atomically."""
        if self.opts.log_dir is None:
            return
        self._status_seq += 1
        write_json(self.opts.log_dir / f"companion_{self.aid}.json",
                   self.result(final).to_json())

    # ------------------------------------------------------------------ loop
    def _take(self, msgs: list, now: float) -> None:
        """One datagram from the autopilot: fed to the core, then a step or a tick."""
        tick = self._feed(msgs, now)
        if self.core.step_due:
            self._step()
        elif tick is not None:
            self._tick(tick)

    def _on_autopilot(self, msgs: list, now: float) -> None:
        """Lockstep: a frame already answered is answered again (the stand-in re-sent it),
        an older copy or one of the frame held is dropped, and a frame is taken only once
        every coordination message announced for it is here (else it is held and the
        senders are asked again). See :mod:`cpf_guidance.wire.lockstep`, "Recovery"."""
        if not self.opts.lockstep:
            self._take(msgs, now)
            return
        ft = frame_time_us(msgs)
        if ft is None:
            self._take(msgs, now)
            return
        if self._answered_us is not None and ft <= self._answered_us:
            if ft == self._answered_us and self.autopilot.resend_answer():
                self.answers_resent += 1
            else:
                self.frame_copies += 1
            return
        if self._held is not None:
            self.frame_copies += 1  # the frame held (no other can come before its answer)
            return
        nl = self.neighbours
        for m in msgs:
            if type(m) is _Sent and m.receiver == self.aid:
                nl.expect(int(m.sender), int(m.count))
        if nl.missing():
            self._held, self._held_retry = (ft, msgs, now), RESEND.start(now)
            self.held_frames += 1
            nl.request_missing()
            return
        self._take(msgs, now)

    def _take_held(self, now: float) -> None:
        """The held frame once its coordination is complete (asking again on the backoff
        schedule; after COORD_GIVE_UP_S without it, taken anyway, counted)."""
        assert self._held is not None and self._held_retry is not None
        nl = self.neighbours
        ft, msgs, since = self._held
        if nl.missing():
            if now - since < COORD_GIVE_UP_S:
                if self._held_retry.fire(now):
                    nl.request_missing()
                return
            log.warning("aircraft %d: coordination %s missing after %g s at t = %g s; going "
                        "on without", self.aid, nl.missing(), COORD_GIVE_UP_S, ft / 1e6)
            nl.give_up_missing()
        self._held = self._held_retry = None
        self._take(msgs, now)

    @property
    def loop_cpu_s(self) -> float:
        """This process's CPU time (user + system) in :meth:`run` so far (benchmarks)."""
        if self._loop_cpu0 is None:
            return self._loop_cpu_s
        return self._loop_cpu_s + time.process_time() - self._loop_cpu0

    def run(self, signals: StopSignals) -> None:
        self._loop_cpu0 = time.process_time()
        try:
            self._run(signals)
        finally:
            self._loop_cpu_s, self._loop_cpu0 = self.loop_cpu_s, None

    def _run(self, signals: StopSignals) -> None:
        parent = ParentWatch(self.opts.exit_with_parent)
        ap, nl = self.autopilot, self.neighbours
        # one poll set for the whole run, the coordination socket in it in lockstep too (a
        # neighbour may ask for messages again); the autopilot's descriptor is registered
        # anew when it changes (a TCP or serial endpoint reopened, or idle while closed)
        poller = select.poll()
        nl_fd = nl.fileno()
        poller.register(nl_fd, select.POLLIN)
        poller.register(signals.fileno(), select.POLLIN)
        ap_fd = ap.fileno()
        poller.register(ap_fd, select.POLLIN)
        while not signals.stopped:
            now = time.monotonic()
            self._housekeeping(now)
            if now >= self._next_status:
                self._next_status = now + self.opts.status_every_s
                self.write_status(final=False)
            wait_ms = 250.0 if self._held_retry is None else min(
                250.0, max(0.0, 1000.0 * (self._held_retry.due_s - now)))
            if ap.stream and ap.fileno() != ap_fd:
                poller.unregister(ap_fd)
                ap_fd = ap.fileno()
                poller.register(ap_fd, select.POLLIN)
            ready = [fd for fd, _ in poller.poll(wait_ms)]
            if signals.stopped:
                break
            if parent.orphaned():
                self.stopped_by = CompanionStop(StopCause.PARENT_DIED)
                log.info("aircraft %d: the process that started it exited "
                         "(--exit-with-parent): stopping", self.aid)
                break
            if nl_fd in ready:
                nl.poll(self._session_us(self.t_us))
            if ap_fd in ready:
                now = time.monotonic()
                for msgs in ap.receive(self._session_us(self.t_us)):
                    self._on_autopilot(msgs, now)
            if self._held is not None:
                self._take_held(time.monotonic())
            if self._mismatch_confirmed(time.monotonic()):
                self.stopped_by = CompanionStop(StopCause.LOCKSTEP_MISMATCH)
                standin_lockstep = self._mismatch_text.standin_lockstep
                log.error("aircraft %d: lockstep mismatch: the autopilot stand-in runs %s, "
                          "this companion %s (no telemetry in the %g s since it said so): %s",
                          self.aid,
                          "in lockstep" if standin_lockstep else "in real time",
                          "does not" if standin_lockstep else "is in lockstep",
                          MISMATCH_GRACE_S,
                          "start it with --lockstep (or cpf vehicle with --realtime)"
                          if standin_lockstep else
                          "start it without --lockstep (or cpf vehicle with --lockstep)")
                break
        if signals.signum is not None:
            self.stopped_by = CompanionStop(StopCause.SIGNAL, int(signals.signum))

    # ------------------------------------------------------------------ results
    def result(self, final: bool = True) -> CompanionResult:
        """The companion's status: counters, events, links (``final``: its end-of-run
        result; else a status written while it runs)."""
        totals, events = agent_totals(self.agent, self.core.session_shift_us(self.boot_us))
        c = self.core.counters
        ap, nl = self.autopilot, self.neighbours
        apc = ap.codec.counters
        return CompanionResult(
            aircraft=self.aid, t_autopilot_us=self.t_us, final=final,
            status_seq=self._status_seq, loop_cpu_s=self.loop_cpu_s, stopped_by=self.stopped_by,
            state=self.core.state.value, totals=totals, extra=self.core.report(self.boot_us),
            events=tuple(events),
            companion=CompanionCounts(
                steps=c.steps, roll_commands=c.roll_commands,
                speed_commands=c.speed_commands, altitude_commands=c.altitude_commands,
                acks={f"{cmd}:{res}": n for (cmd, res), n in sorted(c.acks.items())},
                dropped_before_engage=c.dropped_before_engage,
                clock_backwards=c.clock_backwards,
                invalid_telemetry=c.invalid_telemetry, ticks=self.ticks,
                waiting_clock=c.waiting_clock, clock_held=c.clock_held,
                answers_resent=self.answers_resent, frame_copies=self.frame_copies,
                held_frames=self.held_frames,
                mismatch_texts_ignored=self.mismatch_texts_ignored,
                test_drops=self.drops.report() if self.drops is not None else {}),
            autopilot_link=AutopilotLinkResult(
                frames_in=apc.frames_in, frames_out=apc.frames_out, rejected=apc.rejected,
                rejects=ap.rejects_by_reason(), not_for_us=dict(ap.not_for_us),
                send_errors=ap.sock.send_errors, signed=ap.codec.signing is not None,
                kernel_drops=ap.sock.kernel_drops(), rcvbuf_bytes=ap.sock.rcvbuf_bytes,
                # TCP, serial: connections made, and lost or refused
                stream=StreamCounts(ap.sock.opens, ap.sock.failures) if ap.stream else None),
            coordination_link=CoordinationLinkResult(
                sent=nl.sent, received=nl.received, late=nl.late, overflow=nl.overflow,
                rejected=nl.rejected, rejects=nl.rejects_by_reason(),
                send_errors=nl.sock.send_errors,
                address=(str(nl.local_address[0]), int(nl.local_address[1])),
                signed=nl.codec.signing is not None, silenced=nl.silenced, lost=nl.lost,
                duplicated=nl.duplicated, kernel_drops=nl.sock.kernel_drops(),
                rcvbuf_bytes=nl.sock.rcvbuf_bytes, wire_lost=nl.wire_lost,
                wire_duplicates=nl.wire_duplicates, resend_requests=nl.resend_requests,
                resent=nl.resent, unrecovered=nl.unrecovered))

    def close(self) -> None:
        if self.status is not None:
            self.status.close()
        for t in self._tlogs:
            t.close()
        self.autopilot.close()
        self.neighbours.close()


def run_companion(opts: CompanionOptions) -> int:
    """Run until stopped; write the result into ``opts.log_dir``. Returns an exit code: 0, or
    2 when the autopilot stand-in's lockstep setting is not this companion's."""
    proc = CompanionProcess(opts)  # bad input raises here, before any signal handler is set
    signals = StopSignals()
    try:
        if opts.report_json:
            JsonLines().now(aircraft=opts.aircraft_id, ready=True,
                            coordination=list(proc.neighbours.local_address))
        host, port = proc.neighbours.local_address[:2]
        log.info("aircraft %d: autopilot %s, coordination on %s:%d%s; waiting for telemetry",
                 opts.aircraft_id, proc.autopilot.url, host, port,
                 ", lockstep" if opts.lockstep else "")
        if getattr(proc.autopilot.sock, "last_error", ""):  # TCP or serial not open yet
            log.info("aircraft %d: autopilot %s: %s; retrying", opts.aircraft_id,
                     proc.autopilot.url, proc.autopilot.sock.last_error)
        proc.run(signals)
    finally:
        proc.write_status(final=True)
        proc.close()
    return 2 if proc.stopped_by.cause is StopCause.LOCKSTEP_MISMATCH else 0
