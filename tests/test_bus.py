"""The in-memory coordination network: frame hand-off, order, seeded faults."""

import numpy as np

from cpf_guidance.mission.faults import LinkFaults
from cpf_guidance.session.bus import InMemoryBus
from cpf_guidance.core.types import CoordUpdate, Outbound


def upd(sender, stamp, seq=1):
    return CoordUpdate(sender, stamp, 0.0, 0.0, 0.0, seq)


def test_next_frame_delivery_sorted_by_stamp_then_sender():
    bus = InMemoryBus(10_000)
    bus.send(0, 3, [Outbound(1, upd(3, 0.0))])
    bus.send(0, 2, [Outbound(1, upd(2, 0.0))])
    assert bus.deliver(0) == {}
    got = bus.deliver(10_000)[1]
    assert [m.sender for m in got] == [2, 3]


def test_loss_rate_and_delay_are_seeded_and_as_asked():
    def run(seed):
        bus = InMemoryBus(10_000, LinkFaults(loss=0.3, delay_s=0.05),
                          rng=np.random.default_rng(seed))
        for k in range(2000):
            bus.send(k * 10_000, 1, [Outbound(2, upd(1, k * 0.01, k + 1))])
        got = []
        for k in range(2100):
            got += [(k, m.seq) for m in bus.deliver(k * 10_000).get(2, [])]
        return bus, got

    bus, got = run(1)
    # 2000 draws at p = 0.3: 600 ± 3σ (σ ≈ 20.5)
    assert abs(bus.lost - 600) < 62
    # 50 ms of delay on a 10 ms frame: delivered 1 + 5 frames after sending
    assert all(k - (seq - 1) == 6 for k, seq in got)
    assert run(1)[1] == got and run(2)[1] != got


def test_duplicates_and_per_link_faults():
    bus = InMemoryBus(10_000, per_link={(1, 2): LinkFaults(duplicate=1.0)},
                      rng=np.random.default_rng(0))
    bus.send(0, 1, [Outbound(2, upd(1, 0.0)), Outbound(3, upd(1, 0.0))])
    out = bus.deliver(10_000)
    assert len(out[2]) == 2 and len(out[3]) == 1
