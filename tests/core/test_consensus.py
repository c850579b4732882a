"""Consensus and triggering, run on coordinators alone over the in-memory bus."""

import bisect
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cpf_guidance.session.bus import InMemoryBus
from cpf_guidance.core.coordination import CoordinationParams, Coordinator, Mode
from cpf_guidance.core.graph import Graph, GraphError, chain, complete, ring
from cpf_guidance.core.trigger import lower_bound, rule_margin
from cpf_guidance.core.types import seconds

FRAME_US = 10_000


def run_team(graph, gamma0, mode, beta, mu=0.0, frames=1000, vd=5.0, gain=1.0, **kw):
    n = len(graph.nodes)
    coords = {}
    for i, aid in enumerate(graph.nodes):
        p = CoordinationParams(aid, graph.neighbours(aid), n, vd, mode=mode, beta=beta, mu_m=mu,
                               lower_bound_s=lower_bound(beta, n), gain=gain, **kw)
        coords[aid] = Coordinator(p)
    priors = {aid: g for aid, g in zip(graph.nodes, gamma0)}
    bus = InMemoryBus(FRAME_US)
    thetas = []
    for k in range(frames):
        t_us = k * FRAME_US
        t = seconds(t_us)
        inbox = bus.deliver(t_us)
        for aid, c in coords.items():
            if k == 0:
                out = c.start(t, priors[aid], {j: priors[j] for j in c.p.neighbours})
            else:
                out = c.step(t, inbox.get(aid, []))
            bus.send(t_us, aid, out)
        thetas.append([coords[a].theta(t) for a in graph.nodes])
    return coords, np.array(thetas)


def random_connected_graph(draw_edges, n):
    nodes = tuple(range(1, n + 1))
    edges = set(zip(nodes[:-1], nodes[1:]))  # a spanning chain keeps it connected
    for a, b in draw_edges:
        a, b = a % n + 1, b % n + 1
        if a != b:
            edges.add((min(a, b), max(a, b)))
    return Graph(nodes, tuple(sorted(edges)))


graphs = st.integers(2, 6).flatmap(
    lambda n: st.tuples(st.just(n), st.lists(st.tuples(st.integers(0, 9), st.integers(0, 9)),
                                             max_size=8)))


@settings(max_examples=40, deadline=None)
@given(g=graphs, seed=st.integers(0, 2**31))
def test_average_of_theta_is_invariant_under_the_synchronous_law(g, seed):
    """Periodic updates with constant v_d and no saturation: 1ᵀLθ = 0 at every frame, so the
    average of θ moves at exactly v_d (tolerance 1e-9 m)."""
    n, extra = g
    graph = random_connected_graph(extra, n)
    gamma0 = np.random.default_rng(seed).uniform(-20, 20, n)
    _, th = run_team(graph, list(gamma0), Mode.PERIODIC, 0.3, frames=300, gain=2.0)
    t = np.arange(300) * FRAME_US / 1e6
    drift = th.mean(axis=1) - (gamma0.mean() + 5.0 * t)
    assert np.max(np.abs(drift)) < 1e-9
    # and the disagreement decays at least like exp(−k λ2 t): |δ| ≤ |δ0| e^{−kλ2 t}, and
    # ptp(θ) ≤ 2|δ|, |δ0| ≤ √n ptp(θ0)  (1 % slack for the discrete step)
    bound = 2 * math.sqrt(n) * np.ptp(gamma0) * math.exp(-2.0 * graph.algebraic_connectivity() * t[-1])
    assert np.ptp(th[-1]) <= 1.01 * bound + 1e-9


@settings(max_examples=30, deadline=None)
@given(g=graphs, seed=st.integers(0, 2**31), beta=st.floats(0.05, 0.9),
       mode=st.sampled_from([Mode.EVENT, Mode.SELF]), mu=st.sampled_from([0.0, 0.01]))
