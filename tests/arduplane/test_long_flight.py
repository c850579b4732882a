"""A 15-minute drop-in flight on real ArduPlane SITL (``--physics builtin``, real time): three
aircraft, the default mission's geometry, 900 s of flight after engagement, coordination still
flowing at the end. Skipped unless CPF_ARDUPLANE names the binary (see arduplane_helpers).

What it guards: a neighbour-message guard that bounds θ by the planned session (two spreads
plus v·duration) refuses every message once θ passes that bound (11.4 km for the default
mission, about 9 minutes of flight); the drop-in companion otherwise ignores ``duration_s``,
so nothing but a long real flight shows it. Figures: docs/ARDUPLANE.md."""

from __future__ import annotations

import numpy as np
import pytest
from arduplane_helpers import mission_file, needs_arduplane, read_summary, run_cpf_sitl
from sitl_helpers import read_tlog

from cpf_guidance.companion.clock import TEAM_EPOCH_UNIX_US
from cpf_guidance.mission import load_mission
from cpf_guidance.session.runfolder import read_events, read_timeseries

pytestmark = [*needs_arduplane, pytest.mark.timeout(2400)]

FLIGHT_S = 900.0  # of flight after engagement (the session's duration)
LAST_S = 60.0  # "still flowing": within the last minute
#: the old guard's θ bound for default.yaml: 2·(start spread 150 m + 28 m/s (the largest
#: airspeed) · 180 s) + 1000 m
OLD_CAP_M = 2 * (150.0 + 28.0 * 180.0) + 1000.0


def _received(out, aid: int, t0_unix_us: int) -> dict[int, np.ndarray]:
    """Session times (s) of the neighbours' CPF_EVENT messages aircraft ``aid``'s companion
    accepted (its coordination tlog logs each accepted message once), by sender; a message's
    own stamp is its sender's guidance time (``--clock unix``: UNIX time − TEAM_EPOCH_UNIX_US)."""
    shift_us = TEAM_EPOCH_UNIX_US - t0_unix_us
    out_by: dict[int, list[float]] = {}
    for _, m in read_tlog(out / "tlogs" / f"coord_{aid}.tlog"):
        if m.get_type() == "CPF_EVENT" and m.get_srcSystem() != aid:
            out_by.setdefault(m.get_srcSystem(), []).append((m.time_usec + shift_us) / 1e6)
    return {k: np.array(v) for k, v in out_by.items()}


def test_fifteen_minutes_with_coordination_still_flowing(tmp_path):
    out = tmp_path / "run"
    path = mission_file(tmp_path, aircraft=3, duration_s=FLIGHT_S)
    res = run_cpf_sitl(path, out, "--physics", "builtin", timeout_s=2100.0)
    assert res.returncode == 0, res.stderr[-2000:]
    check_long_flight(out, load_mission(path), FLIGHT_S)


def check_long_flight(out, mission, flight_s: float) -> None:
    """The assertions on the run folder ``out`` of a flight of ``mission`` lasting
    ``flight_s``."""
    bands = mission.evaluation
    s = read_summary(out)
    assert s["outcome"] == "completed", s["reason"]
    assert s["session"]["missing"] == {}
    assert s["duration_s"] == pytest.approx(flight_s, abs=0.1)
    t_end = s["duration_s"]

    # no coordination message refused, for any reason (out_of_bounds above all)
    assert s["totals"]["messages_rejected"] == 0, s["totals"]["rejected_by_reason"]
    assert s["totals"]["rejected_by_reason"] == {}
    for a in s["aircraft"]:
        assert a["messages_rejected"] == 0, (a["id"], a["rejected_by_reason"])

    # every aircraft still has events of its own and still hears every neighbour at the end:
    # the self-triggered rule refreshes at least every refresh_s (5 s), so a minute holds
    # about a dozen messages of each neighbour; at least 6 allows for events lost on UDP
    events = read_events(out)
    edges = {e for i, j in mission.coordination.topology.edges for e in ((i, j), (j, i))}
    ids = mission.ids
    for aid in ids:
        late = [t for t, _ in events[aid] if t >= t_end - LAST_S]
        assert len(late) >= 6, (aid, len(late))
        got = _received(out, aid, s["session"]["t0_unix_us"])
        for j in ids:
            if (aid, j) in edges:
                n = int(np.sum(got.get(j, np.zeros(0)) >= t_end - LAST_S))
                assert n >= 6, (aid, j, n)

    # the formation at the end, within the mission's bands (evaluation in default.yaml)
    assert s["formation"]["aircraft_spread_m"] < bands.settle_band_m  # 1 m
    ts = read_timeseries(out, ["t_s", "cross_track_m", "theta_m"])
    for aid in ids:
        last = ts[aid]["t_s"] >= t_end - LAST_S
        xt = ts[aid]["cross_track_m"][last]
        assert len(xt) > 1000 and np.max(np.abs(xt)) < bands.cross_track_band_m  # 5 m
        # θ went well past the old guard's cap, coordinating all the way
        theta = ts[aid]["theta_m"][last]
        assert np.all(np.isfinite(theta)) and theta[-1] > OLD_CAP_M
