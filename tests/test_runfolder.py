"""The run's summary: the formation figures of the aircraft (truth), converged, short runs.

The aircraft figures are checked against logs built by hand with known positions (the spread
is then known by construction, independently of the path code), and against the scenarios
where the virtual targets' θ says nothing about the aircraft: a killed companion, an
aircraft out of GUIDED, a speed the airframe cannot fly.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cpf_guidance.cli import main
from cpf_guidance.mission import aircraft_path, load_mission, parse_mission
from cpf_guidance.session.runfolder import (
    RunOutcome, TeamLog, aircraft_formation, along_path_progress, summarize,
)
from cpf_guidance.session.inprocess import run_inprocess

RATE_HZ = 10.0


def mission(path: dict, aircraft: list[dict], duration_s: float = 10.0, **evaluation):
    return parse_mission({
        "path": path, "speed": {"vd_mps": 5.0}, "guidance": {"rate_hz": RATE_HZ},
        "aircraft": aircraft, "session": {"duration_s": duration_s},
        "evaluation": {"settle_band_m": 1.0, "cross_track_band_m": 2.0, **evaluation}})


def summary_of(log: TeamLog, outcome: RunOutcome = RunOutcome.COMPLETED, reason: str = ""):
    s = summarize(log, model="unicycle", transport="inproc", wall_s=1.0, outcome=outcome,
                  reason=reason)
    json.dumps(s, allow_nan=False)  # a valid summary.json: NaN written as null
    return s


LINE = {"type": "line", "start_ne_m": [0.0, 0.0], "heading_deg": 0.0}
# s_i of 0, +20, −20 m and lateral offsets: on a line, neither may matter to the spread
TEAM = [{"id": 1, "along_m": 0.0, "lateral_m": 0.0},
        {"id": 2, "along_m": 20.0, "lateral_m": 10.0},
        {"id": 3, "along_m": -20.0, "lateral_m": -10.0}]


def line_log(m, n: int) -> tuple[TeamLog, np.ndarray, np.ndarray]:
    """Aircraft at north = 5 t + s_i + err_i(t) on their lines, err known: (log, t, err)."""
    t = np.arange(n) / RATE_HZ
    err = np.array([0.0 * t, 30.0 * np.exp(-t) + 0.2, -30.0 * np.exp(-t) - 0.1])
    log = TeamLog(m)
    for r, a in enumerate(m.aircraft):
        for k in range(n):
            log.add(a.id, float(t[k]), {"north_m": 5.0 * t[k] + a.along_m + err[r, k],
                                        "east_m": a.lateral_m, "alt_m": 100.0}, None)
    return log, t, err


def test_aircraft_spread_of_a_hand_built_line_formation():
    m = mission(LINE, TEAM)
    log, t, err = line_log(m, 100)
    s = summary_of(log)
    f = s["formation"]
    spread = err.max(axis=0) - err.min(axis=0)  # by construction, the mean cancels
    assert f["aircraft_spread_m"] == pytest.approx(spread[-1], abs=1e-9)
    assert f["aircraft_spread_m"] == pytest.approx(0.3, abs=5e-3)
    # 60 e^{−t} + 0.3 < 1 from t > ln(60 / 0.7) = 4.45 s: the first frame after is 4.5 s
    assert f["aircraft_settle_time_s"] == pytest.approx(4.5)
    assert f["aircraft_settled"] is True
    after = t >= 4.5  # from the settle time
    assert f["aircraft_spread_p95_m"] == pytest.approx(np.percentile(spread[after], 95))
    mean = err.mean(axis=0)
    for r, a in enumerate(s["aircraft"]):
        assert a["along_track_error_m"] == pytest.approx(err[r, -1] - mean[-1], abs=1e-9)
        e = err[r] - mean
        assert a["along_track_rms_m"] == pytest.approx(np.sqrt(np.mean(e[after] ** 2)))
        assert a["target_lag_m"] is None  # no virtual target logged
    # no θ was logged: the virtual targets' figures are unknown, not zero
    assert f["theta_spread_m"] is None and f["theta_settle_time_s"] is None
    assert s["outcome"] == "completed" and s["converged"] is True
    assert s["convergence_failures"] == []


def test_a_formation_that_never_settles_does_not_converge_and_says_which_figure():
    m = mission(LINE, TEAM, settle_band_m=0.25)  # the final spread is 0.3 m
    log, t, err = line_log(m, 100)
    s = summary_of(log)
    assert s["converged"] is False
    (fail,) = s["convergence_failures"]
    assert fail["figure"] == "formation.aircraft_spread_m"
    assert fail["value"] == pytest.approx(0.303, abs=1e-3) and fail["band_m"] == 0.25
    assert fail["why"] == "aircraft spread 0.303 m vs settle band 0.25 m (never settled)"
    # never inside the band: the p95 is over the second half of the run
    spread = err.max(axis=0) - err.min(axis=0)
    assert s["formation"]["aircraft_spread_p95_m"] == pytest.approx(
        np.percentile(spread[t >= 5.0], 95))


def test_closed_path_progress_is_unwrapped_and_the_spread_is_taken_modulo_the_lap():
    circle = {"type": "circle", "center_ne_m": [0.0, 0.0], "radius_m": 50.0}
    m = mission(circle, [{"id": 1, "lateral_m": 0.0}, {"id": 2, "lateral_m": -10.0}],
                duration_s=60.0)
    lap = 2 * math.pi * 50.0
    n = int(60 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    # aircraft 2 flies one lap more during the run and ends 0.5 m of γ ahead
    gammas = {1: 5.0 * t, 2: 5.0 * t + (lap + 0.5) * t / t[-1]}
    log = TeamLog(m)
    for aid, g in gammas.items():
        path = aircraft_path(m, aid)
        for k in range(n):
            pn, pe = path.position(float(g[k]))
            log.add(aid, float(t[k]), {"north_m": pn, "east_m": pe, "alt_m": 100.0}, None)
    form = aircraft_formation(m, log.series())
    for r, aid in enumerate(form.ids):
        np.testing.assert_allclose(form.progress_m[r], gammas[aid], atol=1e-6)
    assert form.spread_m[-1] == pytest.approx(0.5, abs=1e-6)
    # half-way, aircraft 2 is half a lap ahead: the wrapped difference is ±L/2
    assert form.spread_m[n // 2] == pytest.approx(0.5 * lap, abs=2.0)
    s = summary_of(log)
    assert s["formation"]["aircraft_spread_m"] == pytest.approx(0.5, abs=1e-6)
    assert s["aircraft"][1]["along_track_error_m"] == pytest.approx(0.25, abs=1e-6)


def test_progress_follows_a_survey_leg_not_its_neighbour():
    """A lawnmower's legs 30 m apart: an aircraft 20 m off its leg (closer to the next one)
    keeps its progress on its own leg, frame after frame."""
    m = mission({"type": "lawnmower", "leg_m": 300.0, "spacing_m": 30.0, "legs": 4},
                [{"id": 1}])
    path = aircraft_path(m, 1)
    g = np.linspace(50.0, 250.0, 200)  # along the first leg (north), 20 m to its right
    north = g.copy()
    east = np.full_like(g, 20.0)
    prog = along_path_progress(path, north, east, gamma_m=np.full_like(g, 50.0))
    np.testing.assert_allclose(prog, g, atol=1e-9)


def test_summarize_never_crashes_on_a_short_run():
    m = mission(LINE, TEAM)
    empty = TeamLog(m)
    s = summary_of(empty)  # no frame at all, said to be completed
    assert s["outcome"] == "incomplete" and "0 of the session's 100 frames" in s["reason"]
    assert s["converged"] is False
    assert [x["figure"] for x in s["convergence_failures"]] == ["outcome", "frames"]
    assert s["duration_s"] == 0.0 and s["periodic_equivalent_updates"] == 0
    assert set(s["formation"]) == {"aircraft_spread_m", "aircraft_spread_p95_m",
                                   "aircraft_settle_time_s", "aircraft_settled",
                                   "theta_spread_m", "theta_settle_time_s", "settle_band_m",
                                   "mean_speed_mps"}
    assert all(s["formation"][k] is None for k in ("aircraft_spread_m", "theta_spread_m",
                                                    "mean_speed_mps"))
    assert len(s["aircraft"]) == 3
    # an early end keeps its own outcome and reason
    s = summary_of(TeamLog(m), RunOutcome.TIMEOUT, "no lockstep ack for t = 0.05 s")
    assert s["outcome"] == "timeout" and s["reason"] == "no lockstep ack for t = 0.05 s"
    # one frame
    log, _, _ = line_log(m, 1)
    s = summary_of(log, RunOutcome.TIMEOUT, "x")
    assert s["periodic_equivalent_updates"] == 1 and s["formation"]["mean_speed_mps"] is None
    assert s["formation"]["aircraft_spread_m"] == pytest.approx(60.3)
    # aircraft with frames of unequal length: the team figures over the common frames
    log, _, err = line_log(m, 10)
    log.truncate(2, 5), log.truncate(3, 7)
    s = summary_of(log, RunOutcome.CHILD_DIED, "companion_2 exited")
    assert s["periodic_equivalent_updates"] == 5 and s["duration_s"] == pytest.approx(0.5)
    assert s["formation"]["aircraft_spread_m"] == pytest.approx(err[:, 4].max()
                                                                - err[:, 4].min())
    # an aircraft that logged nothing: its figures and the team's are unknown
    log, _, _ = line_log(m, 10)
    log.truncate(3, 0)
    s = summary_of(log, RunOutcome.TIMEOUT, "x")
    assert s["formation"]["aircraft_spread_m"] is None
    assert s["aircraft"][2]["cross_track_rms_m"] is None


def test_a_run_of_one_frame_writes_a_complete_summary(tmp_path):
    m = load_mission("mission_configs/paper_fig3.yaml", ["session.duration_s=0.01"])
    s, _ = run_inprocess(m, out=tmp_path / "run", plots=True)
    assert s["outcome"] == "completed" and s["periodic_equivalent_updates"] == 1
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["converged"] in (
        True, False)


# --------------------------------------------------------------------------- the scenarios
def test_a_killed_companion_is_a_large_aircraft_spread_and_no_convergence(tmp_path, capsys):
    """The default mission (JSBSim), aircraft 3's companion killed at 60 s: θ of the two left
    still agrees to centimetres, but aircraft 3 turns away: the aircraft's spread is
    hundreds of metres, the run did not converge, and the CLI says so."""
    out = tmp_path / "kill"
    rc = main(["simulate", "mission_configs/default.yaml", "--duration", "120", "--out",
               str(out), "--no-plots", "--set",
               "faults=[{t_s: 60, kind: kill_companion, aircraft: 3}]"])
    assert rc == 0  # the run itself completed
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "completed"
    assert s["formation"]["theta_spread_m"] < 0.05  # what the summary used to report
    assert s["formation"]["aircraft_spread_m"] > 500.0
    assert s["formation"]["aircraft_settle_time_s"] is None
    assert s["converged"] is False
    figures = {x["figure"] for x in s["convergence_failures"]}
    assert figures == {"formation.aircraft_spread_m", "aircraft[3].cross_track_rms_m"}
    assert s["aircraft"][2]["along_track_error_m"] < -500.0
    printed = capsys.readouterr().out
    assert "did NOT converge: aircraft spread" in printed
    assert "aircraft 3 cross-track RMS" in printed and "vs band 5 m" in printed


def test_an_aircraft_out_of_guided_shows_in_the_aircraft_spread():
    """Aircraft 2 in LOITER for 20 s from 50 s: it falls hundreds of metres behind and does
    not catch up by the end; θ does not move."""
    m = load_mission("mission_configs/default.yaml", [
        "session.duration_s=100",
        "faults=[{t_s: 50, kind: leave_guided, aircraft: 2, duration_s: 20, mode: LOITER}]"])
    s, log = run_inprocess(m, plots=False)
    f = s["formation"]
    assert s["outcome"] == "completed"
    assert f["theta_spread_m"] < 0.05 and f["theta_settle_time_s"] < 40.0
    assert f["aircraft_spread_p95_m"] > 100.0  # never settled: the second half, the excursion
    assert f["aircraft_spread_m"] > 10.0 and s["converged"] is False
    form = aircraft_formation(m, log.series())
    before = form.t_s < 50.0
    assert form.spread_m[before][-200:].max() < 1.0  # in formation before the fault
    assert form.spread_m.max() > 200.0


def test_the_same_mission_without_a_fault_converges():
    m = load_mission("mission_configs/default.yaml", ["session.duration_s=60"])
    s, _ = run_inprocess(m, plots=False)
    assert s["converged"] is True and s["convergence_failures"] == []
    assert s["formation"]["aircraft_spread_m"] < 1.0
    assert s["formation"]["aircraft_settle_time_s"] < 40.0


def test_a_speed_the_airframe_cannot_fly_is_refused(capsys):
    rc = main(["check", "mission_configs/default.yaml", "--set", "speed.vd_mps=100"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "speed.vd_mps: 100 m/s along the path needs an airspeed of 100.0 m/s" in err
    assert "cpfuav's airspeed envelope 14-28 m/s (aircraft 1, 2, 3)" in err


def _reference_rows(m, adds):
    """The rows and timeseries.csv of ``adds`` kept as one dict per row (an independent
    reading of the format: t_s, the truth's keys, the agent's columns, cross_track_m from
    the previous row's γ)."""
    from cpf_guidance.session.runfolder import AGENT_COLUMNS, COLUMNS, TRUTH_COLUMNS
    rows, extra = {a.id: [] for a in m.aircraft}, []
    for aid, t_s, truth, st in adds:
        row = {"t_s": t_s, **truth}
        extra += [k for k in truth if k not in TRUTH_COLUMNS and k not in extra]
        if st is not None:
            row.update({c: getattr(st, c) for c in AGENT_COLUMNS[:10]})
            row.update(altitude_cmd_m=math.nan, event=float(st.event))
        prev = rows[aid][-1] if rows[aid] else {}
        row["cross_track_m"] = aircraft_path(m, aid).cross_track(
            truth["north_m"], truth["east_m"], st.gamma_m if st else prev.get("gamma_m", 0.0),
            window_m=500.0)[0]
        rows[aid].append(row)
    lines = [",".join([*COLUMNS, *extra])]
    for aid, rs in rows.items():
        lines += [",".join([str(aid)] + [repr(float(r.get(c, math.nan)))
                                         for c in [*COLUMNS[1:], *extra]]) for r in rs]
    return rows, "".join(line + "\r\n" for line in lines)


def test_the_spooled_log_reads_back_every_row_as_added(tmp_path, monkeypatch):
    """Rows across several spool flushes and read-back blocks, an extra column that first
    appears after rows were spooled, rows with and without a status: the log reads back as
    a plain list of dicts would (row by row, column by column, timeseries.csv byte for byte),
    and a truncated aircraft keeps its first rows."""
    import cpf_guidance.session.runfolder as rf
    from dataclasses import fields

    from cpf_guidance.core.agent import AgentStatus
    monkeypatch.setattr(rf, "SPOOL_ROWS", 7)
    monkeypatch.setattr(rf, "READ_ROWS", 5)
    m = mission(LINE, TEAM)
    log, adds = TeamLog(m), []
    rng = np.random.default_rng(3)
    for k in range(40):
        for a in m.aircraft:
            truth = {"north_m": float(rng.normal()), "east_m": -0.0 if k == 3 else 1.5,
                     "alt_m": math.nan if k == 5 else 100.0}
            if k >= 23 and a.id != 3:
                truth["throttle_norm"] = float(k)  # an extra column, late, not for all
            st = None if k % 3 == 0 else AgentStatus(**{
                f.name: (j % 2 == 0) if f.type == "bool" else 0.1 * k + j
                for j, f in enumerate(fields(AgentStatus))})
            log.add(a.id, k / RATE_HZ, truth, st)
            adds.append((a.id, k / RATE_HZ, truth, st))
    rows, csv_text = _reference_rows(m, adds)
    log.write_timeseries(tmp_path / "timeseries.csv")
    assert (tmp_path / "timeseries.csv").read_bytes() == csv_text.encode()
    got = log.rows
    for a in m.aircraft:
        assert len(got[a.id]) == log.frames(a.id) == 40
        for mine, ref in zip(got[a.id], rows[a.id], strict=True):
            assert set(ref) <= set(mine)
            for c, v in ref.items():
                assert mine[c] == v or (math.isnan(v) and math.isnan(mine[c])), c
            assert ("gamma_m" in mine) == ("gamma_m" in ref)
        for c in ("north_m", "alt_m", "throttle_norm", "gamma_m"):
            ref_col = np.array([r.get(c, math.nan) for r in rows[a.id]])
            np.testing.assert_array_equal(log.column(a.id, c), ref_col)
    assert math.copysign(1.0, log.column(1, "east_m")[3]) == -1.0  # -0.0 kept
    log.truncate(2, 9)
    assert log.frames(2) == 9 and len(log.rows[2]) == 9
    np.testing.assert_array_equal(log.column(2, "alt_m"),
                                  [r["alt_m"] for r in rows[2][:9]])


def test_an_interrupted_run_writes_its_run_folder(tmp_path, monkeypatch):
    """Ctrl-C in the frame loop: the run folder holds the frames flown, complete, and a
    summary whose outcome says so."""
    import cpf_guidance.session.inprocess as simulate
    from cpf_guidance.session.runfolder import read_timeseries
    m = load_mission("mission_configs/paper_fig3.yaml", ["session.duration_s=5"])
    calls = {"n": 0}
    advance_all = simulate._advance_all

    def interrupted(vehicles, frame_us):
        calls["n"] += 1
        if calls["n"] == 41:  # every aircraft logged its 41st frame
            raise KeyboardInterrupt
        return advance_all(vehicles, frame_us)

    monkeypatch.setattr(simulate, "_advance_all", interrupted)
    s, _ = run_inprocess(m, "unicycle", tmp_path / "run", plots=False)
    assert s["outcome"] == "interrupted" and "at t = 0.41 s" in s["reason"]
    ts = read_timeseries(tmp_path / "run")
    assert {aid: len(d["t_s"]) for aid, d in ts.items()} == {1: 41, 2: 41, 3: 41}
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["outcome"] == \
        "interrupted"


def test_read_timeseries_by_columns_and_frames(tmp_path, monkeypatch):
    """Parsed a few lines at a time, only some columns, only some frames: the same values as
    the whole file parsed at once (csv module, float())."""
    import csv as csv_mod

    import cpf_guidance.session.runfolder as rf
    monkeypatch.setattr(rf, "PARSE_LINES", 7)
    m = mission(LINE, TEAM)
    log, _, _ = line_log(m, 30)
    log.truncate(3, 21)
    log.write_timeseries(tmp_path / "timeseries.csv")
    with open(tmp_path / "timeseries.csv", newline="") as fh:
        r = csv_mod.reader(fh)
        header = next(r)
        ref = np.array([[float(x) for x in row] for row in r])
    full = rf.read_timeseries(tmp_path)
    frames = np.array([0, 4, 20, 29, 4])
    part = rf.read_timeseries(tmp_path, ("north_m", "t_s", "nope"), frames)
    for aid in (1, 2, 3):
        sel = ref[ref[:, 0] == aid]
        for j, c in enumerate(header):
            np.testing.assert_array_equal(full[aid][c], sel[:, j])
        assert list(part[aid]) == ["aircraft", "north_m", "t_s"]
        k = [f for f in (0, 4, 20, 29) if f < len(sel)]
        np.testing.assert_array_equal(part[aid]["north_m"], sel[k, header.index("north_m")])


def test_the_plots_drawn_by_a_forked_copy_are_the_ones_drawn_here(tmp_path, monkeypatch):
    """draw_plots hands about half of the figures to a forked copy of the process: every
    file is the same, byte for byte, as when this process draws them all. The forking run is
    a fresh process (one thread: this one may hold a finished test's threads, and then
    draws everything itself)."""
    import subprocess
    import sys

    from cpf_guidance.session import report

    m = load_mission("mission_configs/paper_fig3.yaml", ["session.duration_s=2"])
    run_inprocess(m, "unicycle", tmp_path / "run", plots=False)
    script = ("import sys; from cpf_guidance.session import report as r; f = r._fork; "
              "pids = []; r._fork = lambda: pids.append(f()) or pids[-1]; "
              "r.draw_plots(sys.argv[1]); assert pids and pids[0] > 0, pids")
    subprocess.run([sys.executable, "-c", script, str(tmp_path / "run")], check=True,
                   timeout=120)
    forked = {p.name: p.read_bytes() for p in (tmp_path / "run" / "plots").iterdir()}
    assert sorted(forked) == sorted(set(report.FIGURES) - {"airframe.png"})  # unicycles
    monkeypatch.setattr(report, "_fork", lambda: 0)
    here = {p.name: p.read_bytes() for p in report.draw_plots(tmp_path / "run")}
    assert here == forked
