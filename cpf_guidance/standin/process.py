"""The autopilot stand-ins' process (``cpf vehicle``): simulated aircraft behind MAVLink/UDP.

One process hosts the stand-ins of the aircraft it is given (default: all of the mission),
each a :class:`~cpf_guidance.standin.aircraft.StandIn` (vehicle, autopilot estimation errors,
ArduPlane-like endpoint) with its own UDP socket on ``aircraft[].link.autopilot_port`` and
its own system id (the aircraft id). What happens in a frame is the sans-IO
:class:`~cpf_guidance.standin.world.StandInWorld`'s, the same world ``cpf simulate`` flies on
its autopilot road; this process only moves it to and from bytes: sockets, the codec and
signing, tlogs, mirrors, addresses, the lockstep waits and resends, signals. Vehicles come from
:data:`~cpf_guidance.vehicles.teams.VEHICLE_FACTORIES` (unicycle, JSBSim), whatever they are.

Who is talked to, per aircraft:
- the companion: the address its messages (system id = the aircraft id, any component but
  the autopilot's) come from; only its commands are obeyed (the endpoint's rule). The
  address is pinned: in lockstep by the companion's START datagram, for the whole session;
  in real time by the first datagram, until it has been silent for ``relearn_s`` (a
  restarted companion). The companion's identity from any other address is counted
  (``wrong_address``) and dropped. With ``security.sign_autopilot_link`` the link is signed
  and unsigned, wrongly signed or replayed frames are rejected by the codec;
- mirrors: fixed outputs given with ``--gcs URL`` (like ArduPilot's ``--out``/SERIALn UDP
  client), and any other peer that sends this port a HEARTBEAT (like ArduPilot answering a
  GCS). They get the same datagrams as the companion; what they send is counted, never
  obeyed, and never changes a lockstep run.

Lockstep (:mod:`cpf_guidance.wire.lockstep`): wait for every companion's START, hand each
start-up batch to its endpoint at t = 0, then per frame: telemetry out, wait for every ack,
apply the commands, log, advance. A frame is simulated time t_k here (logs, faults, tlogs);
towards a companion it is named by the stand-in's own clock, t_k plus its boot time
(``aircraft[].standin.boot_s``, 0 by default): its time_boot_ms, what the companion acks
and what a tick carries, never the companion's guidance clock. Real time: at each frame tick of the wall clock, apply
what arrived since the last tick (holding the last command, so the 3 s lapse to loiter
works as on ArduPlane), send replies and the telemetry due, advance the physics to the next
tick, sleep until it.

In a real-time session the clock starts once every companion has sent something
(``--wait-companions``); alone, ``cpf vehicle --realtime`` starts at once, as an autopilot.
A datagram with the companion's identity that shows the other lockstep setting (a lockstep
stand-in's companion without acks before its START, a real-time one's with them) is answered
with a mismatch text and dropped; the run ends (outcome ``lockstep_mismatch``, exit status 2;
:mod:`cpf_guidance.wire.lockstep`) only if :data:`MISMATCH_GRACE_S` later nothing has come
from the companion to clear it (in lockstep its START, in real time a datagram of this
kind): one forged or stray datagram does not end a run. The process watches the one that
started it only with ``exit_with_parent`` (``cpf sitl`` asks it).

The mission's fault timeline (:class:`~cpf_guidance.mission.faults.FaultTimeline`), as the
world applies it (:mod:`cpf_guidance.wire.lockstep` has the protocol):
- a pilot: ``leave_guided`` switches an aircraft's mode at the first frame at or after its
  time, before its telemetry;
- ``kill_companion``: from that frame on the companion is sent nothing and waited for no
  more; the stand-in flies on without commands (loiter 3 s later); the kill is reported on
  stdout (``{"kill": id}``) for the session, which stops the process;
- ``autopilot_link_cut``: for the span the companion's traffic is dropped both ways; in
  lockstep it gets a ``CPF_LOCKSTEP_TICK`` per frame instead of telemetry (the world's
  :attr:`~cpf_guidance.standin.world.Delivery.TICK`), and its ack (with nothing else) is
  still waited for; in real time it gets nothing.
Mirrors (a GCS) still get every aircraft's telemetry.
"""

from __future__ import annotations

import logging
import select
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from cpf_guidance.core.rejects import RejectReason
from cpf_guidance.core.types import seconds
from cpf_guidance.errors import InputError
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.wire.drops import Datagram, DropPlan, drop_plan_from_env
from cpf_guidance.wire.lockstep import (
    LOCKSTEP_SENT_ID,
    MISMATCH_GRACE_S,
    RCVBUF_BYTES,
    RESEND,
    START,
    Retry,
    is_lockstep_ack,
    lockstep_sent,
    lockstep_tick,
    mismatch_text,
)
from cpf_guidance.wire.udp import (
    Address,
    DatagramSocket,
    TlogWriter,
    find_free_udp_ports,
    parse_url,
)
from cpf_guidance.mission import Mission
from cpf_guidance.results import RunOutcome
from cpf_guidance.process_results import StandInLinkResult, VehicleResult
from cpf_guidance.records import RecordWriter, write_json
from cpf_guidance.runtime import JsonLines, ParentWatch, StopSignals
from cpf_guidance.wire.signing import read_key, signing_config
from cpf_guidance.standin.aircraft import StandIn, build_standin
from cpf_guidance.standin.world import Delivery, FrameOut, LinkState, LogRow, StandInWorld
from cpf_guidance.vehicles.teams import VEHICLE_FACTORIES

