"""A companion's coordination link: one UDP socket, an explicit ``sendto`` per neighbour.

:class:`NeighbourLink` sends each :class:`~cpf_guidance.core.types.Outbound` as one
datagram to the address the mission gives the destination aircraft (mavutil's udpin would
answer every peer instead, NOTES-mavlink.md), receives whatever arrives on its own address,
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
on frame t, see :mod:`cpf_guidance.link.lockstep`); a message that should have been handed
over at the previous drain arrived late and is counted in :attr:`late`.

Injected faults (``faults``, a :class:`~cpf_guidance.bus.NetworkFaults`): the mission's
coordination loss, delay with jitter, duplication and reordering, applied on RECEIPT of
each authentic message, with the draws of its link (src → this aircraft) in the order the
sender sent them: exactly the draws and delivery frames of the in-process bus (a message
stamped t with an extra delay d is handed over at the first drain after t + d, as the bus
delivers it at t + frame + d). On the receiving side because (a) messages already "in the
network" when their sender dies or loses its autopilot are delivered, as the bus does,
(b) duplicates and late messages are then authentic frames and never trip the signature's
replay check, and (c) nothing a stranger sends consumes a draw: a forged or replayed
datagram is rejected before it could shift the stream.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterable

from cpf_guidance.bus import NetworkFaults
from cpf_guidance.core.types import CoordMessage, Outbound, micros
from cpf_guidance.link.codec import (
    LinkCodec,
    Reject,
    SigningConfig,
    coord_from_mavlink,
    is_coordination,
)
from cpf_guidance.link.udp import Address, DatagramSocket, TlogWriter

__all__ = ["NeighbourLink"]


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
    """

    def __init__(self, aircraft_id: int, bind: Address, neighbours: dict[int, Address], *,
                 component_id: int = 191, lockstep: bool = False,
                 signing: SigningConfig | None = None, tlog: TlogWriter | None = None,
                 faults: NetworkFaults | None = None, max_pending: int = 10_000) -> None:
        self.aircraft_id = aircraft_id
        self.neighbours = dict(neighbours)
        self.codec = LinkCodec(aircraft_id, component_id, signing)
        self.sock = DatagramSocket.bind(bind, rcvbuf=1 << 20)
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

    @property
    def local_address(self) -> Address:
        return self.sock.local_address

    def fileno(self) -> int:
        return self.sock.fileno()

    # ------------------------------------------------------------------ sending
    def send(self, t_us: int, outbound: Iterable[Outbound]) -> int:
        """One datagram per message to its destination's address; returns how many left."""
        n = 0
        for ob in outbound:
            addr = self.neighbours.get(ob.dest)
            if addr is None:
                self.rejects["no_address"] += 1
                continue
            data = self.codec.encode_outbound(ob)
            if self.tlog is not None:
                self.tlog.write(t_us, data)
            if self.sock.sendto(data, addr):
                n += 1
        self.sent += n
        return n

    def silence(self, outbound: Iterable[Outbound]) -> None:
        """Messages this aircraft would have sent while silenced: counted, not sent."""
        self.silenced += sum(1 for _ in outbound)

    # ------------------------------------------------------------------ receiving
    def poll(self, t_us: int) -> int:
        """Read every datagram waiting now into the pending inbox; returns messages kept."""
        kept = 0
        codec = self.codec
        while (item := self.sock.recv()) is not None:
            data, _addr = item
            for m in codec.decode_datagram(data).messages:
                if not is_coordination(m):
                    self.rejects["not_coordination"] += 1
                    continue
                if m.target_system not in (0, self.aircraft_id):
                    outcome: CoordMessage | Reject = Reject.WRONG_TARGET
                else:
                    outcome = coord_from_mavlink(m)
                if isinstance(outcome, Reject):
                    codec.counters.rejects[outcome] += 1
                    continue
                if not self._accept(outcome):
                    continue
                copies, extra = (1, 0) if self.faults is None else self.faults.draw(
                    outcome.sender, self.aircraft_id)
                release = micros(outcome.stamp_s) + extra
                for _ in range(copies):
                    if len(self._pending) == self._max_pending:
                        self.overflow += 1
                    self._pending.append((outcome, m, release, extra))
                    kept += 1
        self.received += kept
        return kept

    def _accept(self, m: CoordMessage) -> bool:
        if m.sender not in self.neighbours:
            self.rejects["unknown_sender"] += 1
            return False
        return True

    def drain(self, t_us: int) -> list[CoordMessage]:
        """The inbox for the guidance step at ``t_us``, sorted by (stamp, sender).

        What is handed over is written to the tlog now, at ``t_us`` (so a lockstep run's
        coordination log is the same run after run).
        """
        self.poll(t_us)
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
        ready.sort(key=lambda item: (item[0].stamp_s, item[0].sender, item[2]))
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
        out = {r.value: n for r, n in self.codec.counters.rejects.items() if n}
        for k, n in self.rejects.items():
            if n:
                out[k] = out.get(k, 0) + n
        return out

    def close(self) -> None:
        self.sock.close()

