"""NeighbourLink: explicit sendto per neighbour, the lockstep hold-back rule, rejects counted."""

from __future__ import annotations

import socket
import time

from cpf_guidance.core.types import CoordUpdate, Outbound, StateQuery
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.companion.neighbours import NeighbourLink


def _settle():
    time.sleep(0.05)


def test_lockstep_drain_holds_back_messages_of_the_current_frame_and_sorts():
    a = NeighbourLink(1, ("127.0.0.1", 0), {}, lockstep=True)
    b = NeighbourLink(2, ("127.0.0.1", 0), {1: a.local_address}, lockstep=True)
    c = NeighbourLink(3, ("127.0.0.1", 0), {1: a.local_address}, lockstep=True)
    a.neighbours = {2: b.local_address, 3: c.local_address}
    u = lambda s, t, th: CoordUpdate(s, t, th, 0.0, 0.0, 1)
    assert c.send(20_000, [Outbound(1, u(3, 0.02, 3.0))]) == 1
    assert b.send(20_000, [Outbound(1, u(2, 0.02, 2.0)), Outbound(1, StateQuery(2, 0.02, 4))])
    b.send(30_000, [Outbound(1, u(2, 0.03, 9.0))])  # a neighbour already at frame 30 ms
    b.send(10_000, [Outbound(1, u(2, 0.01, 1.0))])  # late: it belonged to the 20 ms frame
    _settle()
    got = a.drain(30_000)
    assert [(m.sender, m.stamp_s) for m in got] == [(2, 0.01), (2, 0.02), (2, 0.02), (3, 0.02)]
    assert isinstance(got[2], StateQuery)  # a sender's order kept among equal keys
    assert a.late == 0  # first drain: nothing to be late for
    assert [m.theta_m for m in a.drain(40_000)] == [9.0]
    b.send(10_000, [Outbound(1, u(2, 0.01, 5.0))])
    _settle()
    assert len(a.drain(50_000)) == 1 and a.late == 1
    for x in (a, b, c):
        x.close()


def test_hostile_datagrams_are_counted_never_raised():
    a = NeighbourLink(1, ("127.0.0.1", 0), {2: ("127.0.0.1", 9)})
    stranger, friend = LinkCodec(9, 191), LinkCodec(2, 191)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in (b"", b"\xfd", bytes(range(256)), b"\xfd\x09\x00" + b"\x00" * 30,
                  stranger.encode_coord(CoordUpdate(9, 0.0, 0.0, 0.0, 0.0, 1)),
                  friend.encode_coord(CoordUpdate(2, 0.0, 0.0, 0.0, 0.0, 1), dest=5),
                  friend.encode_coord(CoordUpdate(2, 0.0, float("nan"), 0.0, 0.0, 1)),
                  friend.encode_coord(CoordUpdate(2, 0.0, 1.0, 0.0, 0.0, 1))):
            s.sendto(d, a.local_address)
    _settle()
    got = a.drain(0)
    assert [m.theta_m for m in got] == [1.0]
    r = a.rejects_by_reason()
    assert r["unknown_sender"] == 1 and r["wrong_target"] == 1 and r["not_finite"] == 1
    assert r["junk"] >= 1 and r["truncated"] >= 1 and a.rejected == sum(r.values())
    assert a.send(0, [Outbound(7, CoordUpdate(1, 0.0, 0.0, 0.0, 0.0, 1))]) == 0  # no address
    a.close()
