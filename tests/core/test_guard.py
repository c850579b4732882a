"""Validation of coordination messages: every reason, and what passes."""

import math

import pytest

from cpf_guidance.core.guard import (
    GuardLimits, MessageGuard, OwnTheta, RejectReason, limits_for,
)
from cpf_guidance.core.types import CoordUpdate, StateQuery, StateReply

LIM = GuardLimits(vd_mps=20.0, vr_max_mps=3.0, q_max_m=5e4, spread_m=1000.0,
                  future_tolerance_s=0.5, max_age_s=10.0)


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


def test_first_contact_is_checked_against_our_own_theta():
    """Engaged at t = 0 with θ_i = 0 (now 10 s later θ_i = 200 m): a neighbour's first θ must
    lie within spread + 2B·10 s + slack = 1000 + 60 + 10 m of ours."""
    own = OwnTheta(theta_m=200.0, engaged_s=0.0)
    assert guard().accept(upd(theta=200.0 + 1065.0), 10.0, own) is not None
    g = guard()
    assert g.accept(upd(theta=200.0 + 1075.0), 10.0, own) is None
    assert g.rejected == {"out_of_bounds": 1}
    # without our own θ the first message is taken on trust
    assert guard().accept(upd(theta=2e4), 10.0) is not None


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
    from cpf_guidance.session.inprocess import run_inprocess
    s, _ = run_inprocess(load_mission("mission_configs/paper_fig3.yaml"), plots=False)
    assert s["totals"]["messages_rejected"] == 0
    lim = limits_for((1, 2, 3), 5.0, math.inf, 1.0, 4.0)
    assert lim.vr_max_mps >= 3 * lim.spread_m and lim.spread_m >= 2 * 4.0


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


def _long_flight_guard(lap_m=math.inf):
    """The default mission's guard (v_d 20 m/s, v_r within ±3 m/s, line path)."""
    from cpf_guidance.mission import guard_limits, load_mission
    lim = guard_limits(load_mission("mission_configs/default.yaml"))
    if math.isfinite(lap_m):
        from dataclasses import replace
        lim = replace(lim, lap_m=lap_m)
    return MessageGuard(own_id=1, roster=frozenset({1, 2, 3}), neighbours=frozenset({2, 3}),
                        limits=lim), lim


def test_an_hour_of_flight_at_50_km_is_still_coordinated():
    """After an hour at 20 m/s (θ ≈ 72 km, far past the old 11.4 km cap of the planned
    duration) a neighbour's genuine updates pass, each judged against its previous one; a
    forged update jumping θ by more than v_r,max·Δt + slack is refused, and so is one holding
    an impossible v_r."""
    g, lim = _long_flight_guard()
    vd, t0 = lim.vd_mps, 3600.0
    theta, vr, seq = 50_000.0 + vd * t0, 0.0, 1
    own = OwnTheta(theta_m=theta + 0.4, engaged_s=0.0)
    # first contact: within a metre of our own θ
    assert g.accept(CoordUpdate(2, t0, theta, vr, 0.0, seq), t0, own) is not None
    t = t0
    for k in range(1, 200):  # events every 0.5 s with v_r swinging within ±3 m/s
        dt = 0.5
        theta += (vd + vr) * dt
        t += dt
        vr = 3.0 * math.sin(0.3 * k)
        seq += 1
        msg = CoordUpdate(2, t, theta, vr, -vr / 0.2, seq)
        assert g.accept(msg, t + 0.05) is msg, k
    assert not g.rejected
    # forged: 0.5 s later θ 30 m beyond the prediction (v_r,max·0.5 + 10 m slack = 11.5 m)
    forged = CoordUpdate(2, t + 0.5, theta + (vd + vr) * 0.5 + 30.0, vr, 0.0, seq + 1)
    assert g.accept(forged, t + 0.55) is None
    forged = CoordUpdate(2, t + 0.5, theta + (vd + vr) * 0.5, 3.5, 0.0, seq + 1)
    assert g.accept(forged, t + 0.55) is None
    assert g.rejected == {"out_of_bounds": 2}
    # the genuine one after them still passes
    genuine = CoordUpdate(2, t + 0.5, theta + (vd + vr) * 0.5, vr, 0.0, seq + 1)
    assert g.accept(genuine, t + 0.55) is genuine
    # a neighbour silent for 100 s may have drifted by up to 3 m/s · 100 s, not more
    ok = CoordUpdate(2, t + 100.5, genuine.theta_m + vd * 100.0 - 290.0, -3.0, 15.0, seq + 2)
    assert g.accept(ok, t + 100.5) is ok
    far = CoordUpdate(2, t + 200.5, ok.theta_m + vd * 100.0 - 320.0, -3.0, 15.0, seq + 3)
    assert g.accept(far, t + 200.5) is None


def test_first_contact_on_a_closed_path_is_judged_modulo_the_lap():
    """On a 10 km lap a receiver that restarted (θ_i on lap zero) meets a neighbour 300 laps
    on: the difference reduced modulo the lap is what counts, so first contact passes at any
    flight time, and one 4 km off our θ modulo the lap (beyond the 1.3 km spread) does not;
    a neighbour then jumping a kilometre is refused."""
    g, lim = _long_flight_guard(lap_m=10_000.0)
    assert lim.spread_m < 1400.0
    own = OwnTheta(theta_m=120.0, engaged_s=6000.0)
    assert g.accept(CoordUpdate(2, 6000.0, 300 * 10_000.0 + 4120.0, 0.0, 0.0, 1), 6000.0,
                    own) is None
    first = CoordUpdate(3, 6000.0, 300 * 10_000.0 + 125.0, 0.0, 0.0, 1)
    assert g.accept(first, 6000.0, own) is first
    jump = CoordUpdate(3, 6000.5, first.theta_m + 10.0 + 1000.0, 0.0, 0.0, 2)
    assert g.accept(jump, 6000.5, own) is None
    assert g.rejected == {"out_of_bounds": 2}


def test_a_flight_far_past_the_planned_duration_keeps_coordinating():
    """The default mission flown for 700 s on unicycles: θ passes 13 km (the old guard capped
    it at 11.4 km from the 180 s plan and refused every message from about 9 minutes on);
    every message is accepted, events keep flowing to the end, the formation holds."""
    from cpf_guidance.mission import load_mission, mission_with
    from cpf_guidance.session.inprocess import run_inprocess
    m = load_mission("mission_configs/default.yaml")
    m = mission_with(m, session={**m.session.model_dump(), "duration_s": 700.0})
    s, log = run_inprocess(m, model="unicycle", plots=False)
    assert s["outcome"] == "completed"
    assert s["totals"]["messages_rejected"] == 0
    assert max(e.theta_m for ev in log.events.values() for e in ev) > 13_000.0
    for aid, ev in log.events.items():
        assert max(e.t_s for e in ev) > 690.0, aid  # refreshes every 5 s at the latest
    assert s["formation"]["theta_spread_m"] < 1.0 and s["formation"]["aircraft_spread_m"] < 1.0