__all__ = ["MISMATCH_GRACE_S", "VehicleOptions", "VehicleProcess", "run_vehicle"]

_MAX_LEARNED_PEERS = 4
log = logging.getLogger(__name__)
#: Where a lockstep frame's wall time goes (vehicle.json ``phases_s``).
PHASES = ("telemetry_encode", "send", "wait_companions", "commands", "log_advance")


@dataclass(frozen=True)
class VehicleOptions:
    mission: Mission
    model: str
    aircraft: tuple[int, ...] = ()  # empty: all
    lockstep: bool = True
    host: str = "127.0.0.1"
    gcs: tuple[str, ...] = ()  # udpout URLs every aircraft also streams to
    log_dir: Path | None = None
    tlog_dir: Path | None = None
    report_json: bool = False
    start_timeout_s: float = 60.0
    lockstep_timeout_s: float = 10.0
    wait_for_companions: bool = False  # real time: start the clock once each has spoken
    relearn_s: float = 2.0  # real time: a new companion address after this much silence
    exit_with_parent: bool = False  # stop when the process that started this one exits


@dataclass
class Hosted:
    """One aircraft's MAVLink face (its stand-in lives in the :class:`StandInWorld`)."""

    aid: int
    standin: StandIn
    sock: DatagramSocket
    codec: LinkCodec
    mirrors: list[Address]
    tlog: TlogWriter | None = None
    companion: Address | None = None
    start_batch: list = field(default_factory=list)  # lockstep: the START datagram's body
    started: bool = False
    acked_us: int = -1
    from_others: Counter = field(default_factory=Counter)
    start_retries: int = 0
    stale_acks: int = 0
    companion_heard: float = 0.0  # monotonic time of the companion's last datagram
    companion_datagrams: int = 0  # datagrams taken from the companion (of this lockstep kind)
    wrong_address: int = 0  # the companion's identity from another address
    before_start: int = 0  # lockstep: the companion's identity before its START
    other_kind: int = 0  # the companion's identity of the other lockstep kind (answered)
    ticks: int = 0  # lockstep: CPF_LOCKSTEP_TICK sent in place of telemetry (link cut)
    # lockstep recovery (cpf_guidance.wire.lockstep, "Recovery")
    frame: tuple[list, bytes, Datagram] | None = None  # this frame's datagram to the companion
    retry: Retry | None = None  # when to send it again, the ack still missing
    retransmissions: int = 0
    duplicate_answers: int = 0  # copies of an answer already taken (dropped)
    announced: dict[int, int] = field(default_factory=dict)  # sender → count passed on

    def fileno(self) -> int:
        return self.sock.fileno()

    def rejects_by_reason(self) -> dict[str, int]:
        """What this stand-in's link refused, by reason: the codec's rejects, other
        systems' messages (heartbeats aside: a GCS saying hello is streamed to), the
        companion's identity from a wrong address, before its start or of the other
        lockstep kind."""
        others = sum(n for k, n in self.from_others.items() if k != "HEARTBEAT")
        return self.codec.counters.rejects_by_reason(
            ((RejectReason.NOT_COMPANION, others), (RejectReason.WRONG_ADDRESS, self.wrong_address),
             (RejectReason.BEFORE_START, self.before_start),
             (RejectReason.OTHER_LOCKSTEP_KIND, self.other_kind)))


@dataclass(frozen=True)
class MismatchSign:
    """A datagram with an aircraft's companion identity of the other lockstep kind: where it
    came from, when (monotonic s), and how many datagrams the companion had sent then
    (:attr:`Hosted.companion_datagrams`). Mismatched unless cleared within
    :data:`MISMATCH_GRACE_S`."""

    addr: Address
    since_s: float
    companion_datagrams: int


def _started(h: Hosted, sign: MismatchSign) -> bool:
    """Lockstep: a sign is cleared by the companion's START (the stand-in took it)."""
    return h.started


def _talked_since(h: Hosted, sign: MismatchSign) -> bool:
    """Real time: a sign is cleared by a datagram without an ack from the companion since."""
    return h.companion_datagrams > sign.companion_datagrams


