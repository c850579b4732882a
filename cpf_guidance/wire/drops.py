"""A test hook that loses chosen datagrams of a lockstep session on their way out.

Tests of the lockstep recovery (:mod:`cpf_guidance.wire.lockstep`, "Recovery") need lost
datagrams on demand, where loopback loses none. A :class:`DropPlan` names them: the Nth
datagram of a kind sent for an aircraft (counting from 1, retransmissions included, so
``telemetry:2:5,telemetry:2:6`` loses a frame datagram and its first retransmission), or
each datagram of a kind with a probability, from a seeded stream. The sender asks
:meth:`DropPlan.drop` just before ``sendto`` and skips the send when told to: the datagram
is lost as a full receive buffer would lose it, after every log and count of the send.

It is off unless the environment variable :data:`ENV` holds a plan, read once by the
process's entry point (``cpf vehicle``, ``cpf companion``; a ``cpf sitl`` session passes
its environment on to its children). Off, the senders hold None and pay one ``is None``
test per datagram. Never set it outside tests.

Plan syntax, items separated by commas::

    KIND:AIRCRAFT:N            the Nth datagram of KIND for AIRCRAFT
    KIND:AIRCRAFT:N+           the Nth and every one after it (a link that dies)
    KIND:AIRCRAFT:pP:SEED      each datagram of KIND for AIRCRAFT with probability P
                               (AIRCRAFT * for every aircraft)

Kinds (:class:`Datagram`): ``telemetry`` and ``tick`` (a stand-in's frame datagram to its
companion), ``start``, ``ack`` (a companion's START and its frame answer, to its
stand-in), ``coord`` (a companion's coordination datagram, any neighbour, the Nth it sends)
and ``resend`` (its requests for lost coordination messages).
"""

from __future__ import annotations

import enum
import os
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ENV", "Datagram", "DropPlan", "drop_plan_from_env", "parse_drop_plan"]

ENV = "CPF_TEST_DROP_DATAGRAMS"


class Datagram(enum.Enum):
    """What a lockstep datagram carries, for the drop plan."""

    TELEMETRY = "telemetry"
    TICK = "tick"
    START = "start"
    ACK = "ack"
    COORD = "coord"
    RESEND = "resend"


@dataclass
class DropPlan:
    """Which datagrams to lose (see the module); counts what was sent and lost."""

    nth: frozenset[tuple[Datagram, int, int]] = frozenset()  # (kind, aircraft, n)
    from_nth: dict[tuple[Datagram, int], int] = field(default_factory=dict)  # n and after
    rates: dict[tuple[Datagram, int | None], tuple[float, int]] = field(default_factory=dict)
    sent: Counter = field(default_factory=Counter)  # (kind, aircraft) → datagrams offered
    dropped: Counter = field(default_factory=Counter)  # (kind, aircraft) → lost
    _rngs: dict = field(default_factory=dict)

    def drop(self, kind: Datagram, aircraft: int) -> bool:
        """True if this datagram (the next of ``kind`` for ``aircraft``) is to be lost."""
        key = (kind, aircraft)
        self.sent[key] += 1
        n = self.sent[key]
        lose = (kind, aircraft, n) in self.nth or n >= self.from_nth.get(key, n + 1)
        rate = self.rates.get(key) or self.rates.get((kind, None))
        if not lose and rate is not None:
            rng = self._rngs.get(key)
            if rng is None:
                rng = self._rngs[key] = np.random.default_rng(
                    [rate[1], aircraft, list(Datagram).index(kind)])
            lose = bool(rng.random() < rate[0])
        if lose:
            self.dropped[key] += 1
        return lose

    def report(self) -> dict[str, int]:
        """Datagrams lost, by ``kind:aircraft``."""
        return {f"{k.value}:{a}": n for (k, a), n in sorted(
            self.dropped.items(), key=lambda kv: (kv[0][0].value, kv[0][1]))}


def parse_drop_plan(text: str) -> DropPlan:
    """A :class:`DropPlan` from its syntax (the module); ValueError naming a bad item."""
    nth: set[tuple[Datagram, int, int]] = set()
    from_nth: dict[tuple[Datagram, int], int] = {}
    rates: dict[tuple[Datagram, int | None], tuple[float, int]] = {}
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        parts = item.split(":")
        try:
            kind = Datagram(parts[0])
            aircraft = None if parts[1] == "*" else int(parts[1])
            if len(parts) == 3 and aircraft is not None and parts[2].endswith("+"):
                from_nth[(kind, aircraft)] = int(parts[2][:-1])
            elif len(parts) == 3 and aircraft is not None:
                nth.add((kind, aircraft, int(parts[2])))
            elif len(parts) == 4 and parts[2].startswith("p"):
                p = float(parts[2][1:])
                if not 0.0 <= p <= 1.0:
                    raise ValueError
                rates[(kind, aircraft)] = (p, int(parts[3]))
            else:
                raise ValueError
        except (ValueError, IndexError):
            raise ValueError(f"{ENV}: {item!r} is not KIND:AIRCRAFT:N[+] or KIND:AIRCRAFT:pP:SEED "
                             f"(kinds {', '.join(k.value for k in Datagram)})") from None
    return DropPlan(frozenset(nth), from_nth, rates)


def drop_plan_from_env(environ: Mapping[str, str] | None = None) -> DropPlan | None:
    """The plan in :data:`ENV`, or None (the hook is off)."""
    text = (os.environ if environ is None else environ).get(ENV, "").strip()
    return parse_drop_plan(text) if text else None
