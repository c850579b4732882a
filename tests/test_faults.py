"""The mission's fault timeline, flown in process on the autopilot road (unicycle stand-ins).

Circle mission (chain 1–2–3), refresh 2 s, silence timeout 5 s, 80 s; faults at 40 s.
"""

import pytest

from cpf_guidance.mission import FaultKind, MissionError, load_mission
from cpf_guidance.mission.faults import FaultTimeline
from cpf_guidance.session.inprocess import run_inprocess

BASE = ["coordination.mu_m=0.01", "coordination.refresh_s=2",
        "coordination.silence_timeout_s=5", "session.duration_s=80"]


def fly(fault=None):
    sets = BASE + ([f"faults=[{fault}]"] if fault else [])
    s, log = run_inprocess(load_mission("mission_configs/circle_team.yaml", sets),
                           plots=False, road="autopilot")
    assert s["outcome"] == "completed"
    return s, {a["id"]: a for a in s["aircraft"]}, log


def whys(a):
    return [(d["neighbour"], d["why"]) for d in a["dropped"]]


def test_a_killed_companion_is_dropped_and_the_rest_keep_formation():
    s, ac, log = fly("{t_s: 40, kind: kill_companion, aircraft: 3}")
    assert whys(ac[2]) == [(3, "silent")]
    t_drop = ac[2]["dropped"][0]["t_s"]
    # last heard within one refresh (2 s) before 40 s, then the 5 s timeout
    assert 40.0 - 2.0 + 5.0 <= t_drop <= 40.0 + 5.0 + 0.05
    assert s["formation"]["theta_spread_m"] < 0.5  # 1 and 2 still agree
    assert ac[1]["cross_track_rms_m"] < 1.0 and ac[2]["cross_track_rms_m"] < 1.0
    # but the aircraft are no longer a formation: 3 flies off, the others go on
    assert s["formation"]["aircraft_spread_m"] > 50.0 and s["converged"] is False
    assert ac[3]["along_track_error_m"] < -50.0
    assert "aircraft[3].cross_track_rms_m" in {x["figure"] for x in s["convergence_failures"]}


def test_an_autopilot_link_cut_stops_commands_then_resumes():
    s, ac, log = fly("{t_s: 40, kind: autopilot_link_cut, aircraft: 1, duration_s: 5}")
    # last telemetry at 39.98 s, declared lost 1 s later
    assert ac[1]["autopilot_lost_s"] == [pytest.approx(40.98)]
    assert ac[1]["autopilot_back_s"] == [pytest.approx(45.0)]
    assert whys(ac[2]) == [(1, "left"), (1, "readmitted")]
    assert whys(ac[1]) == []  # it did not drop its neighbour while away
    assert s["formation"]["theta_spread_m"] < 0.5


def test_leaving_guided_is_announced_and_the_neighbours_wait():
    s, ac, log = fly("{t_s: 40, kind: leave_guided, aircraft: 2, duration_s: 10, mode: FBWA}")
    for n in (1, 3):
        assert whys(ac[n]) == [(2, "left"), (2, "readmitted")]
        left, back = (d["t_s"] for d in ac[n]["dropped"])
        assert left == pytest.approx(40.02) and back == pytest.approx(50.02)
    # commands stopped while out of GUIDED: no status logged, then back on the path
    import numpy as np
    t = log.column(2, "t_s")
    gamma = log.column(2, "gamma_m")
    assert np.all(np.isnan(gamma[(t > 40.01) & (t < 49.99)]))
    assert np.abs(log.column(2, "cross_track_m")[-100:]).max() < 1.0
    assert s["formation"]["theta_spread_m"] < 0.5
    # the aircraft's spread shows the 10 s away from the path; θ did not
    assert s["formation"]["aircraft_spread_p95_m"] > 10.0


def test_a_silent_neighbour_is_dropped_and_readmitted():
    s, ac, _ = fly("{t_s: 40, kind: silence, aircraft: 2, duration_s: 10}")
    assert whys(ac[1]) == [(2, "silent"), (2, "readmitted")]
    assert s["network"]["lost"] > 0


def test_faults_are_validated():
    with pytest.raises(MissionError) as exc:
        load_mission("mission_configs/circle_team.yaml",
                     ["faults=[{t_s: 500, kind: silence, aircraft: 7}]"])
    fields = {p.field for p in exc.value.problems}
    assert {"faults[0].aircraft", "faults[0].duration_s", "faults[0].t_s"} <= fields
    m = load_mission("mission_configs/circle_team.yaml",
                     ["faults=[{t_s: 5, kind: leave_guided, aircraft: 1, duration_s: 2}]"])
    with pytest.raises(MissionError, match="autopilot road"):
        run_inprocess(m, plots=False, road="direct")


def test_per_link_faults():
    sets = BASE + ["network.links=[{from: 1, to: 2, loss: 1.0}]", "session.duration_s=20"]
    s, _ = run_inprocess(load_mission("mission_configs/circle_team.yaml", sets), plots=False)
    a = {x["id"]: x for x in s["aircraft"]}
    assert a[2]["messages_received"] == a[3]["messages_sent"]  # nothing from 1 reached 2
    assert s["network"]["lost"] == a[1]["messages_sent"]


def test_every_fault_kind_has_its_timeline_rule():
    """One event of each FaultKind at t = 5 s for 2 s (both on frames of the 50 Hz mission);
    each shows in the timeline's answer for its kind only, on [t, t + duration) (the kill:
    from t on)."""
    events = {FaultKind.KILL_COMPANION: "{t_s: 5, kind: kill_companion, aircraft: 1}",
              FaultKind.AUTOPILOT_LINK_CUT:
                  "{t_s: 5, kind: autopilot_link_cut, aircraft: 1, duration_s: 2}",
              FaultKind.SILENCE: "{t_s: 5, kind: silence, aircraft: 1, duration_s: 2}",
              FaultKind.LEAVE_GUIDED:
                  "{t_s: 5, kind: leave_guided, aircraft: 1, duration_s: 2, mode: LOITER}"}
    assert set(events) == set(FaultKind)
    for kind, event in events.items():
        m = load_mission("mission_configs/circle_team.yaml", [f"faults=[{event}]"])
        assert m.faults[0].kind is kind
        tl = FaultTimeline(m)
        t0, t_end = 5_000_000, 7_000_000
        answers = {FaultKind.KILL_COMPANION: [tl.killed(1, t) for t in (t0 - 1, t0, t_end)],
                   FaultKind.AUTOPILOT_LINK_CUT: [tl.link_cut(1, t) for t in (t0 - 1, t0, t_end)],
                   FaultKind.SILENCE: [tl.silenced(1, t) for t in (t0 - 1, t0, t_end)],
                   FaultKind.LEAVE_GUIDED: [[c.mode for c in tl.modes_at(t)]
                                            for t in (t0 - 1, t0, t_end)]}
        expected = {FaultKind.KILL_COMPANION: [False, True, True],
                    FaultKind.AUTOPILOT_LINK_CUT: [False, True, False],
                    FaultKind.SILENCE: [False, True, False],
                    FaultKind.LEAVE_GUIDED: [[], ["LOITER"], ["GUIDED"]]}
        quiet = {FaultKind.KILL_COMPANION: [False] * 3, FaultKind.AUTOPILOT_LINK_CUT: [False] * 3,
                 FaultKind.SILENCE: [False] * 3, FaultKind.LEAVE_GUIDED: [[], [], []]}
        assert answers == {**quiet, kind: expected[kind]}, kind
