"""The paper's Fig. 3 mission on the unicycle-plus-lag model (MATH.md, "What the paper reports")."""

import numpy as np
import pytest

from cpf_guidance.mission import load_mission
from cpf_guidance.session.inprocess import run_inprocess

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share the six Fig. 3 runs (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_paper")

PAPER_EVENTS = (19, 16, 20)


def run(mode, mu, **more):
    sets = [f"coordination.mode={mode}", f"coordination.mu_m={mu}"]
    sets += [f"{k}={v}" for k, v in more.items()]
    return run_inprocess(load_mission("mission_configs/paper_fig3.yaml", sets), plots=False)


@pytest.fixture(scope="module")
def runs():
    return {(mode, mu): run(mode, mu) for mode in ("periodic", "event", "self")
            for mu in (0.0, 0.01)}


def test_event_counts_beside_the_paper(runs, capsys):
    with capsys.disabled():
        print("\n  paper Fig. 3 (20 s, 0.01 s steps): events per aircraft")
        print(f"    {'mode':9s} {'mu':>5s}  {'events':>16s}  {'final θ spread (m)':>16s}")
        print(f"    {'paper':9s} {'':>5s}  {str(PAPER_EVENTS):>16s}  (2000 periodic)")
        for (mode, mu), (s, _) in sorted(runs.items()):
            ev = tuple(a["events"] for a in s["aircraft"])
            print(f"    {mode:9s} {mu:5.2f}  {str(ev):>16s}  {s['formation']['theta_spread_m']:16.3g}")
    per = runs[("periodic", 0.0)][0]
    assert [a["events"] for a in per["aircraft"]] == [2000] * 3
    assert per["periodic_equivalent_updates"] == 2000
    # μ = 0: an exact implementation gives ~200/80/80 (the rate does not fall at consensus)
    ev0 = [a["events"] for a in runs[("self", 0.0)][0]["aircraft"]]
    assert 150 <= ev0[0] <= 240 and all(60 <= e <= 120 for e in ev0[1:])
    # μ = 0.01: the paper's order of magnitude, about 20 each
    ev1 = [a["events"] for a in runs[("self", 0.01)][0]["aircraft"]]
    assert all(12 <= e <= 30 for e in ev1)


@pytest.mark.parametrize("mode", ["periodic", "event", "self"])
@pytest.mark.parametrize("mu", [0.0, 0.01])
def test_consensus_speed_and_path_following(runs, mode, mu):
    s, log = runs[(mode, mu)]
    assert s["outcome"] == "completed"
    # consensus: final spread below 0.05 m for μ ≤ 0.01
    assert s["formation"]["theta_spread_m"] < 0.05
    # formation speed → 5 m/s (mean dθ/dt over the last second, 1 % tolerance)
    assert s["formation"]["mean_speed_mps"] == pytest.approx(5.0, rel=0.01)
    for a in s["aircraft"]:
        # each aircraft's cross-track error settles: inside 0.5 m before 10 s and for good
        assert a["cross_track_settled"] and a["cross_track_settle_s"] < 10.0
        xt = log.column(a["id"], "cross_track_m")
        assert np.max(np.abs(xt[-500:])) < 0.05
        # the along-track error e1 → ε1-trailing point: |e| small at the end
        e1, e2 = log.column(a["id"], "e1_m")[-1], log.column(a["id"], "e2_m")[-1]
        assert np.hypot(e1, e2) < 0.05


def test_same_seed_same_summary_with_noise():
    """Two runs with the same seed (and estimation noise on) give identical summaries, wall
    times aside; another seed gives a different one."""
    def summary(seed):
        s, log = run("self", 0.01, **{"environment.noise.position_m": 0.05, "seed": seed})
        s = dict(s)
        s.pop("wall_s"), s.pop("real_time_factor"), s.pop("loop_wall_s")
        return s, log.column(1, "north_m")

    a, xa = summary(11)
    b, xb = summary(11)
    c, xc = summary(12)
    assert a == b and np.array_equal(xa, xb)
    assert not np.array_equal(xa, xc)


def test_query_protocol_reaches_consensus_and_counts_its_exchanges():
    """The paper's protocol: 2|N_i| + 1 data exchanges per event (|N_i| queries, |N_i| replies,
    one broadcast of q), none for the opening event; consensus as with the broadcast."""
    s, _ = run("self", 0.01, **{"coordination.protocol": "query"})
    assert s["formation"]["theta_spread_m"] < 0.05
    degree = {1: 2, 2: 1, 3: 1}
    expected = sum((a["events"] - 1) * (2 * degree[a["id"]] + 1) + 1 for a in s["aircraft"])
    assert sum(a["exchanges"] for a in s["aircraft"]) == expected
    # every datagram sent is received (lossless bus), and queries cost more than broadcasts
    assert sum(a["messages_sent"] for a in s["aircraft"]) == sum(
        a["messages_received"] for a in s["aircraft"])
    b, _ = run("self", 0.01)
    assert s["totals"]["messages_sent"] > b["totals"]["messages_sent"]


def test_refresh_bounds_staleness_under_loss():
    """With 30 % loss and T_max = 1 s the team still converges (spread < 0.05 m) and no agent
    goes longer than T_max (+ one step) without an update."""
    s, log = run("self", 0.01, **{"network.loss": 0.3, "coordination.refresh_s": 1.0})
    assert s["network"]["lost"] > 0
    assert s["formation"]["theta_spread_m"] < 0.05
    for a in s["aircraft"]:
        t = np.array([e.t_s for e in log.events[a["id"]]])
        assert np.max(np.diff(t)) <= 1.0 + 0.01 + 1e-9
