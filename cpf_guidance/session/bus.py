"""An in-memory coordination network for the in-process simulation and for tests.

Messages an agent emits at frame k are delivered at frame k + 1 at the earliest (the same
rule as the lockstep SITL: a companion's coordination datagrams for a frame are used by its
peers from the next frame on), later when a delay applies. Loss, delay with jitter,
duplication and reordering are drawn by :class:`NetworkFaults` from one generator per
directed link (src → dest), seeded by the mission, so a run is reproducible and the draws of
one link do not depend on the traffic of another: the SITL's receiving companions make the
same draws, in the same order, for the messages of each link (see
:mod:`cpf_guidance.companion.neighbours`), and fly the same faults. Delivery order within a frame
is by (stamp, sender), as a companion drains its inbox.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from cpf_guidance.core.types import CoordMessage, Outbound, inbox_order
from cpf_guidance.mission.faults import LinkFaults, NetworkFaults

__all__ = ["InMemoryBus"]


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
                 rng: np.random.Generator | None = None, *,
                 network: NetworkFaults | None = None) -> None:
        self.frame_us = frame_us
        self.network = network if network is not None else NetworkFaults(
            frame_us, faults, per_link, rng=rng if rng is not None else np.random.default_rng(0))
        self._queue: list[_Pending] = []
        self._order = 0
        self.sent = 0
        self._dropped = 0  # lost at the sender (silenced)
        self.delivered = 0

    @property
    def lost(self) -> int:
        return self.network.lost + self._dropped

    @property
    def duplicated(self) -> int:
        return self.network.duplicated

    def send(self, t_us: int, src: int, outbound: list[Outbound]) -> None:
        for ob in outbound:
            self.sent += 1
            copies, extra_us = self.network.draw(src, ob.dest)
            due = t_us + self.frame_us + extra_us
            for _ in range(copies):
                self._order += 1
                heapq.heappush(self._queue, _Pending(due, self._order, ob.dest, ob.message))

    def drop(self, outbound: list[Outbound]) -> None:
        """Messages lost at the sender (a silenced aircraft): counted as sent and lost."""
        self.sent += len(outbound)
        self._dropped += len(outbound)

    def deliver(self, t_us: int) -> dict[int, list[CoordMessage]]:
        """Every message due at or before ``t_us``, by destination, sorted (stamp, sender)."""
        out: dict[int, list[CoordMessage]] = {}
        while self._queue and self._queue[0].due_us <= t_us:
            p = heapq.heappop(self._queue)
            out.setdefault(p.dest, []).append(p.msg)
            self.delivered += 1
        for msgs in out.values():
            msgs.sort(key=inbox_order)
        return out