class VehicleProcess:
    """The MAVLink faces of one ``cpf vehicle`` process's :class:`StandInWorld` (see the
    module docstring)."""

    def __init__(self, opts: VehicleOptions) -> None:
        m = opts.mission
        self.opts = opts
        ids = tuple(sorted(opts.aircraft or m.ids))
        unknown = sorted(set(ids) - set(m.ids))
        if unknown:
            raise InputError(f"--aircraft {', '.join(map(str, unknown))}: no aircraft with "
                             f"that id in the mission (its aircraft: "
                             f"{', '.join(map(str, m.ids))})")
        missing = [i for i in ids if m.aircraft_by_id(i).link.autopilot_port is None]
        if missing:
            free = find_free_udp_ports(len(missing), opts.host)
            sets = " ".join(f"--set '{m.aircraft_field(i, 'link.autopilot_port')}={p}'"
                            for i, p in zip(missing, free))
            raise InputError(f"aircraft {', '.join(map(str, missing))}: link.autopilot_port is "
                             f"null in the mission: set it there or with {sets} (free now); "
                             f"cpf sitl picks free ports by itself")
        sub = m if ids == tuple(sorted(m.ids)) else m.model_copy(
            update={"aircraft": [a for a in m.aircraft if a.id in ids]})
        vehicles = VEHICLE_FACTORIES[opts.model](sub)
        mirrors = [parse_url(u) for u in opts.gcs]
        for u in mirrors:
            if u.scheme.value != "udpout":
                raise InputError(f"--gcs {u}: a GCS output is a udpout URL")
        sec = m.security
        self.signing_epoch = sec.signing_epoch_unix_s
        self._wall0 = time.monotonic()
        wall0_unix_us = time.time_ns() // 1000
        key = None
        if sec.sign_autopilot_link:
            if sec.key_file is None:
                raise ValueError("security.sign_autopilot_link needs security.key_file")
            key = read_key(sec.key_file)
        self.hosted: dict[int, Hosted] = {}
        standins: dict[int, StandIn] = {}
        for aid in ids:
            port = m.aircraft_by_id(aid).link.autopilot_port
            try:
                sock = DatagramSocket.bind((opts.host, port), rcvbuf=RCVBUF_BYTES)
            except OSError as exc:
                for h in self.hosted.values():
                    h.sock.close()
                raise InputError(f"{m.aircraft_field(aid, 'link.autopilot_port')}: cannot listen "
                                 f"on UDP {opts.host}:{port}: {exc.strerror or exc}") from None
            tlog = TlogWriter(opts.tlog_dir / f"autopilot_{aid}.tlog") if opts.tlog_dir else None
            signing = None if key is None else signing_config(
                key, self.signing_epoch, lockstep=opts.lockstep, now_unix_us=wall0_unix_us)
            standins[aid] = build_standin(m, aid, vehicles[aid])
            self.hosted[aid] = Hosted(aid, standins[aid], sock, LinkCodec(aid, 1, signing),
                                      [u.address for u in mirrors], tlog)
        self.world = StandInWorld(m, standins)
        self.frame_us = self.world.frame_us
        self.n_frames = self.world.n_frames
        self.drops: DropPlan | None = drop_plan_from_env() if opts.lockstep else None  # tests
        # receiver → sender → coordination messages sent so far (from the senders' acks)
        self.link_counts: dict[int, dict[int, int]] = {}
        self._kills: list[tuple[int, int]] = []  # (aircraft, t_us) not reported yet
        self.truth_rec: dict = {}
        self._truth_keys: dict[int, tuple[str, ...]] = {}  # truth columns of truth_rec[aid]
        self.outcome, self.reason = RunOutcome.COMPLETED, ""
        self.mismatched: set[int] = set()  # aircraft whose companion's lockstep is not ours
        # aircraft that heard a datagram of the other kind, not cleared yet (first sign)
        self._unconfirmed: dict[int, MismatchSign] = {}
        self._cleared = _started if opts.lockstep else _talked_since
        self.loop_wall_s = 0.0
        self.loop_cpu_s = 0.0  # this process's CPU time in its loop (benchmarks)
        self.phases_s = [0.0] * len(PHASES)  # lockstep: wall time per phase of the frames
        self.overruns = 0
        self._parent = ParentWatch(opts.exit_with_parent)
        self._by_fd = {h.fileno(): h for h in self.hosted.values()}
        self._poll: tuple[int, select.poll] | None = None  # (signals' fd, the poll set)

    # ------------------------------------------------------------------ I/O
    def _transmit(self, h: Hosted, datagrams: tuple[bytes, bytes]) -> None:
        to_companion, to_mirrors = datagrams
        if h.companion is not None and to_companion:
            self._to_companion(h, to_companion)
        if to_mirrors:
            for addr in h.mirrors:
                h.sock.sendto(to_mirrors, addr)

    def _to_companion(self, h: Hosted, data: bytes) -> None:
        assert h.companion is not None
        if self.drops is not None and h.frame is not None and self.drops.drop(h.frame[2], h.aid):
            return  # lost on its way (the test hook)
        h.sock.sendto(data, h.companion)

    def _resend_frame(self, h: Hosted) -> None:
        """The frame's datagram to a companion whose ack is late, again: the same bytes, or
        on a signed link the same messages signed anew (not logged again)."""
        if h.frame is None or h.companion is None:
            return
        msgs, data, _ = h.frame
        if h.codec.signing is not None:
            data = b"".join(h.codec.encode(m) for m in msgs)
        h.retransmissions += 1
        self._to_companion(h, data)

    def _link_counts(self, h: Hosted) -> list:
        """CPF_LOCKSTEP_SENT for ``h``'s companion: each neighbour's count of coordination
        messages sent to it that changed since its last frame datagram."""
        counts = self.link_counts.get(h.aid)
        if not counts:
            return []
        out = []
        for sender, n in sorted(counts.items()):
            if h.announced.get(sender) != n:
                h.announced[sender] = n
                out.append(lockstep_sent(sender, h.aid, n, h.aid))
        return out

    def _take_counts(self, h: Hosted, body: list) -> list:
        """The answer's commands, its CPF_LOCKSTEP_SENT (its own links only) taken out."""
        if not any(m.get_msgId() == LOCKSTEP_SENT_ID for m in body):
            return body
        for m in body:
            if (m.get_msgId() == LOCKSTEP_SENT_ID and m.sender == h.aid
                    and m.receiver in self.hosted and m.receiver != h.aid):
                self.link_counts.setdefault(int(m.receiver), {})[h.aid] = int(m.count)
        return [m for m in body if m.get_msgId() != LOCKSTEP_SENT_ID]

    def _receive(self, h: Hosted, t_us: int) -> None:
        """Sort what waits on ``h``'s socket: companion messages, acks, other peers.

        Lockstep works per datagram: one that ends with a START ack is the start-up batch
        (taken once; a retry is dropped), one that ends with the ack of the current frame
        holds that frame's commands (and its links' coordination counts); a copy of an
        answer already taken (this frame's or the last one's) is dropped and not logged
        again, one with another stale ack is dropped. A datagram without a lockstep ack (a
        companion that is not in lockstep) is taken as it comes.
        """
        aid = h.aid
        lockstep = self.opts.lockstep
        tlog = h.tlog
        while (item := h.sock.recv()) is not None:
            data, addr = item
            msgs = h.codec.decode_datagram(data).messages
            if tlog is not None and not (lockstep and self._is_copy(h, msgs, addr, t_us)):
                tlog.write_frames(max(t_us, 0), [m.get_msgbuf() for m in msgs])
            mine = []
            for m in msgs:
                if m.get_srcSystem() != aid or m.get_srcComponent() == 1:
                    h.from_others[m.get_type()] += 1
                    if (m.get_msgId() == cpfmav.MAVLINK_MSG_ID_HEARTBEAT and addr not in h.mirrors
                            and addr != h.companion and len(h.mirrors) < _MAX_LEARNED_PEERS):
                        h.mirrors.append(addr)  # a GCS said hello: stream to it too
                    continue
                mine.append(m)
            if not mine:
                continue
            last = mine[-1]
            if self._mismatch(h, addr, mine):
                continue
            if addr != h.companion:
                if h.companion is not None and (
                        lockstep or time.monotonic() - h.companion_heard < self.opts.relearn_s):
                    h.wrong_address += len(mine)  # a forger (or a second companion)
                    continue
                if lockstep and not (is_lockstep_ack(last) and last.flags & START):
                    h.before_start += len(mine)
                    continue
                h.companion = addr
            h.companion_heard = time.monotonic()
            h.companion_datagrams += 1
            if not is_lockstep_ack(last):
                self.world.frame_in(aid, mine)
                continue
            body = mine[:-1]  # lockstep only: _mismatch dropped a real-time one with an ack
            if last.flags & START:
                if h.started:
                    h.start_retries += 1
                else:
                    h.started = True
                    h.start_batch = body
            elif last.time_usec == h.standin.autopilot_us(t_us) and h.acked_us != t_us:
                h.acked_us = t_us  # the ack names the frame by the stand-in's own clock
                self.world.frame_in(aid, self._take_counts(h, body))
            elif self._is_copy(h, mine, addr, t_us):
                h.duplicate_answers += 1
            else:
                h.stale_acks += 1

    def _is_copy(self, h: Hosted, msgs, addr: Address, t_us: int) -> bool:
        """A datagram from the companion repeating what was taken already: a START once
        started, the answer of this frame once acknowledged or of the frame before."""
        if not msgs or addr != h.companion or not is_lockstep_ack(msgs[-1]):
            return False
        last = msgs[-1]
        if last.flags & START:
            return h.started
        ap = h.standin.autopilot_us
        return (last.time_usec == ap(t_us) and h.acked_us == t_us) or (
            t_us >= self.frame_us and last.time_usec == ap(t_us - self.frame_us))

    def _mismatch(self, h: Hosted, addr: Address, mine: list) -> bool:
        """True (the datagram is dropped) if the companion's datagram is of the other
        lockstep kind: in lockstep, one without any CPF_LOCKSTEP_ACK before the START; in
        real time, one with an ack. The sender is told (a STATUSTEXT, see
        :mod:`cpf_guidance.wire.lockstep`), and the first such datagram not cleared yet is
        noted: the run ends (outcome LOCKSTEP_MISMATCH, stderr says why) only if nothing
        clears it within :data:`MISMATCH_GRACE_S` (:meth:`_confirm_mismatch`). Anyone can
        send the companion's identity (a forger, a stray), and one datagram must not end a
        run its companion is starting or flying."""
        lockstep = self.opts.lockstep
        acked = any(is_lockstep_ack(m) for m in mine)
        wrong = (not acked and not h.started) if lockstep else acked
        if not wrong:
            return False
        h.other_kind += len(mine)
        h.sock.sendto(h.codec.encode(mismatch_text(lockstep)), addr)
        if h.aid not in self._unconfirmed:
            self._unconfirmed[h.aid] = MismatchSign(addr, time.monotonic(), h.companion_datagrams)
        return True

    def _confirm_mismatch(self) -> bool:
        """Each aircraft's sign of a mismatch is dropped once cleared (lockstep: the
        companion's START; real time: a datagram of this kind from the companion since),
        and makes the aircraft mismatched if still not cleared :data:`MISMATCH_GRACE_S`
        after it. True if the run ends (an aircraft is mismatched)."""
        if self._unconfirmed:
            now = time.monotonic()
            for aid, sign in list(self._unconfirmed.items()):
                if self._cleared(self.hosted[aid], sign):
                    del self._unconfirmed[aid]
                elif now - sign.since_s >= MISMATCH_GRACE_S:
                    del self._unconfirmed[aid]
                    self._mismatched(aid, sign.addr)
        return bool(self.mismatched)

    def _mismatched(self, aid: int, addr: Address) -> None:
        """The run ends: aircraft ``aid``'s companion at ``addr`` is not of this vehicle's
        lockstep kind."""
        lockstep = self.opts.lockstep
        if aid not in self.mismatched:
            self.mismatched.add(aid)
            fix = ("start it with --lockstep, or run cpf vehicle --realtime" if lockstep else
                   "start it without --lockstep, or run cpf vehicle --lockstep")
            why = ("this vehicle runs in lockstep, the companion at {} does not (its "
                   "datagrams carry no CPF_LOCKSTEP_ACK)" if lockstep else
                   "this vehicle runs in real time, the companion at {} is in lockstep (it "
                   "sends CPF_LOCKSTEP_ACK)").format(f"{addr[0]}:{addr[1]}")
            log.error("aircraft %d: lockstep mismatch: %s: %s", aid, why, fix)
        self.outcome = RunOutcome.LOCKSTEP_MISMATCH
        self.reason = f"aircraft {sorted(self.mismatched)}: the companion's lockstep is not " \
                      f"the vehicle's ({'lockstep' if lockstep else 'real time'})"

    def _wait(self, signals: StopSignals, done, timeout_s: float, t_us: int,
              what: str, waited: list[Hosted] | None = None, resend: bool = False,
              taken=None) -> bool:
        """Receive until ``done()``; False (outcome set) on a signal, orphaning or timeout.
        ``resend``: the frame's datagram goes again to each companion whose ack is late,
        on its :attr:`Hosted.retry` schedule. ``taken(h)``: called after each receive on
        ``h`` (the lockstep loop flies on the aircraft whose answer is in)."""
        parent = self._parent
        now = time.monotonic()
        deadline = now + timeout_s
        socks = list(self.hosted.values()) if waited is None else waited
        by_fd = self._by_fd
        poll = self._poll_of(signals)
        if resend:
            for h in socks:
                h.retry = RESEND.start(now)
        while not done():
            now = time.monotonic()
            left = deadline - now
            if left <= 0:
                late = [h for h in socks if not self._is_done(h, t_us)]
                self.outcome = RunOutcome.TIMEOUT
                self.reason = (f"aircraft {[h.aid for h in late]}: no {what} within "
                               f"{timeout_s:g} s{self._silence_hint(late) if t_us < 0 else ''}")
                return False
            wait_s = min(left, 0.25)
            if resend:
                for h in socks:
                    if h.retry is not None and not self._is_done(h, t_us):
                        if h.retry.fire(now):
                            self._resend_frame(h)
                        wait_s = min(wait_s, h.retry.due_s - now)
            ready = poll(max(wait_s, 0.0) * 1000.0)
            if signals.stopped or parent.orphaned():
                self.outcome = RunOutcome.INTERRUPTED
                self.reason = "stopped by a signal" if signals.stopped else "parent died"
                return False
            for fd, _ in ready:
                h = by_fd.get(fd)
                if h is not None:
                    self._receive(h, t_us)
                    if taken is not None:
                        taken(h)
            if self._confirm_mismatch():
                return False
        return True

    @staticmethod
    def _silence_hint(late: list[Hosted]) -> str:
        """What a start that timed out with nothing at all on a port means: the companion is
        not talking to it. A companion speaks to its autopilot first (cpf companion
        ``--autopilot udpout://`` this port); one given ``udpin://`` waits to be spoken to,
        as next to a real ArduPlane, and a stand-in speaks only once spoken to."""
        silent = [h for h in late if h.codec.counters.datagrams_in == 0]
        if not silent:
            return ""
        where = ", ".join(f"{a[0]}:{a[1]}" for a in (h.sock.local_address for h in silent))
        url = "udpout://{}:{}".format(*silent[0].sock.local_address)
        return (f"; nothing at all reached aircraft {[h.aid for h in silent]} (UDP {where}): "
                f"its companion must speak first, with --autopilot {url} (one on udpin:// "
                f"waits for the stand-in, which waits for it)")

    def _poll_of(self, signals: StopSignals):
        """``poll(timeout_ms)`` of every aircraft's socket and ``signals``, registered once
        (again if ``signals`` is another): what the waits block in."""
        if self._poll is None or self._poll[0] != signals.fileno():
            p = select.poll()
            for fd in (*self._by_fd, signals.fileno()):
                p.register(fd, select.POLLIN)
            self._poll = (signals.fileno(), p)
        return self._poll[1].poll

    @staticmethod
    def _is_done(h: Hosted, t_us: int) -> bool:
        return h.started if t_us < 0 else h.acked_us == t_us

    # ------------------------------------------------------------------ per frame
    def _pilot(self, t_us: int, begun: Iterable[int] = ()) -> None:
        """The world's frame begins (the pilot's mode switches, each companion link's
        state; the kills kept for :meth:`_report_kills`) for every aircraft but those
        ``begun`` already; the signing clocks move on."""
        world = self.world
        self._kills.extend((aid, t_us) for aid in world.ids
                           if aid not in begun and world.begin_one(aid, t_us))
        sign_t = t_us if self.signing_epoch is not None else int(
            (time.monotonic() - self._wall0) * 1e6)
        for h in self.hosted.values():
            h.codec.advance_signing_clock(sign_t)

    def _report_kills(self, report: JsonLines | None) -> None:
        """Tell the session of the companions killed (it stops them). In lockstep after the
        barrier of the kill's frame: every companion then holds every coordination message
        the killed one sent, and none will ask it for one again."""
        if report is not None:
            for aid, t_us in self._kills:
                report.now(kill=aid, t_us=t_us)
        self._kills.clear()

    def _frame_datagrams(self, h: Hosted, t_us: int, fo: FrameOut,
                         packed: tuple[list[bytes], list[bytes]] | None = None
                         ) -> tuple[bytes, bytes]:
        """(to the companion, to the mirrors) for the world's frame ``fo``: what the world
        sends the companion (replies, then telemetry; ``packed``: those frames encoded
        already, by :meth:`_pack`), then its neighbours' changed coordination counts
        (lockstep); on a cut link in lockstep a CPF_LOCKSTEP_TICK in place of the telemetry
        (in real time nothing); a killed companion nothing."""
        enc = h.codec.encode
        if fo.kind is Delivery.TELEMETRY:
            rep, tel = packed if packed is not None else self._pack(h, fo)
            counts = self._link_counts(h)
            to_companion = self._logged(h, t_us, rep + tel + [enc(m) for m in counts])
            h.frame = ([*fo.replies, *fo.telemetry, *counts], to_companion, Datagram.TELEMETRY)
            return to_companion, b"".join(tel)
        to_mirrors = b"".join(enc(m) for m in fo.to_mirrors)
        if fo.kind is Delivery.TICK and self.opts.lockstep:
            h.ticks += 1
            body = [*fo.replies, *self._link_counts(h), lockstep_tick(fo.autopilot_us, h.aid)]
            to_companion = self._logged(h, t_us, [enc(m) for m in body])
            h.frame = (body, to_companion, Datagram.TICK)
            return to_companion, to_mirrors
        h.frame = None
        return b"", to_mirrors

    @staticmethod
    def _logged(h: Hosted, t_us: int, frames: list[bytes]) -> bytes:
        """The datagram of ``frames`` to the companion, its frames in ``h``'s tlog first."""
        if h.tlog is not None:
            h.tlog.write_frames(t_us, frames)
        return b"".join(frames)

    @staticmethod
    def _pack(h: Hosted, fo: FrameOut) -> tuple[list[bytes], list[bytes]]:
        """The frames of ``fo``'s replies and telemetry (the sequence numbers move on)."""
        enc = h.codec.encode
        return [enc(m) for m in fo.replies], [enc(m) for m in fo.telemetry]

    def _log_and_advance(self, t_us: int) -> bool:
        """Log every aircraft's frame, advance them; False (outcome set) if one failed."""
        rows, failed = self.world.end_frame(t_us)
        for aid, row in rows.items():
            self._record(aid, t_us, row)
        if failed is not None:
            self.outcome, self.reason = failed.outcome, failed.reason
            return False
        return True

    def _record(self, aid: int, t_us: int, row: LogRow) -> None:
        if self.opts.log_dir is None:
            return
        truth = row.truth
        rec = self.truth_rec.get(aid)
        if rec is None:
            rec = self.truth_rec[aid] = RecordWriter(
                self.opts.log_dir / f"truth_{aid}.rec", ["t_us", "altitude_cmd_m", *truth],
                {"aircraft": aid})
            self._truth_keys[aid] = tuple(truth)
        if tuple(truth) == self._truth_keys[aid]:  # the file's columns, in order (fast)
            rec.write([float(t_us), row.altitude_cmd_m, *truth.values()])
        else:
            rec.write([float(t_us), row.altitude_cmd_m,
                       *(truth.get(c, float("nan")) for c in self._truth_keys[aid])])

    # ------------------------------------------------------------------ loops
    def run_lockstep(self, signals: StopSignals, report: JsonLines | None) -> None:
        """Lockstep frames (module docstring). An aircraft whose companion has answered
        the frame takes its commands, flies on, draws its next frame's telemetry and encodes
        it at once (the world's per-aircraft steps), while the other companions still
        compute: the frames are the same, in less wall time; the neighbours' coordination
        counts, known at the barrier, come last in the datagram. The next frame's datagrams go
        out once every aircraft has flown on. A next frame that brings an aircraft a pilot's mode
        change or its companion's kill begins in order, with the others."""
        hosted = list(self.hosted.values())
        if not self._wait(signals, lambda: all(h.started for h in hosted),
                          self.opts.start_timeout_s, -1, "companion start (CPF_LOCKSTEP_ACK)"):
            return
        self.world.start({h.aid: h.start_batch for h in hosted})
        wall0, cpu0 = time.perf_counter(), time.process_time()
        frame = self.frame_us
        last_us = (self.n_frames - 1) * frame
        world = self.world
        T = self.phases_s
        flown: set[int] = set()  # aircraft done with the current frame
        drawn: dict[int, FrameOut] = {}  # the next frame, begun and drawn already
        packed: dict[int, tuple[list[bytes], list[bytes]]] = {}  # and encoded (unsigned)
        early_s = [0.0, 0.0, 0.0]  # the run's flying so far: next telemetry, commands, advance

        def fly_on(h: Hosted, t_us: int) -> None:
            aid = h.aid
            if aid in flown or (h.acked_us != t_us and world.state(aid) is not LinkState.KILLED):
                return
            flown.add(aid)
            q0 = time.perf_counter()
            world.apply_one(aid, t_us)
            q1 = time.perf_counter()
            self._record(aid, t_us, world.end_one(aid, t_us))
            q2 = time.perf_counter()
            t_next = t_us + frame
            if (t_next <= last_us and h.standin.vehicle.outcome() is None
                    and not world.eventful(aid, t_next)):
                world.begin_one(aid, t_next)
                drawn[aid] = fo = world.frame_out_one(aid, t_next)
                if fo.kind is Delivery.TELEMETRY and h.codec.signing is None:
                    packed[aid] = self._pack(h, fo)  # (signed: the clock moves on first)
            early_s[0] += time.perf_counter() - q2
            early_s[1] += q1 - q0
            early_s[2] += q2 - q1

        try:
            for k in range(self.n_frames):
                p0 = time.perf_counter()
                t_us = k * frame
                self._pilot(t_us, drawn)
                # every datagram first, then the sends back to back: a send wakes a
                # companion, which may take this core; the others should be on their way
                out = []
                for h in hosted:
                    fo = drawn.pop(h.aid) if h.aid in drawn else world.frame_out_one(h.aid, t_us)
                    out.append(self._frame_datagrams(h, t_us, fo, packed.pop(h.aid, None)))
                flown.clear()
                early = sum(early_s)
                p1 = time.perf_counter()
                for h, datagrams in zip(hosted, out):
                    self._transmit(h, datagrams)
                p2 = time.perf_counter()
                waited = [h for h in hosted if world.state(h.aid) is not LinkState.KILLED]
                for h in hosted:  # a killed companion's aircraft is not waited for
                    fly_on(h, t_us)
                if not self._wait(signals, lambda t=t_us, w=waited: all(h.acked_us == t
                                                                        for h in w),
                                  self.opts.lockstep_timeout_s, t_us,
                                  f"lockstep ack for t = {seconds(t_us):g} s", waited,
                                  resend=True, taken=lambda h, t=t_us: fly_on(h, t)):
                    return
                if self._kills:
                    self._report_kills(report)
                for h in hosted:
                    fly_on(h, t_us)
                failed = world.close_frame(t_us)
                p3 = time.perf_counter()
                if failed is not None:
                    self.outcome, self.reason = failed.outcome, failed.reason
                    return
                # the wait less the flying done inside it (the phases of the flying hold it,
                # wherever it was done: the next frame's telemetry in telemetry_encode)
                flying = sum(early_s) - early
                T[0] += p1 - p0
                T[1] += p2 - p1
                T[2] += (p3 - p2) - flying
                if report is not None:
                    report.maybe(frame=k + 1, t_us=t_us + frame,
                                 wall_s=time.perf_counter() - wall0)
        finally:
            self.loop_wall_s = time.perf_counter() - wall0
            self.loop_cpu_s = time.process_time() - cpu0
            T[0] += early_s[0]
            T[3] += early_s[1]
            T[4] += early_s[2]

    def run_realtime(self, signals: StopSignals, report: JsonLines | None) -> None:
        hosted = list(self.hosted.values())
        parent = self._parent
        frame = self.frame_us
        if self.opts.wait_for_companions and not self._wait(
                signals, lambda: all(h.companion is not None for h in hosted),
                self.opts.start_timeout_s, -1, "message from the companion"):
            return
        wall0, cpu0 = time.perf_counter(), time.process_time()
        try:
            for k in range(self.n_frames):
                t_us = k * frame
                self._pilot(t_us)
                if self._kills:
                    self._report_kills(report)
                for h in hosted:
                    self._receive(h, t_us)
                if self._confirm_mismatch():
                    return
                self.world.apply(t_us)  # what arrived since; replies go out at once
                frame_out = self.world.frame_out(t_us)
                for h in hosted:
                    self._transmit(h, self._frame_datagrams(h, t_us, frame_out[h.aid]))
                if not self._log_and_advance(t_us):
                    return
                if report is not None:
                    report.maybe(frame=k + 1, t_us=t_us + frame,
                                 wall_s=time.perf_counter() - wall0)
                tick = wall0 + seconds(t_us + frame)
                while True:
                    left = tick - time.perf_counter()
                    if left <= 0:
                        if left < -seconds(frame):
                            self.overruns += 1
                        break
                    ready = self._poll_of(signals)(left * 1000.0)
                    if signals.stopped or parent.orphaned():
                        self.outcome = RunOutcome.INTERRUPTED
                        self.reason = "stopped by a signal" if signals.stopped else "parent died"
                        return
                    for fd, _ in ready:
                        if fd in self._by_fd:
                            self._receive(self._by_fd[fd], t_us + frame)
                    if self._confirm_mismatch():
                        return
        finally:
            self.loop_wall_s = time.perf_counter() - wall0
            self.loop_cpu_s = time.process_time() - cpu0

    # ------------------------------------------------------------------ results
    def result(self) -> VehicleResult:
        aircraft = {}
        for h in self.hosted.values():
            c = h.standin.endpoint.counters
            killed_us = self.world.killed_at_us(h.aid)
            aircraft[h.aid] = StandInLinkResult(
                port=h.sock.local_address[1], mode=h.standin.mode.name,
                mirrors=tuple((str(a[0]), int(a[1])) for a in h.mirrors),
                attitude_targets=c.attitude_targets,
                ignored_outside_guided=c.ignored_outside_guided,
                commands={f"{cmd}:{int(res)}": n for (cmd, res), n in sorted(c.commands.items())},
                ignored_sender=dict(c.ignored_sender), unhandled=dict(c.unhandled),
                from_others=dict(h.from_others), start_retries=h.start_retries,
                stale_acks=h.stale_acks, retransmissions=h.retransmissions,
                duplicate_answers=h.duplicate_answers,
                link_rejects=h.codec.counters.rejects_by_reason(),
                rejects=h.rejects_by_reason(), wrong_address=h.wrong_address,
                dropped_by_faults=self.world.dropped_by_faults(h.aid), ticks=h.ticks,
                killed_at_s=None if killed_us is None else seconds(killed_us),
                signed=h.codec.signing is not None,
                kernel_drops=h.sock.kernel_drops(), rcvbuf_bytes=h.sock.rcvbuf_bytes)
        return VehicleResult(
            outcome=self.outcome, reason=self.reason, model=self.opts.model,
            lockstep=self.opts.lockstep, frames=self.world.frames_done,
            frames_planned=self.n_frames, frame_us=self.frame_us,
            loop_wall_s=self.loop_wall_s, loop_cpu_s=self.loop_cpu_s, overruns=self.overruns,
            aircraft=aircraft,
            phases_s=dict(zip(PHASES, self.phases_s)),
            test_drops=self.drops.report() if self.drops is not None else {})

    def close(self) -> None:
        for r in self.truth_rec.values():
            r.close()
        for h in self.hosted.values():
            if h.tlog is not None:
                h.tlog.close()
            h.sock.close()


def run_vehicle(opts: VehicleOptions) -> int:
    """Run the world until its duration, a failure or a signal; write ``vehicle.json``.
    Returns the exit status: 0 completed, 2 a lockstep mismatch (the two commands' options
    disagree), 1 any other early end."""

    world = VehicleProcess(opts)  # bad input raises here, before any signal handler is set
    signals = StopSignals()
    report = JsonLines() if opts.report_json else None
    try:
        ports = {h.aid: h.sock.local_address[1] for h in world.hosted.values()}
        if report is not None:
            report.now(ready=True, ports=ports)
        if opts.lockstep:
            world.run_lockstep(signals, report)
        else:
            world.run_realtime(signals, report)
    finally:
        if opts.log_dir is not None:
            write_json(opts.log_dir / "vehicle.json", world.result().to_json())
        world.close()
    if report is not None:
        report.now(done=world.outcome.value, frames=world.world.frames_done)
    if world.outcome is RunOutcome.COMPLETED:
        return 0
    return 2 if world.outcome is RunOutcome.LOCKSTEP_MISMATCH else 1