def test_inter_event_times_never_below_the_lower_bound(g, seed, beta, mode, mu):
    n, extra = g
    graph = random_connected_graph(extra, n)
    gamma0 = list(np.random.default_rng(seed).uniform(-10, 10, n))
    coords, _ = run_team(graph, gamma0, mode, beta, mu, frames=400)
    b = lower_bound(beta, n)
    for c in coords.values():
        times = np.array([e.t_s for e in c.events])
        if len(times) > 1:
            assert np.min(np.diff(times)) >= b - 1e-9


def knowledge_q(agent, events, t, frame_s, vd, delivered_after):
    """Independent reconstruction of agent i's q_i(t): its own θ from its own events, each
    neighbour's θ from the last event of that neighbour that had reached i by t. ``events``
    lists each agent's events in time order (checked by ``assert_in_time_order``)."""
    def theta_of(evs, t_now, known_after):
        # the events with t_s + known_after <= t_now + 1e-12 are a prefix of the list
        known = bisect.bisect_right(evs, t_now + 1e-12, key=lambda e: e.t_s + known_after)
        assert known > 0, "no event of this aircraft known yet"
        e = evs[known - 1]
        return e.theta_m + (vd + e.vr_mps) * (t_now - e.t_s)

    own = theta_of(events[agent.p.agent_id], t, 0.0)
    return sum(own - theta_of(events[j], t, delivered_after) for j in agent.p.neighbours)


def assert_in_time_order(events) -> None:
    for aid, evs in events.items():
        assert all(a.t_s <= b.t_s for a, b in zip(evs, evs[1:])), aid


@pytest.mark.parametrize("mu", [0.0, 0.01])
def test_self_schedule_equals_a_fine_step_event_check(mu):
    """On the paper's graph, every self-triggered event is where a check of rule (17) on a grid
    100× finer than the guidance step, over an independent reconstruction of q_i(t) from the
    run's event records, first finds a violation — up to one guidance step.

    The reconstruction is the true q_i (each neighbour's θ from its own events, as of their
    stamps): at frame instants it is exactly what the agent knows (news of an event at frame k
    arrives at frame k + 1, before θ_j has moved with the new v_r,j), and in between it is what
    an agent with instantaneous links would know.

    Tolerance: margins within ±1e-9 m are numerical noise (with μ = 0 the rule keeps acting on
    q of order 1e-12 m after consensus, far below the roundoff of θ ~ 100 m); a violation must
    be clear (> 1e-9) to count as too early, and may be marginal (> −1e-9) to count as found.
    """
    graph = Graph((1, 2, 3), ((1, 2), (1, 3)))
    beta, frame_s, vd = 1 / 3, FRAME_US / 1e6, 5.0
    tol = 1e-9
    coords, _ = run_team(graph, [0.0, 2.0, 4.0], Mode.SELF, beta, mu, frames=2000)
    events = {aid: c.events for aid, c in coords.items()}
    assert_in_time_order(events)
    b = lower_bound(beta, 3)
    meaningful = 0
    for aid, c in coords.items():
        evs = events[aid]
        for k in range(len(evs) - 1):
            t_k, q_ref = evs[k].t_s, evs[k].q_m
            t_next = evs[k + 1].t_s
            n = int(round((t_next - t_k) / (frame_s / 100)))
            grid = sorted({t_k + b, *(t_k + m * frame_s / 100 for m in range(n + 1)),
                           *(t_k + f * frame_s - 1e-7 for f in range(1, int(round(
                               (t_next - t_k) / frame_s)) + 1))})
            grid = [t for t in grid if t_k + b - 1e-12 <= t <= t_next + 1e-12]
            margins = [(t, rule_margin(q_ref, knowledge_q(c, events, t, frame_s, vd, 0.0),
                                       beta, mu)) for t in grid]
            early = [t for t, m in margins if m > tol and t < t_next - frame_s - 1e-9]
            assert not early, f"aircraft {aid}: rule violated at {early[0]}, event only at {t_next}"
            window = [m for t, m in margins if t >= t_next - frame_s - 1e-9]
            assert max(window) > -tol, f"aircraft {aid}: event at {t_next} without a violation"
            meaningful += abs(q_ref) > 1e-6
    assert meaningful > 30


