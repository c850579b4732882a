"""A companion's coordination link: one UDP socket, an explicit ``sendto`` per neighbour.

:class:`NeighbourLink` sends each :class:`~cpf_guidance.core.types.Outbound` as one
datagram to the address the mission gives the destination aircraft (mavutil's udpin would
answer every peer instead, NOTES-mavlink.md), receives whatever arrives on its own address,
and hands the guidance an inbox sorted by (stamp, sender), as the coordinator expects.

What is accepted: coordination messages (CPF_EVENT/QUERY/REPLY) addressed to this aircraft
or broadcast, with finite values (:meth:`LinkCodec.decode_coordination`), from a system id
that is one of this aircraft's neighbours. Everything else is counted by reason in
:attr:`NeighbourLink.rejects` and dropped; nothing received can raise. Issue 5's checks
(signing, bounds, time stamps, sequence numbers) go in :meth:`NeighbourLink._accept`.

Lockstep (``lockstep=True``): :meth:`drain` at frame time t hands over only messages stamped
before t and keeps the rest for the next frame (a faster neighbour may already be working
on frame t, see :mod:`cpf_guidance.link.lockstep`); a message stamped before the previous
drain's time arrived a frame late and is counted in :attr:`late`.

Hooks: ``faults`` (a callable ``(t_us, Outbound) -> list[(delay_us, Outbound)]``, issue 5's
loss/delay/duplication injector) and ``signing`` (a :class:`SigningConfig`).
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence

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

FaultHook = Callable[[int, Outbound], Sequence[Outbound]]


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
    max_pending : received messages kept between drains; the oldest go first (counted).
    """

    def __init__(self, aircraft_id: int, bind: Address, neighbours: dict[int, Address], *,
                 component_id: int = 191, lockstep: bool = False,
                 signing: SigningConfig | None = None, tlog: TlogWriter | None = None,
                 faults: FaultHook | None = None, max_pending: int = 10_000) -> None:
        self.aircraft_id = aircraft_id
        self.neighbours = dict(neighbours)
        self.codec = LinkCodec(aircraft_id, component_id, signing)
        self.sock = DatagramSocket.bind(bind, rcvbuf=1 << 20)
        self.lockstep = lockstep
        self.tlog = tlog
        self.faults = faults
        self._pending: deque = deque(maxlen=max_pending)  # (CoordMessage, MAVLink message)
        self._max_pending = max_pending
        self._last_drain_us: int | None = None
        self.sent = 0
        self.received = 0
        self.late = 0
        self.overflow = 0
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
            items = self.faults(t_us, ob) if self.faults is not None else (ob,)
            for item in items:
                addr = self.neighbours.get(item.dest)
                if addr is None:
                    self.rejects["no_address"] += 1
                    continue
                data = self.codec.encode_outbound(item)
                if self.tlog is not None:
                    self.tlog.write(t_us, data)
                if self.sock.sendto(data, addr):
                    n += 1
        self.sent += n
        return n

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
                elif self._accept(outcome):
                    if len(self._pending) == self._max_pending:
                        self.overflow += 1
                    self._pending.append((outcome, m))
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
                (ready if micros(item[0].stamp_s) < t_us else keep).append(item)
            self._pending = keep
            if self._last_drain_us is not None:
                last = self._last_drain_us
                self.late += sum(1 for c, _ in ready if micros(c.stamp_s) < last)
        else:
            ready = list(self._pending)
            self._pending.clear()
        self._last_drain_us = t_us
        ready.sort(key=lambda item: (item[0].stamp_s, item[0].sender))  # stable
        if self.tlog is not None:
            for _, m in ready:
                self.tlog.write(t_us, bytes(m.get_msgbuf()))
        return [c for c, _ in ready]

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

