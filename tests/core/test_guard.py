"""Validation of coordination messages: every reason, and what passes."""

import math

import pytest

from cpf_guidance.core.guard import GuardLimits, MessageGuard, RejectReason, limits_for
from cpf_guidance.core.types import CoordUpdate, StateQuery, StateReply

LIM = GuardLimits(theta_max_m=1e4, vr_max_mps=3.0, q_max_m=5e4, future_tolerance_s=0.5,
                  max_age_s=10.0)


def guard():
    return MessageGuard(own_id=1, roster=frozenset({1, 2, 3, 4}), neighbours=frozenset({2, 3}),
                        limits=LIM)


def upd(sender=2, stamp=10.0, theta=5.0, vr=1.0, q=2.0, seq=1):
    return CoordUpdate(sender, stamp, theta, vr, q, seq)


@pytest.mark.parametrize("msg, reason", [
    (upd(sender=9), RejectReason.UNKNOWN_SENDER),
    (upd(sender=4), RejectReason.NOT_A_NEIGHBOUR),
    (upd(sender=1), RejectReason.FROM_SELF),
    (upd(theta=math.nan), RejectReason.NOT_FINITE),
    (upd(vr=math.inf), RejectReason.NOT_FINITE),
    (upd(stamp=math.nan), RejectReason.NOT_FINITE),
    (upd(theta=2e4), RejectReason.OUT_OF_BOUNDS),
    (upd(vr=3.5), RejectReason.OUT_OF_BOUNDS),
    (upd(q=-6e4), RejectReason.OUT_OF_BOUNDS),
    (upd(seq=-1), RejectReason.OUT_OF_BOUNDS),
    (upd(stamp=10.6), RejectReason.FROM_THE_FUTURE),
    (upd(stamp=-0.01), RejectReason.TOO_OLD),
])
def test_each_reason(msg, reason):
    g = guard()
    assert g.accept(msg, now_s=10.0) is None
    assert g.rejected == {reason.value: 1}


def test_genuine_messages_pass_and_sequences_must_increase():
    g = guard()
    assert g.accept(upd(seq=1), 10.0) is not None
    assert g.accept(upd(seq=1), 10.0) is None  # replayed
    assert g.accept(upd(seq=0), 10.0) is None  # backwards
    assert g.accept(upd(seq=2), 10.0) is not None
    # sequences are per kind: a query with seq 1 is fine after update seq 2
    assert g.accept(StateQuery(2, 10.0, 1), 10.0) is not None
    assert g.accept(StateReply(3, 10.0, 1.0, 0.5, 1, 1), 10.0) is not None
    assert g.rejected == {"sequence_backwards": 2}


def test_filter_orders_and_drops():
    g = guard()
    inbox = [upd(sender=3, stamp=9.9, seq=1), upd(sender=2, stamp=9.9, seq=1),
             upd(sender=7, stamp=9.0, seq=1), upd(sender=2, stamp=9.8, theta=math.inf, seq=2)]
    out = g.filter(inbox, 10.0)
    assert [(m.sender, m.stamp_s) for m in out] == [(2, 9.9), (3, 9.9)]
    assert sum(g.rejected.values()) == 2


def test_mission_limits_admit_every_genuine_message_of_a_run():
    """On the paper's run (unit gain, no saturation) no genuine message is refused."""
    from cpf_guidance.mission import load_mission
    from cpf_guidance.simulate import run_inprocess
    s, _ = run_inprocess(load_mission("mission_configs/paper_fig3.yaml"), plots=False)
    assert s["totals"]["messages_rejected"] == 0
    lim = limits_for((1, 2, 3), 5.0, math.inf, 1.0, 30.0, 20.0, 4.0)
    assert lim.vr_max_mps >= 4.0 and lim.theta_max_m > 5.0 * 20.0


def test_the_agent_screens_its_inbox():
    """A forged update (θ = 1e9) and one from an unknown id never reach the coordinator."""
    from cpf_guidance.core.agent import Agent
    from cpf_guidance.core.types import VehicleEstimate
    from cpf_guidance.mission import build_agent_params, load_mission
    m = load_mission("mission_configs/paper_fig3.yaml")
    agent = Agent(build_agent_params(m, 1))
    est = VehicleEstimate(0.0, 0.0, 0.0, 100.0, 5.0, 0.0, 5.0)
    agent.step(0.0, est, [])
    view_before = agent.coord.views[2].theta_m
    est = VehicleEstimate(0.01, 0.05, 0.0, 100.0, 5.0, 0.0, 5.0)
    agent.step(0.01, est, [upd(sender=2, stamp=0.0, theta=1e9, seq=5),
                           upd(sender=42, stamp=0.0, seq=1)])
    assert agent.coord.views[2].theta_m == view_before
    assert agent.rejected == {"out_of_bounds": 1, "unknown_sender": 1}
