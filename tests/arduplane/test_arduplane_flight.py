"""``cpf sitl --autopilot arduplane --physics builtin``: the unchanged companions flying real
ArduPlane SITL processes (ArduPlane's own plane model, real time). Skipped unless
CPF_ARDUPLANE names the binary (see arduplane_helpers). Each test states its tolerances;
the figures they bound were measured with the same command (docs/ARDUPLANE.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arduplane_helpers import (
    mission_file, needs_arduplane, read_rows, read_summary, run_cpf_sitl, wait_no_processes,
)
from sitl_helpers import read_tlog

pytestmark = needs_arduplane
BUILTIN = ("--physics", "builtin")


def _after(rows, t_s: float, name: str) -> np.ndarray:
    return np.array([r[name] for r in rows if r["t_s"] >= t_s])


def _common_checks(res, out) -> dict:
    assert res.returncode == 0, res.stderr[-2000:]
    s = read_summary(out)
    assert s["outcome"] == "completed", s["reason"]
    assert s["session"]["missing"] == {}
    assert wait_no_processes(str(out), timeout_s=10.0) == []  # every process stopped
    for aid, c in s["session"]["companions"].items():
        assert all(k.endswith(":0") for k in c["companion"]["acks"]), (aid, c["companion"])
    return s


def test_one_aircraft_engages_and_converges(tmp_path):
    out = tmp_path / "run"
    res = run_cpf_sitl(mission_file(tmp_path, aircraft=1, duration_s=30.0), out, *BUILTIN)
    s = _common_checks(res, out)
    rows = read_rows(out, 1)
    assert rows[-1]["t_s"] == pytest.approx(30.0, abs=0.1)
    # the companion commands from the start (GUIDED) to the end
    assert all(math.isfinite(r["gamma_m"]) for r in rows if r["t_s"] >= 1.0)
    xt = _after(rows, 20.0, "cross_track_m")
    assert np.max(np.abs(xt)) < 1.0  # measured 0.1 m from 20 s
    alt = _after(rows, 20.0, "alt_m")
    assert np.max(np.abs(alt - 100.0)) < 5.0  # ArduPlane holds the commanded altitude
    assert s["totals"]["messages_rejected"] == 0


def test_three_hold_the_formation(tmp_path):
    out = tmp_path / "run"
    res = run_cpf_sitl(mission_file(tmp_path, aircraft=3, duration_s=90.0), out, *BUILTIN)
    s = _common_checks(res, out)
    rows = {aid: read_rows(out, aid) for aid in (1, 2, 3)}
    # along-track positions of the aircraft (north: the lines head North, s_i = 0)
    t = _after(rows[1], 60.0, "t_s")
    north = np.array([_after(rows[aid], 60.0, "north_m") for aid in (1, 2, 3)])
    spread = north.max(axis=0) - north.min(axis=0)
    assert len(t) > 100 and np.max(spread) < 2.0
    for aid in (1, 2, 3):
        xt = _after(rows[aid], 60.0, "cross_track_m")
        assert np.sqrt(np.mean(xt ** 2)) < 1.0
    theta = np.array([_after(rows[aid], 60.0, "theta_m") for aid in (1, 2, 3)])
    assert np.max(theta.max(axis=0) - theta.min(axis=0)) < 1.0
    assert all(a["events"] > 0 for a in s["aircraft"])  # coordination flowed
    assert s["totals"]["messages_rejected"] == 0


def test_mode_change_away_from_guided_and_back(tmp_path):
    leave_s, back_s, end_s = 10.0, 15.0, 60.0
    out = tmp_path / "run"
    m = mission_file(tmp_path, aircraft=1, duration_s=end_s, faults=[
        {"t_s": leave_s, "kind": "leave_guided", "aircraft": 1, "duration_s": back_s - leave_s,
         "mode": "LOITER"}])
    s = _common_checks(run_cpf_sitl(m, out, *BUILTIN), out)
    acks = s["session"]["pilot"]["1"]["acks"]
    assert acks.get("176:0", 0) >= 4  # TAKEOFF, GUIDED, LOITER, GUIDED: all accepted
    rows = read_rows(out, 1)
    # the companion's view: engaged before, not while in LOITER (a heartbeat's delay of
    # ArduPlane's 1 Hz HEARTBEAT allowed on each side), engaged again after
    def engaged(a, b):
        return [math.isfinite(r["gamma_m"]) for r in rows if a <= r["t_s"] < b]
    assert all(engaged(1.0, leave_s))
    assert not any(engaged(leave_s + 2.5, back_s))
    assert all(engaged(back_s + 2.5, end_s))
    # what went to the autopilot: no roll command while in LOITER
    off = s["session"]["unix_offsets_us"]["1"] - s["session"]["t0_unix_us"]
    sent = [(stamp + off) / 1e6 for stamp, msg in read_tlog(
        out / "tlogs" / "companion_autopilot_1.tlog") if msg.get_type() == "SET_ATTITUDE_TARGET"]
    assert not [t for t in sent if leave_s + 2.5 <= t < back_s]
    assert [t for t in sent if t >= back_s + 2.5]
    # back on the line after the loiter (it left the line by tens of metres)
    assert np.max(np.abs(_after(rows, back_s, "cross_track_m"))) > 20.0
    assert np.max(np.abs(_after(rows, end_s - 5.0, "cross_track_m"))) < 3.0
