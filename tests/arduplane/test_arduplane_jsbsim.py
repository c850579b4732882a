"""``cpf sitl --autopilot arduplane --physics jsbsim``: real ArduPlane SITL processes on
ArduPilot's JSON backend, served by the project's JSBSim physics, the unchanged companions in
lockstep with it. Skipped unless CPF_ARDUPLANE names the binary (see arduplane_helpers).
Each test states its tolerances; the figures they bound were measured with the same command
(docs/ARDUPLANE.md). Nothing here depends on the machine's speed: the physics waits for
every ArduPlane and every companion."""

from __future__ import annotations

import math

import numpy as np
from arduplane_helpers import (
    mission_file, needs_arduplane, read_rows, read_summary, run_cpf_sitl, wait_no_processes,
)

pytestmark = needs_arduplane
JSBSIM = ("--physics", "jsbsim")


def _after(rows, t_s: float, name: str) -> np.ndarray:
    return np.array([r[name] for r in rows if r["t_s"] >= t_s])


def _checks(res, out, n: int) -> dict:
    assert res.returncode == 0, res.stderr[-2000:]
    s = read_summary(out)
    assert s["outcome"] == "completed", s["reason"]
    assert s["model"] == "arduplane-jsbsim"
    sess = s["session"]
    assert sess["missing"] == {} and sess["lockstep"] and sess["clock"] == "time_boot"
    assert wait_no_processes(str(out), timeout_s=10.0) == []  # every process stopped
    phys = sess["json_physics"]
    assert len(phys["aircraft"]) == n
    for aid, a in phys["aircraft"].items():
        assert a["released_t_us"] is not None and a["lost"] is None, (aid, a)
        assert a["rejects"] == {}, (aid, a)
        # every GLOBAL_POSITION_INT after the first step was acknowledged: the companion
        # ran in lockstep with the physics (none given up)
        for relay in ("companion_relay", "pilot_relay"):
            assert a[relay]["acks"] > 100 and "ack_timeouts" not in a[relay], (aid, relay, a)
        # ArduPlane's clock is the physics': time_boot − physics time within a frame
        assert abs(a["boot_offset_us"]["median"]) <= 50_000, (aid, a)
    for aid, c in sess["companions"].items():
        assert all(k.endswith(":0") for k in c["companion"]["acks"]), (aid, c["companion"])
    assert s["totals"]["messages_rejected"] == 0
    return s


def test_one_aircraft_engages_and_converges(tmp_path):
    out = tmp_path / "run"
    res = run_cpf_sitl(mission_file(tmp_path, aircraft=1, duration_s=60.0), out, *JSBSIM)
    _checks(res, out, 1)
    rows = read_rows(out, 1)
    assert abs(rows[-1]["t_s"] - 60.0) < 0.1
    # the companion commands from its first frame in GUIDED (within ArduPlane's 1 Hz
    # HEARTBEAT of the pilot seeing GUIDED) to the end
    idle = [r["t_s"] for r in rows if r["t_s"] >= 1.0 and not math.isfinite(r["gamma_m"])]
    assert idle == [], idle[:10]
    xt = _after(rows, 45.0, "cross_track_m")
    assert np.max(np.abs(xt)) < 2.0  # measured 0.2 m from 45 s
    alt = _after(rows, 45.0, "alt_m")
    assert np.max(np.abs(alt - 100.0)) < 5.0  # ArduPlane's TECS holds the commanded altitude


def test_three_hold_the_formation(tmp_path):
    out = tmp_path / "run"
    res = run_cpf_sitl(mission_file(tmp_path, aircraft=3, duration_s=90.0), out, *JSBSIM)
    s = _checks(res, out, 3)
    rows = {aid: read_rows(out, aid) for aid in (1, 2, 3)}
    t = _after(rows[1], 60.0, "t_s")
    north = np.array([_after(rows[aid], 60.0, "north_m") for aid in (1, 2, 3)])
    spread = north.max(axis=0) - north.min(axis=0)
    assert len(t) > 100 and np.max(spread) < 2.0  # measured 0.5 m (p95 over 180 s)
    for aid in (1, 2, 3):
        xt = _after(rows[aid], 60.0, "cross_track_m")
        assert np.sqrt(np.mean(xt ** 2)) < 1.5  # measured 0.2-0.5 m
    theta = np.array([_after(rows[aid], 60.0, "theta_m") for aid in (1, 2, 3)])
    assert np.max(theta.max(axis=0) - theta.min(axis=0)) < 1.0
    assert all(a["events"] > 0 for a in s["aircraft"])  # coordination flowed
