"""A companion's coordination link: one UDP socket, an explicit ``sendto`` per neighbour.

:class:`NeighbourLink` sends each :class:`~cpf_guidance.core.types.Outbound` as one
datagram to the address the mission gives the destination aircraft (mavutil's udpin would
answer every peer instead, docs/FACTS.md), receives whatever arrives on its own address,
and hands the guidance an inbox sorted by (stamp, sender), as the coordinator expects.

What is accepted: coordination messages (CPF_EVENT/QUERY/REPLY) addressed to this aircraft
or broadcast, with finite values (:meth:`LinkCodec.decode_coordination`), from a system id
that is one of this aircraft's neighbours, and, with ``signing`` (a :class:`SigningConfig`),
correctly signed and newer than the last frame of their stream (the codec rejects unsigned,
wrongly signed and replayed frames). Everything else is counted by reason in
:attr:`NeighbourLink.rejects` or the codec's counters and dropped; nothing received can
raise. The guidance's own checks (bounds, time stamps, sequence numbers) follow in
:class:`~cpf_guidance.core.guard.MessageGuard`.

Lockstep (``lockstep=True``): :meth:`drain` at frame time t hands over only messages stamped
before t and keeps the rest for the next frame (a faster neighbour may already be working
on frame t, see :mod:`cpf_guidance.wire.lockstep`); a message that should have been handed
over at the previous drain arrived late and is counted in :attr:`late`.

Injected faults (``faults``, a :class:`~cpf_guidance.mission.faults.NetworkFaults`): the mission's
coordination loss, delay with jitter, duplication and reordering, applied on RECEIPT of
each authentic message, with the draws of its link (src → this aircraft) in the order the
sender sent them: exactly the draws and delivery frames of the in-process bus (a message
stamped t with an extra delay d is handed over at the first drain after t + d, as the bus
delivers it at t + frame + d). On the receiving side because (a) messages already "in the
network" when their sender dies or loses its autopilot are delivered, as the bus does,
(b) duplicates and late messages are then authentic frames and never trip the signature's
replay check, and (c) nothing a stranger sends consumes a draw: a forged or replayed
datagram is rejected before it could shift the stream.

Numbering and recovery (:mod:`cpf_guidance.wire.lockstep`, "Recovery"): every message sent
goes in one datagram behind a ``CPF_COORD_SEQ`` carrying its number on the link (this
aircraft → its destination, from 1), and the last :data:`KEPT_PER_LINK` messages of each
link are kept. A receiver in lockstep hands messages over (and draws their faults) in that
numbering: an early one waits in :attr:`_early` until the gap before it fills, a copy (a
number already held) is dropped and counted in :attr:`wire_duplicates`, a number further
than :data:`WINDOW` ahead is refused. :meth:`expect` takes a link's count announced through
the barrier, :meth:`missing` says what is still to come, :meth:`request_missing` asks the
senders with ``CPF_COORD_RESEND`` and a sender answers such a request from what it keeps.
In real time nothing waits or is asked again: every message is handed over as it comes and
gaps in a link's numbering are counted in :attr:`wire_lost` (less those that arrive late).
On an unsigned link a forger can claim a number; a session's links are signed.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterable

from cpf_guidance.mission.faults import NetworkFaults
from cpf_guidance.core.types import CoordMessage, Outbound, inbox_order, micros
from cpf_guidance.wire.codec import (
    LinkCodec,
    RejectReason,
    SigningConfig,
    is_coordination,
)
from cpf_guidance.wire.drops import Datagram, DropPlan
from cpf_guidance.wire.lockstep import (
    COORD_RESEND_ID,
    COORD_SEQ_ID,
    RCVBUF_BYTES,
    coord_resend,
    coord_seq,
)
from cpf_guidance.wire.udp import Address, DatagramSocket, TlogWriter

__all__ = ["KEPT_PER_LINK", "WINDOW", "NeighbourLink"]

#: Messages of each outgoing link kept for a receiver's CPF_COORD_RESEND.
KEPT_PER_LINK = 4096
#: How far ahead of the last message handed over an early one may be (lockstep).
WINDOW = 4096
#: Messages sent again for one request at most.
RESEND_MAX = 256


class NeighbourLink:
    """Coordination datagrams to and from the neighbours of one aircraft.

    Parameters
    ----------
    aircraft_id : this aircraft (the MAVLink system id its messages carry).
    bind : the local address to listen on (port 0: any free port).
    neighbours : aircraft id → the address its companion listens on.
    component_id : this companion's MAVLink component id.
    lockstep : apply the lockstep hold-back rule in :meth:`drain`.
    tlog : log every frame sent (when sent) and every message accepted (when drained).
    faults : the mission's coordination faults, injected on receipt (see the module).
    max_pending : received messages kept between drains; the oldest go first (counted).
    drops : the test hook that loses chosen datagrams (:mod:`cpf_guidance.wire.drops`).
    """

    def __init__(self, aircraft_id: int, bind: Address, neighbours: dict[int, Address], *,
                 component_id: int = 191, lockstep: bool = False,
                 signing: SigningConfig | None = None, tlog: TlogWriter | None = None,
                 faults: NetworkFaults | None = None, max_pending: int = 10_000,
                 drops: DropPlan | None = None) -> None:
        self.aircraft_id = aircraft_id
        self.neighbours = dict(neighbours)
        self.codec = LinkCodec(aircraft_id, component_id, signing)
        self.sock = DatagramSocket.bind(bind, rcvbuf=RCVBUF_BYTES)
        self.drops = drops
        self.lockstep = lockstep
        self.tlog = tlog
        self.faults = faults if faults is not None and not faults.perfect else None
        # (CoordMessage, MAVLink message, release µs: stamp + injected delay, injected delay)
        self._pending: deque = deque(maxlen=max_pending)
        self._max_pending = max_pending
        self._last_drain_us: int | None = None
        self.sent = 0
        self.received = 0
        self.late = 0
        self.overflow = 0
        self.silenced = 0  # messages not sent: this aircraft was silenced (fault timeline)
        self.rejects: Counter = Counter()  # reason → count, beyond the codec's own
        # numbering and recovery (see the module)
        self._next_seq: dict[int, int] = {}  # destination → messages sent to it so far
        self._kept: dict[int, deque] = {}  # destination → (seq, Outbound) of the last sent
        self._announced: dict[int, int] = {}  # destination → count last announced
        self._unannounced = False  # a count has changed since sent_counts_changed last ran
        self._have: dict[int, int] = {}  # sender → last number handed over in order
        self._early: dict[int, dict[int, tuple]] = {}  # sender → seq → (CoordMessage, raw)
        self._expected: dict[int, int] = {}  # sender → count announced through the barrier
        self._gaps: dict[int, set[int]] = {}  # real time: sender → numbers not (yet) seen
        self.wire_lost = 0  # real time: numbers never received
        self.wire_duplicates = 0  # copies of a number already held (dropped in lockstep)
        self.resend_requests = 0  # CPF_COORD_RESEND sent
        self.resent = 0  # messages sent again on a neighbour's request
        self.unrecovered = 0  # lockstep: given up on (the session then differs)

    @property
    def local_address(self) -> Address:
        return self.sock.local_address

    def fileno(self) -> int:
        return self.sock.fileno()

    # ------------------------------------------------------------------ sending
    def send(self, t_us: int, outbound: Iterable[Outbound]) -> int:
        """One datagram per message to its destination's address, behind its number on the
        link (``CPF_COORD_SEQ``); returns how many left."""
        n = 0
        for ob in outbound:
            addr = self.neighbours.get(ob.dest)
            if addr is None:
                self.rejects[RejectReason.NO_ADDRESS] += 1
                continue
            seq = self._next_seq.get(ob.dest, 0) + 1
            self._next_seq[ob.dest] = seq
            self._unannounced = True
            kept = self._kept.get(ob.dest)
            if kept is None:
                kept = self._kept[ob.dest] = deque(maxlen=KEPT_PER_LINK)
            kept.append((seq, ob))
            head = self.codec.encode(coord_seq(seq, ob.dest))
            data = self.codec.encode_outbound(ob)
            if self.tlog is not None:
                self.tlog.write_frames(t_us, (head, data))
            if self._send(head + data, addr, Datagram.COORD):
                n += 1
        self.sent += n
        return n

    def _send(self, data: bytes, addr: Address, kind: Datagram) -> bool:
        if self.drops is not None and self.drops.drop(kind, self.aircraft_id):
            return True  # lost on its way (the test hook), as the network would lose it
        return self.sock.sendto(data, addr)

    def sent_counts_changed(self) -> list[tuple[int, int]]:
        """(destination, messages sent to it so far) of each link whose count changed since
        the last call: what the lockstep ack announces (``CPF_LOCKSTEP_SENT``)."""
        if not self._unannounced:  # nothing sent since the last call
            return []
        self._unannounced = False
        out = [(d, c) for d, c in sorted(self._next_seq.items()) if self._announced.get(d) != c]
        self._announced.update(out)
        return out

    def silence(self, outbound: Iterable[Outbound]) -> None:
        """Messages this aircraft would have sent while silenced: counted, not sent."""
        self.silenced += sum(1 for _ in outbound)

    # ------------------------------------------------------------------ receiving
    def poll(self, t_us: int) -> int:
        """Read every datagram waiting now into the pending inbox (answering requests for
        messages sent again); returns messages kept."""
        kept = 0
        codec = self.codec
        me = self.aircraft_id
        while (item := self.sock.recv()) is not None:
            data, _addr = item
            seq = None  # (sender, number) of the CPF_COORD_SEQ just read
            for m in codec.decode_datagram(data).messages:
                mid = m.get_msgId()
                if mid == COORD_SEQ_ID:
                    seq = (m.get_srcSystem(), int(m.seq)) if m.target_system == me else None
                    continue
                if mid == COORD_RESEND_ID:
                    self._answer_resend(m)
                    continue
                if not is_coordination(m):
                    self.rejects[RejectReason.NOT_COORDINATION] += 1
                    continue
                numbered, seq = seq, None
                outcome = codec.coordination_of(m)
                if isinstance(outcome, RejectReason):
                    continue
                if not self._accept(outcome):
                    continue
                if numbered is not None and numbered[0] == outcome.sender:
                    kept += self._arrive(outcome, m, numbered[1])
                else:
                    kept += self._release(outcome, m)
        self.received += kept
        return kept

    def _release(self, outcome: CoordMessage, m) -> int:
        """Into the pending inbox, with the injected faults' draws; returns copies kept."""
        copies, extra = (1, 0) if self.faults is None else self.faults.draw(
            outcome.sender, self.aircraft_id)
        release = micros(outcome.stamp_s) + extra
        for _ in range(copies):
            if len(self._pending) == self._max_pending:
                self.overflow += 1
            self._pending.append((outcome, m, release, extra))
        return copies

    def _arrive(self, outcome: CoordMessage, m, seq: int) -> int:
        """A numbered message: handed over in the sender's order (lockstep), or as it comes
        with the gaps counted (real time). Returns copies kept."""
        s = outcome.sender
        have = self._have.get(s, 0)
        if not self.lockstep:
            gaps = self._gaps.setdefault(s, set())
            if seq > have:
                self.wire_lost += seq - have - 1
                if seq - have - 1 <= WINDOW:
                    gaps.update(range(have + 1, seq))
                self._have[s] = seq
            elif seq in gaps:
                gaps.discard(seq)
                self.wire_lost -= 1  # late, not lost
            else:
                self.wire_duplicates += 1
            return self._release(outcome, m)
        early = self._early.setdefault(s, {})
        if seq <= have or seq in early:
            self.wire_duplicates += 1
            return 0
        if seq > have + WINDOW:
            self.rejects[RejectReason.SEQ_OUT_OF_WINDOW] += 1
            return 0
        early[seq] = (outcome, m)
        return self._release_in_order(s)

    def _release_in_order(self, s: int) -> int:
        have, early, kept = self._have.get(s, 0), self._early.get(s, {}), 0
        while (nxt := early.pop(have + 1, None)) is not None:
            have += 1
            kept += self._release(*nxt)
        self._have[s] = have
        return kept

    def _answer_resend(self, m) -> None:
        """A neighbour's CPF_COORD_RESEND: send it the messages asked for that are kept."""
        dest = m.get_srcSystem()
        addr = self.neighbours.get(dest)
        if addr is None or m.target_system != self.aircraft_id:
            self.rejects[RejectReason.RESEND_REQUEST_REFUSED] += 1
            return
        first = int(m.first_seq)
        last = min(int(m.last_seq), self._next_seq.get(dest, 0), first + RESEND_MAX - 1)
        for seq, ob in self._kept.get(dest, ()):
            if first <= seq <= last:  # not logged again: the tlog holds each message once
                data = self.codec.encode(coord_seq(seq, dest)) + self.codec.encode_outbound(ob)
                self._send(data, addr, Datagram.COORD)
                self.resent += 1

    def expect(self, sender: int, count: int) -> None:
        """The barrier says ``sender`` has sent this aircraft ``count`` messages so far."""
        if sender in self.neighbours and count > self._expected.get(sender, 0):
            self._expected[sender] = count

    def missing(self) -> dict[int, tuple[int, int]]:
        """sender → (first, last) numbers announced and not handed over yet (drains the
        socket first)."""
        self.poll(self._last_drain_us or 0)
        return {s: (self._have.get(s, 0) + 1, c) for s, c in sorted(self._expected.items())
                if self._have.get(s, 0) < c}

    def request_missing(self) -> None:
        """Ask each sender of :meth:`missing` messages for them (CPF_COORD_RESEND)."""
        for s, (first, last) in self.missing().items():
            data = self.codec.encode(coord_resend(first, last, s))
            self._send(data, self.neighbours[s], Datagram.RESEND)
            self.resend_requests += 1

    def give_up_missing(self) -> None:
        """Stop waiting for the :meth:`missing` messages (counted in :attr:`unrecovered`);
        the ones already here after them are handed over."""
        for s, (first, last) in self.missing().items():
            early = self._early.setdefault(s, {})
            have, kept = first - 1, 0
            while have < last or have + 1 in early:
                have += 1
                nxt = early.pop(have, None)
                if nxt is None:
                    self.unrecovered += 1
                else:
                    kept += self._release(*nxt)
            self._have[s] = have
            self.received += kept

    def _accept(self, m: CoordMessage) -> bool:
        if m.sender not in self.neighbours:
            self.rejects[RejectReason.UNKNOWN_SENDER] += 1
            return False
        return True

    def drain(self, t_us: int) -> list[CoordMessage]:
        """The inbox for the guidance step at ``t_us``, sorted by (stamp, sender).

        What is handed over is written to the tlog now, at ``t_us`` (so a lockstep run's
        coordination log is the same run after run).
        """
        self.poll(t_us)
        if not self._pending:  # most frames: nothing to hand over, nothing late
            self._last_drain_us = t_us
            return []
        if self.lockstep:
            ready, keep = [], deque(maxlen=self._max_pending)
            for item in self._pending:
                (ready if item[2] < t_us else keep).append(item)
            self._pending = keep
            if self._last_drain_us is not None:
                last = self._last_drain_us
                self.late += sum(1 for item in ready if item[2] < last)
        elif self.faults is None:
            ready = list(self._pending)
            self._pending.clear()
        else:  # real time: hold only what an injected delay holds
            ready, keep = [], deque(maxlen=self._max_pending)
            for item in self._pending:
                (ready if item[3] == 0 or item[2] <= t_us else keep).append(item)
            self._pending = keep
        self._last_drain_us = t_us
        # stable: ties in (stamp, sender) in the bus's order (due frame, then arrival)
        ready.sort(key=lambda item: (*inbox_order(item[0]), item[2]))
        if self.tlog is not None:
            for item in ready:
                self.tlog.write(t_us, bytes(item[1].get_msgbuf()))
        return [item[0] for item in ready]

    @property
    def lost(self) -> int:
        """Messages the injected faults lost on their way here."""
        return self.faults.lost if self.faults is not None else 0

    @property
    def duplicated(self) -> int:
        return self.faults.duplicated if self.faults is not None else 0

    @property
    def rejected(self) -> int:
        return self.codec.counters.rejected + sum(self.rejects.values())

    def rejects_by_reason(self) -> dict[str, int]:
        return self.codec.counters.rejects_by_reason(self.rejects.items())

    def close(self) -> None:
        self.sock.close()

