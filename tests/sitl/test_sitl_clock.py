"""A team whose autopilots booted at different times: the autopilot clock breaks the
coordination, the unix clock (GPS time from SYSTEM_TIME) restores it exactly.

The paper's Fig. 3 mission (three unicycles, topology 1–2, 1–3, v_d = 5 m/s, μ = 0.01),
15 s, with stand-ins whose time_boot_ms read 2.0 s, 6.5 s and 0.25 s at t = 0 and whose
SYSTEM_TIME reports one simulated UNIX clock, UNIX(t) = 2020-01-01 + t (the team epoch:
then the unix clock's guidance time equals the simulated time to the microsecond, and a run
can be compared bit for bit with the shared-clock reference).

What the autopilot clock does with such a team (measured, asserted below):

- In the lockstep SITL the hold-back rule (wire/lockstep.py) keeps a message stamped on a
  clock that is ahead until the receiver's own clock reaches its stamp: aircraft 1 uses 2's
  messages 4.5 s late and 3 uses 1's 1.75 s late, while 1's messages to 2 and 3's to 1 look
  1.75-4.5 s old. Each receiver extrapolates θ_j over the wrong interval, and the
  consensus loop, with seconds of effective delay at k_c = 1/s, oscillates with a growing
  amplitude: the spread never settles (peaks of 29-37 m between 10 and 15 s in repeated
  runs, 150-170 messages counted late, 3-4 times the reference's events; the shared-clock
  run settles below 5 cm at 3.27 s). Such a session is not even deterministic (a message from a
  clock that is behind may be used in the frame it was sent or the next), so only bounds
  are asserted.
- Without the hold-back (the in-process road, and a real team in real time) the guard
  rejects the stamps of an ahead clock as from the future (> 0.5 s), and the rest of the
  traffic is extrapolated over the wrong interval: a steady formation error (27.9 m at
  15 s). 2 hears only 1, stamped 4.5 s too old, and settles v_d·4.5 s = 22.5 m ahead of it.

The unix clock learns unix_at_boot = time_unix_usec − time_boot_ms·1000 on each aircraft
and runs at t = time_boot + unix_at_boot − epoch: the boot clocks cancel exactly, and the
SITL run equals the shared-clock reference bit for bit (events, time series, summary; the
summaries differ only in the aircraft's ``clock`` report). With a UNIX time that is not the
epoch (2025-06-15, t ≈ 1.7e8 s) the guidance computes with float64 times whose resolution
is 3e-8 s: the in-process run then differs from the reference by ≤ 2e-7 m in θ, the same
events at the same frames, and a final spread within 1e-7 m.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from sitl_helpers import FIG3, ROOT

from cpf_guidance.mission import load_mission
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.sitl import SessionOptions, run_session

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share the three clock runs (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_sitl_clock")

BASE = ["coordination.mu_m=0.01", "session.duration_s=15"]
BOOTS_S = {1: 2.0, 2: 6.5, 3: 0.25}
BOOTS = [f"aircraft[{aid - 1}].standin.boot_s={b}" for aid, b in BOOTS_S.items()]
EPOCH_S = 1_577_836_800  # the team epoch, 2020-01-01T00:00:00Z
GPS = [f"session.standin_unix_time_s={EPOCH_S}"]
VD = 5.0


def spread(log, t_from: float) -> np.ndarray:
    """max − min of θ over the aircraft, frame by frame, from ``t_from`` on."""
    t = log.column(1, "t_s")
    th = np.array([log.column(a, "theta_m") for a in (1, 2, 3)])
    return (th.max(axis=0) - th.min(axis=0))[t >= t_from]


def timeseries_spread(run, t_from: float) -> np.ndarray:
    """The same, from a run folder's timeseries.csv."""
    from cpf_guidance.session.runfolder import read_timeseries
    ts = read_timeseries(run)
    t = ts[1]["t_s"]
    th = np.array([ts[a]["theta_m"] for a in (1, 2, 3)])
    return (th.max(axis=0) - th.min(axis=0))[t >= t_from]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("clock")
    ref_m = load_mission(FIG3, BASE)
    ref, ref_log = run_inprocess(ref_m, "unicycle", base / "ref", plots=False, road="autopilot")
    # the unix clock through the CLI: cpf sitl --clock unix
    r = subprocess.run([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out",
                        str(base / "unix"), "--no-plots", "--quiet", "--clock", "unix",
                        *[x for s in BASE + BOOTS + GPS for x in ("--set", s)]],
                       capture_output=True, text=True, check=False, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    unix = json.loads((base / "unix" / "summary.json").read_text())
    ap = run_session(SessionOptions(load_mission(FIG3, BASE + BOOTS + GPS), base / "autopilot",
                                    plots=False))
    return base, ref, ref_log, unix, ap


def test_unix_clock_sitl_equals_the_shared_clock_run_bit_for_bit(runs):
    base, ref, _, unix, _ = runs
    assert unix["outcome"] == "completed"
    assert unix["formation"] == ref["formation"]
    assert unix["formation"]["theta_spread_m"] < 0.05
    for a, b in zip(unix["aircraft"], ref["aircraft"]):
        clock = a.pop("clock")
        assert clock["mode"] == "unix" and clock["jumps"] == 0 and clock["waiting_frames"] == 0
        # learnt: the UNIX time of each stand-in's boot, 2020-01-01 minus its boot time
        assert clock["unix_at_boot_us"] == EPOCH_S * 1_000_000 - int(BOOTS_S[a["id"]] * 1e6)
        assert clock["max_deviation_us"] == 0 and clock["system_times"] >= 15
        b.pop("clock")
        assert a == b
    for name in ("events.csv", "timeseries.csv"):
        assert (base / "unix" / name).read_bytes() == (base / "ref" / name).read_bytes(), name
    assert unix["session"]["late_coordination"] == 0


def test_autopilot_clock_sitl_never_settles(runs):
    base, ref, _, _, ap = runs
    assert ap["outcome"] == "completed"
    assert ref["formation"]["theta_settle_time_s"] == pytest.approx(3.27)
    assert timeseries_spread(base / "ref", 10.0).max() < 0.05
    assert ap["formation"]["theta_settle_time_s"] is None
    late = timeseries_spread(base / "autopilot", 10.0)
    assert late.max() > 15.0  # peaks of the growing oscillation (≈ 31 m measured)
    # the guard cannot tell: every stamp was held back into its window or looks merely old
    assert all(a["messages_rejected"] == 0 for a in ap["aircraft"])
    # messages from a clock that is behind are all "late" by the receiver's clock
    assert ap["session"]["late_coordination"] > 50
    assert sum(a["events"] for a in ap["aircraft"]) > 2 * sum(a["events"]
                                                              for a in ref["aircraft"])
    assert all(a["clock"] == {"mode": "autopilot", "waiting_frames": 0, "held_frames": 0}
               for a in ap["aircraft"])


def test_autopilot_clock_without_hold_back_is_biased_and_rejects_future_stamps():
    """In process (no lockstep hold-back, as a real team in real time): 1 rejects 2's
    stamps (4.5 s ahead) and 3 rejects 1's (1.75 s ahead) as from the future; 2, hearing
    1's stamps 4.5 s too old, settles v_d·4.5 s ahead of it."""
    s, log = run_inprocess(load_mission(FIG3, BASE + BOOTS), "unicycle", None, plots=False,
                           road="autopilot")
    rej = {a["id"]: a["rejected_by_reason"] for a in s["aircraft"]}
    assert rej[1].get("from_the_future", 0) > 20 and rej[3].get("from_the_future", 0) > 20
    assert rej[2] == {}
    assert s["formation"]["theta_settle_time_s"] is None
    assert spread(log, 10.0).min() > 20.0
    th = {a: log.column(a, "theta_m")[-1] for a in (1, 2, 3)}
    assert th[2] - th[1] == pytest.approx(VD * (BOOTS_S[2] - BOOTS_S[1]), abs=0.1)


def test_unix_clock_away_from_the_epoch_is_within_float_resolution():
    """GPS time 2025-06-15 (t ≈ 1.7e8 s): not bit-identical to the reference, but the same
    events at the same frames and θ within 2e-7 m (float64 times resolve 3e-8 s there)."""
    ref, ref_log = run_inprocess(load_mission(FIG3, BASE), "unicycle", None, plots=False,
                                 road="autopilot")
    s, log = run_inprocess(load_mission(FIG3, [*BASE, *BOOTS, "session.clock=unix",
                                               "session.standin_unix_time_s=1750000000"]),
                           "unicycle", None, plots=False, road="autopilot")
    assert [a["events"] for a in s["aircraft"]] == [a["events"] for a in ref["aircraft"]]
    for aid in (1, 2, 3):
        a, b = ref_log.events[aid], log.events[aid]
        assert [e.kind for e in a] == [e.kind for e in b]
        assert max(abs(x.t_s - y.t_s) for x, y in zip(a, b)) < 1e-7
        assert np.nanmax(np.abs(ref_log.column(aid, "theta_m")
                                - log.column(aid, "theta_m"))) < 2e-7
    assert abs(s["formation"]["theta_spread_m"] - ref["formation"]["theta_spread_m"]) < 1e-7
    assert s["aircraft"][1]["clock"]["offset_s"] == pytest.approx(1_750_000_000 - EPOCH_S - 6.5)


def test_unix_clock_without_gps_time_never_flies():
    """Stand-ins without GPS time (time_unix_usec = 0): every companion waits, sends no
    command and no coordination; the stand-ins fly on without them (their GUIDED lapse)."""
    s, log = run_inprocess(load_mission(FIG3, ["session.duration_s=3", *BOOTS,
                                               "session.clock=unix"]),
                           "unicycle", None, plots=False, road="autopilot")
    assert s["outcome"] == "no_clock"  # not a completed flight: the reason names who
    assert s["reason"].startswith("aircraft 1, 2, 3: clock unix, but no UNIX time")
    for a in s["aircraft"]:
        assert a["final_state"] == "waiting_clock" and a["events"] == 0
        assert a["messages_sent"] == 0 and a["speed_commands"] == 0
        c = a["clock"]
        assert c["waiting_frames"] == 300 and c["no_unix_time"] == 3 and c["unix_at_boot_us"] is None
    assert np.isnan(log.column(1, "theta_m")).all()


def test_companion_clock_option_overrides_the_mission(tmp_path):
    from cpf_guidance.companion.process import CompanionOptions, CompanionProcess
    from cpf_guidance.companion.clock import ClockMode
    from cpf_guidance.session.sitl import assign_ports

    m = assign_ports(load_mission(FIG3, ["session.clock=unix"]))
    url = f"udpout://127.0.0.1:{m.aircraft[0].link.autopilot_port}"
    for opt, want in ((None, ClockMode.UNIX), (ClockMode.AUTOPILOT, ClockMode.AUTOPILOT)):
        proc = CompanionProcess(CompanionOptions(m, 1, url, clock=opt))
        try:
            assert proc.core.cfg.clock is want and proc.core.clock.mode is want
        finally:
            proc.close()
    from cpf_guidance.cli import build_parser
    args = build_parser().parse_args(["companion", "--mission", FIG3, "--aircraft", "1",
                                      "--autopilot", url, "--clock", "unix"])
    assert args.clock == "unix"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["companion", "--mission", FIG3, "--aircraft", "1",
                                   "--autopilot", url, "--clock", "gps"])
