"""An in-memory coordination network for the in-process simulation and for tests.

Messages an agent emits at frame k are delivered at frame k + 1 at the earliest (the same
rule as the lockstep SITL: a companion's coordination datagrams for a frame are used by its
peers from the next frame on), later when a delay applies. Loss, delay with jitter,
duplication and reordering are drawn from a generator seeded by the mission, so a run is
reproducible. Delivery order within a frame is by (stamp, sender), as a companion drains its
inbox.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from cpf_guidance.core.types import CoordMessage, Outbound

__all__ = ["LinkFaults", "InMemoryBus"]


@dataclass(frozen=True, slots=True)
class LinkFaults:
    loss: float = 0.0  # probability a datagram is lost
    delay_s: float = 0.0  # mean one-way delay added to the frame hand-off
    jitter_s: float = 0.0  # standard deviation of the added delay
    duplicate: float = 0.0  # probability a datagram arrives twice
    reorder: float = 0.0  # probability a datagram is held back by one extra frame

    @property
    def perfect(self) -> bool:
        return not (self.loss or self.delay_s or self.jitter_s or self.duplicate or self.reorder)


@dataclass(order=True)
class _Pending:
    due_us: int
    order: int
    dest: int = field(compare=False)
    msg: CoordMessage = field(compare=False)


class InMemoryBus:
    """Frame-synchronous message delivery between agents, with seeded faults per link."""

    def __init__(self, frame_us: int, faults: LinkFaults = LinkFaults(),
                 per_link: dict[tuple[int, int], LinkFaults] | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.frame_us = frame_us
        self.faults = faults
        self.per_link = per_link or {}
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._queue: list[_Pending] = []
        self._order = 0
        self.sent = 0
        self.lost = 0
        self.delivered = 0
        self.duplicated = 0

    def _faults(self, src: int, dest: int) -> LinkFaults:
        return self.per_link.get((src, dest), self.faults)

    def send(self, t_us: int, src: int, outbound: list[Outbound]) -> None:
        for ob in outbound:
            self.sent += 1
            f = self._faults(src, ob.dest)
            due = t_us + self.frame_us
            copies = 1
            if not f.perfect:
                if f.loss and self.rng.random() < f.loss:
                    self.lost += 1
                    continue
                if f.duplicate and self.rng.random() < f.duplicate:
                    copies = 2
                    self.duplicated += 1
                delay = f.delay_s + (f.jitter_s * self.rng.standard_normal() if f.jitter_s else 0.0)
                extra = max(delay, 0.0) * 1e6
                if f.reorder and self.rng.random() < f.reorder:
                    extra += self.frame_us
                due += int(math.ceil(extra / self.frame_us - 1e-9)) * self.frame_us
            for _ in range(copies):
                self._order += 1
                heapq.heappush(self._queue, _Pending(due, self._order, ob.dest, ob.message))

    def drop(self, outbound: list[Outbound]) -> None:
        """Messages lost at the sender (a silenced aircraft): counted as sent and lost."""
        self.sent += len(outbound)
        self.lost += len(outbound)

    def deliver(self, t_us: int) -> dict[int, list[CoordMessage]]:
        """Every message due at or before ``t_us``, by destination, sorted (stamp, sender)."""
        out: dict[int, list[CoordMessage]] = {}
        while self._queue and self._queue[0].due_us <= t_us:
            p = heapq.heappop(self._queue)
            out.setdefault(p.dest, []).append(p.msg)
            self.delivered += 1
        for msgs in out.values():
            msgs.sort(key=lambda m: (m.stamp_s, m.sender))
        return out
