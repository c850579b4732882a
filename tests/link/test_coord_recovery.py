"""Numbered coordination links and their recovery (companion/neighbours.py, wire/lockstep.py
"Recovery"), and the test hook that loses chosen datagrams (wire/drops.py).

Over real UDP sockets on loopback, where a datagram is in the receiver's queue when
``sendto`` returns: what a receiver gets, in which order, with which fault draws, is
checked against a receiver that lost nothing.
"""

from __future__ import annotations

import pytest

from cpf_guidance.core.types import CoordUpdate, Outbound
from cpf_guidance.wire.drops import Datagram, DropPlan, drop_plan_from_env, parse_drop_plan
from cpf_guidance.wire.lockstep import Backoff
from cpf_guidance.companion.neighbours import NeighbourLink
from cpf_guidance.mission import load_mission


def pair(drops: DropPlan | None = None, lockstep: bool = True, faults=None):
    rx = NeighbourLink(2, ("127.0.0.1", 0), {1: ("127.0.0.1", 9)}, lockstep=lockstep,
                       faults=faults)
    tx = NeighbourLink(1, ("127.0.0.1", 0), {2: rx.local_address}, lockstep=lockstep,
                       drops=drops)
    rx.neighbours[1] = tx.local_address
    return tx, rx


def updates(n: int) -> list[Outbound]:
    return [Outbound(2, CoordUpdate(1, 0.01 * k, float(k), 0.0, 0.0, k)) for k in range(1, n + 1)]


def test_a_lost_message_is_missing_asked_for_and_handed_over_in_the_senders_order():
    tx, rx = pair(parse_drop_plan("coord:1:2,coord:1:3"))
    assert tx.send(0, updates(4)) == 4
    assert tx.sent_counts_changed() == [(2, 4)] and tx.sent_counts_changed() == []
    rx.expect(1, 4)
    assert rx.missing() == {1: (2, 4)}
    assert [m.theta_m for m in rx.drain(1_000_000)] == [1.0]  # 4 waits for 2 and 3
    rx.request_missing()
    tx.poll(0)  # the sender answers the request: 2, 3 and 4 again
    assert rx.missing() == {}
    assert [m.theta_m for m in rx.drain(1_000_000)] == [2.0, 3.0, 4.0]
    assert (tx.resent, rx.resend_requests, rx.wire_duplicates, rx.unrecovered) == (3, 1, 1, 0)
    assert tx.drops.report() == {"coord:1": 2}
    for link in (tx, rx):
        link.close()


def test_fault_draws_follow_the_senders_order_whatever_arrives_first():
    """The mission's loss/duplication draws on the link 1 → 2 give the same fates to the
    same messages with and without a lost (then recovered) datagram."""
    m = load_mission("mission_configs/paper_fig3.yaml",
                     ["network={loss: 0.3, duplicate: 0.3, delay_s: 0.0}"])
    from cpf_guidance.mission.faults import network_faults

    got = []
    for plan in (None, parse_drop_plan("coord:1:1,coord:1:5,coord:1:6")):
        tx, rx = pair(plan, faults=network_faults(m))
        tx.send(0, updates(12))
        rx.expect(1, 12)
        while rx.missing():
            rx.request_missing()
            tx.poll(0)
        got.append([u.theta_m for u in rx.drain(1_000_000)])
        tx.close()
        rx.close()
    assert got[0] == got[1] and len(set(got[0])) < 12  # some lost, some duplicated


def test_giving_up_hands_over_what_came_after_the_gap_and_counts_it():
    tx, rx = pair(parse_drop_plan("coord:1:2"))
    tx.send(0, updates(3))
    rx.expect(1, 3)
    rx.give_up_missing()
    assert [m.theta_m for m in rx.drain(1_000_000)] == [1.0, 3.0]
    assert rx.unrecovered == 1 and rx.missing() == {}
    tx.close()
    rx.close()


def test_real_time_hands_over_as_it_comes_and_counts_the_gaps():
    tx, rx = pair(parse_drop_plan("coord:1:2"), lockstep=False)
    tx.send(0, updates(3))
    assert [m.theta_m for m in rx.drain(1_000_000)] == [1.0, 3.0]
    assert rx.wire_lost == 1 and rx.missing() == {}
    tx.close()
    rx.close()


def test_requests_from_strangers_or_beyond_what_was_sent_are_not_answered():
    import socket

    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.wire.lockstep import coord_resend

    tx, rx = pair()
    tx.send(0, updates(2))
    rx.drain(1_000_000)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(LinkCodec(7, 191).encode(coord_resend(1, 2, 1)), tx.local_address)
        s.sendto(LinkCodec(2, 191).encode(coord_resend(5, 10**9, 1)), tx.local_address)
    tx.poll(0)
    assert tx.resent == 0 and tx.rejects["resend_request_refused"] == 1
    tx.close()
    rx.close()


def test_drop_plan_syntax_counts_and_seeded_rates():
    plan = parse_drop_plan("telemetry:2:1, telemetry:2:3,ack:*:p0.5:7")
    assert [plan.drop(Datagram.TELEMETRY, 2) for _ in range(4)] == [True, False, True, False]
    a = [plan.drop(Datagram.ACK, 1) for _ in range(200)]
    again = parse_drop_plan("ack:*:p0.5:7")
    assert a == [again.drop(Datagram.ACK, 1) for _ in range(200)] and 50 < sum(a) < 150
    assert plan.report() == {"ack:1": sum(a), "telemetry:2": 2}
    dies = parse_drop_plan("tick:1:3+")
    assert [dies.drop(Datagram.TICK, 1) for _ in range(5)] == [False, False, True, True, True]
    assert drop_plan_from_env({}) is None
    for bad in ("telemetry:2", "nothing:1:1", "ack:*:3", "coord:1:p2:1", "tick:x:1"):
        with pytest.raises(ValueError, match="CPF_TEST_DROP_DATAGRAMS"):
            parse_drop_plan(bad)


def test_backoff_doubles_up_to_its_cap():
    r = Backoff(0.05, 0.2).start(10.0)
    assert not r.fire(10.04)
    fired = []
    for t in (10.06, 10.1, 10.17, 10.25, 10.38, 10.5, 10.6):
        if r.fire(t):
            fired.append(round(r.interval_s, 3))
    assert fired == [0.1, 0.2, 0.2, 0.2]