@pytest.mark.parametrize("mu", [0.0, 0.01])
def test_event_and_self_modes_agree_up_to_one_step(mu):
    """Same graph and start: the event and self runs fire at the same frames (within one step).

    They may part where the rule is violated only for less than a guidance step: ``self``
    computes the violation instant exactly and fires at the next frame, ``event`` samples the
    rule at frames and misses it. The test checks that the first parting, if any, is such a
    window (the self run's reconstruction is violated at its scheduled instant and not at the
    frames around it) and that the event counts stay within 5 %.
    """
    graph = Graph((1, 2, 3), ((1, 2), (1, 3)))
    beta, frame_s = 1 / 3, FRAME_US / 1e6
    ce, _ = run_team(graph, [0.0, 2.0, 4.0], Mode.EVENT, beta, mu, frames=2000)
    cs, _ = run_team(graph, [0.0, 2.0, 4.0], Mode.SELF, beta, mu, frames=2000)
    events_s = {aid: c.events for aid, c in cs.items()}
    assert_in_time_order(events_s)
    partings = 0
    for aid in (1, 2, 3):
        te = [e.t_s for e in ce[aid].events]
        ts = [e.t_s for e in cs[aid].events]
        assert abs(len(te) - len(ts)) <= 0.05 * len(te)
        k = next((i for i, (a, b) in enumerate(zip(te, ts)) if abs(a - b) > frame_s + 1e-9), None)
        if k is None:
            continue
        partings += 1
        assert ts[k] < te[k], "self must be the one that fires first"
        ev = cs[aid].events[k - 1]
        b = lower_bound(beta, 3)
        margin = lambda t: rule_margin(ev.q_m, knowledge_q(cs[aid], events_s, t, frame_s, 5.0, 0.0),
                                       beta, mu)
        grid = np.linspace(max(ts[k] - frame_s, ev.t_s + b), ts[k], 201)[:-1]
        assert max(margin(t) for t in grid) > 0.0  # violated inside the step before the event
        assert margin(ts[k]) <= 0.0 and margin(ts[k] - frame_s) <= 0.0 or \
            ts[k] - frame_s < ev.t_s + b  # but not at the frames the event mode samples
    if mu > 0:
        assert partings == 0


def test_graph_checks():
    g = Graph((1, 2, 3), ((1, 2), (1, 3)))
    assert g.algebraic_connectivity() == pytest.approx(1.0)
    lap = g.laplacian()
    assert np.allclose(lap.sum(axis=1), 0.0)
    assert complete((1, 2, 3, 4)).algebraic_connectivity() == pytest.approx(4.0)
    assert ring((1, 2, 3, 4)).algebraic_connectivity() == pytest.approx(2.0)
    assert chain((1, 2)).neighbours(1) == (2,)
    with pytest.raises(GraphError, match="disconnected: 2 separate groups"):
        Graph((1, 2, 3, 4), ((1, 2), (3, 4))).check_connected()
    with pytest.raises(GraphError, match="not in the team"):
        Graph((1, 2), ((1, 5),))


def test_silent_neighbour_is_dropped_and_readmitted():
    p = CoordinationParams(1, (2,), 2, 5.0, mode=Mode.SELF, beta=0.3, refresh_s=1.0,
                           silence_timeout_s=2.0)
    c = Coordinator(p)
    c.start(0.0, 0.0, {2: 1.0})
    from cpf_guidance.core.types import CoordUpdate
    for k in range(1, 400):
        c.step(k * 0.01, [])
    assert [d[1:] for d in c.counters.dropped] == [(2, "silent")]
    c.step(4.0, [CoordUpdate(2, 3.99, 20.0, 0.0, 0.0, 5)])
    assert c.counters.dropped[-1][1:] == (2, "readmitted")
    assert c.active_views()
