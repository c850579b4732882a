"""The in-process JSBSim team (``cpf simulate --model jsbsim``): CPF on the project's UAV.

Runs are short for CI (durations below, stated with each bound); the full-length numbers
are in the table of ``tools/jsbsim_table.py``. The default mission settles (θ spread inside
1 m) at about 35 s, so a 45 s run already sees the settled formation.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cpf_guidance.cli import main
from cpf_guidance.core.types import AutopilotCommand
from cpf_guidance.mission import load_mission, mission_with
from cpf_guidance.vehicles.jsbsim_team import make_jsbsim_team, make_jsbsim_vehicle
from cpf_guidance.session.inprocess import run_inprocess

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share the 45 s default-mission run (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_team")

DEFAULT = "mission_configs/default.yaml"
TURBULENCE = "mission_configs/default_turbulence.yaml"


def _summary_without_wall(s: dict) -> dict:
    return {k: v for k, v in s.items()
            if k not in ("wall_s", "real_time_factor", "loop_wall_s")}


@pytest.fixture(scope="module")
def default_run():
    """The default mission (self-triggered, calm air) for 45 s."""
    m = load_mission(DEFAULT, ["session.duration_s=45"])
    return run_inprocess(m, plots=False)


def test_default_mission_converges(default_run):
    """45 s of the default mission: completed; θ spread < 1 m at the end (full-length bound,
    reached at ≈ 35 s); every aircraft within 2 m of its line over the last 15 s (the
    full-length bound is an RMS < 2 m after settling; measured ≈ 0.03 m); self-triggered
    updates ≤ 5 % of periodic already over the transient-heavy first 45 s."""
    s, log = default_run
    assert s["model"] == "jsbsim" and s["road"] == "autopilot" and s["outcome"] == "completed"
    assert s["formation"]["theta_spread_m"] < 1.0
    assert s["formation"]["theta_settle_time_s"] is not None
    periodic = s["periodic_equivalent_updates"]
    assert periodic == 900
    for a in s["aircraft"]:
        assert a["events"] <= 0.05 * periodic
        assert a["cross_track_rms_m"] < 2.0
        t = log.column(a["id"], "t_s")
        xt = log.column(a["id"], "cross_track_m")
        assert np.max(np.abs(xt[t >= 30.0])) < 2.0
        alt_err = log.column(a["id"], "alt_m") - log.column(a["id"], "altitude_cmd_m")
        assert np.max(np.abs(alt_err[t >= 30.0])) < 1.0
    assert "throttle_norm" in log.extra_columns


def test_turbulence_run_completes_finite():
    """30 s of light Tustin turbulence with a 4 m/s crosswind: no crash, nothing NaN, the
    wind is felt (the truth's wind varies) and the aircraft stay near their lines."""
    m = load_mission(TURBULENCE, ["session.duration_s=30"])
    s, log = run_inprocess(m, plots=False)
    assert s["outcome"] == "completed"
    for aid in m.ids:
        for col in ("north_m", "east_m", "alt_m", "roll_rad", "airspeed_mps", "throttle_norm"):
            assert np.all(np.isfinite(log.column(aid, col))), col
        wn = log.column(aid, "wind_n_mps")
        we = log.column(aid, "wind_e_mps")
        t = log.column(aid, "t_s")
        assert np.std(wn) > 0.2  # turbulence
        assert np.mean(we[t >= 10.0]) == pytest.approx(4.0, abs=1.5)  # steady wind, ramped in
        xt = log.column(aid, "cross_track_m")
        assert np.max(np.abs(xt[t >= 20.0])) < 5.0


def test_same_seed_same_run_different_seed_different_turbulence():
    """Determinism: the same mission and seed give the same summary (wall time aside) and
    bit-identical trajectories and events; another seed changes the turbulence (and so
    the trajectories) but not the coordination, which does not depend on the flight."""
    m = load_mission(TURBULENCE, ["session.duration_s=8"])
    a, la = run_inprocess(m, plots=False)
    b, lb = run_inprocess(m, plots=False)
    assert _summary_without_wall(a) == _summary_without_wall(b)
    for aid in m.ids:
        assert la.rows[aid] == lb.rows[aid]
        assert la.events[aid] == lb.events[aid]
    c, lc = run_inprocess(mission_with(m, seed=m.seed + 1), plots=False)
    for aid in m.ids:
        assert not np.array_equal(la.column(aid, "wind_d_mps"), lc.column(aid, "wind_d_mps"))
        assert not np.array_equal(la.column(aid, "north_m"), lc.column(aid, "north_m"))
    # aircraft of one run get different turbulence too (per-aircraft seeds)
    assert not np.array_equal(la.column(1, "wind_d_mps"), la.column(2, "wind_d_mps"))


def test_a_downdraft_near_the_ground_ends_the_run_with_crash(tmp_path, capsys):
    """Aircraft 3 starts 20 m up into a 15 m/s downdraft: it hits the ground, the run ends,
    named, exit 1, not converged. (An altitude command below the ground is refused by
    ``cpf check``.)"""
    out = tmp_path / "crash"
    rc = main(["simulate", DEFAULT, "--out", str(out), "--duration", "30", "--no-plots",
               "--set", "aircraft[2].start.alt_m=20",
               "--set", "environment.gusts=[{t_s: 1, duration_s: 10, down_mps: 15}]"])
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "crash" and s["converged"] is False
    assert s["convergence_failures"][0]["figure"] == "outcome"
    assert s["reason"].startswith("aircraft 3: crash at t = ")
    assert "ground contact" in s["reason"]
    assert s["duration_s"] < 15.0


def test_engine_without_power_stalls():
    """Throttle capped at 1 %: the altitude hold pitches up until the wing stalls."""
    m = load_mission(DEFAULT, ["session.duration_s=30",
                               "aircraft[1].airframe_overrides={throttle_max: 0.01}"])
    s, _ = run_inprocess(m, plots=False)
    assert s["outcome"] == "stall"
    assert s["reason"].startswith("aircraft 2: stall at t = ")


def test_failed_trim_writes_trim_failed_and_exits_nonzero(tmp_path, capsys):
    """A start at 8 m/s (below the lowest trimmable 10.7 m/s), let through by airframe
    overrides that claim an envelope down to 8 m/s (``cpf check`` refuses a start outside the
    envelope): TRIM_FAILED naming the aircraft and its airframe, a run folder, exit code 1."""
    out = tmp_path / "trim"
    rc = main(["simulate", DEFAULT, "--out", str(out), "--duration", "5",
               "--set", "aircraft[1].start.airspeed_mps=8",
               "--set", "aircraft[1].airframe_overrides={airspeed_min_mps: 8, "
               "stall_speed_mps: 7}"])
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "trim_failed"
    assert "aircraft 2 (airframe 'cpfuav')" in s["reason"]
    assert "8.0 m/s" in s["reason"]
    assert "trim_failed" in capsys.readouterr().out


def test_cli_run_folder_has_the_airframe_figure(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--duration", "3", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mission"] == "default" and s["model"] == "jsbsim"
    assert (out / "plots" / "airframe.png").stat().st_size > 10_000


def test_vehicle_clock_and_gusts():
    """The vehicle's clock is whole frames of integer µs, JSBSim's within rounding of it; a
    step gust is in the wind from its start to its end (to the JSBSim step); a cosine gust
    peaks at mid-duration."""
    m = load_mission(DEFAULT, [
        "environment.gusts=[{t_s: 0.5, duration_s: 0.5, east_mps: 3.0},"
        " {t_s: 1.5, duration_s: 1.0, down_mps: -2.0, shape: cosine}]",
        "environment.noise={}"])
    v = make_jsbsim_vehicle(m, 1)
    frame = m.frame_us
    seen = []
    for k in range(60):
        v.advance(frame)
        assert v.t_us == (k + 1) * frame
        assert abs(v.aircraft.t_s - v.t_us / 1e6) < 1e-9
        seen.append((v.t_us, v.state.wind_e_mps, v.state.wind_d_mps))
    # a state read at t shows the wind of the JSBSim step that ended at t
    east = {t: we for t, we, _ in seen}
    assert east[500_000] == pytest.approx(0.0, abs=1e-9)
    assert east[550_000] == pytest.approx(3.0, abs=1e-6)  # on from step 60 (t = 0.5 s)
    assert east[1_000_000] == pytest.approx(3.0, abs=1e-6)
    assert east[1_050_000] == pytest.approx(0.0, abs=1e-9)  # off from step 120
    down = {t: wd for t, _, wd in seen}
    assert down[1_500_000] == pytest.approx(0.0, abs=1e-6)
    assert min(down.values()) == pytest.approx(-2.0, abs=0.05)
    assert down[2_000_000] == pytest.approx(-2.0, abs=0.05)
    assert down[2_600_000] == pytest.approx(0.0, abs=1e-3)


def test_truth_input_is_in_the_mission_frame():
    """The stand-in's input: lat/lon from JSBSim, north/east/down in the mission frame of
    cpf_guidance.core.geodesy, heights above the origin, the wind estimate a low-pass."""
    from cpf_guidance.core.geodesy import tangent_plane

    m = load_mission(DEFAULT)
    team = make_jsbsim_team(m)
    o = m.origin
    for aid, v in team.items():
        a = m.aircraft_by_id(aid)
        v.apply(AutopilotCommand(0.2, 20.0, a.altitude_m))
        v.advance(m.frame_us * 20)
        ti = v.truth_input(o.lat_deg, o.lon_deg, o.alt_m)
        assert ti.t_us == m.frame_us * 20
        n, e, _ = tangent_plane(o.lat_deg, o.lon_deg, o.alt_m).geodetic_to_local(
            ti.lat_deg, ti.lon_deg, o.alt_m)
        assert (n, e) == pytest.approx((ti.north_m, ti.east_m), abs=1e-6)
        assert ti.alt_msl_m == pytest.approx(o.alt_m + a.altitude_m, abs=1.0)
        assert ti.rel_alt_m == pytest.approx(-ti.down_m)
        assert ti.roll_rad > 0.1 and math.isfinite(ti.wind_n_mps)
        assert 0.0 < ti.throttle_frac <= 1.0
        assert set(v.truth()) >= {"north_m", "east_m", "alt_m", "course_rad",
                                  "groundspeed_mps", "airspeed_mps", "roll_rad",
                                  "throttle_norm"}


def test_direct_road_flies_jsbsim_too():
    """``road='direct'`` (agent ↔ vehicle without the MAVLink stand-in) flies the same
    mission; the coordination is identical (it depends on the mission only)."""
    m = load_mission(DEFAULT, ["session.duration_s=10"])
    d, _ = run_inprocess(m, plots=False, road="direct")
    a, _ = run_inprocess(m, plots=False, road="autopilot")
    assert d["outcome"] == a["outcome"] == "completed"
    for x, y in zip(d["aircraft"], a["aircraft"], strict=True):
        assert x["events"] == y["events"]


def test_a_full_size_c172p_team_flies_with_the_same_inner_loops():
    """mission_configs/c172p_team.yaml, 60 s: JSBSim's c172p behind the project's inner-loop
    system; no crash, the formation closes from 300 m to under 30 m of θ spread, and the
    airspeed commands stay inside the c172p's 33-58 m/s."""
    from cpf_guidance.mission import load_mission
    from cpf_guidance.session.inprocess import run_inprocess
    import numpy as np
    m = load_mission("mission_configs/c172p_team.yaml", ["session.duration_s=60"])
    s, log = run_inprocess(m, plots=False)
    assert s["outcome"] == "completed", s["reason"]
    assert s["formation"]["theta_spread_m"] < 30.0
    for aid in (1, 2, 3):
        cmd = log.column(aid, "airspeed_cmd_mps")
        assert np.nanmin(cmd) >= 33.0 - 1e-9 and np.nanmax(cmd) <= 58.0 + 1e-9
        assert abs(log.column(aid, "cross_track_m")[-1]) < 5.0
