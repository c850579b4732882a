#!/usr/bin/env python3
"""Run folders of the same mission side by side: how repeatable a session is (real-time
ArduPlane sessions are not bit for bit).

For each folder: the summary's outcome, wall time, aircraft spread (final, p95 after
settling, settle time), θ spread, per aircraft cross-track and along-track RMS, events,
exchanges, coordination messages received, speed commands sent and refused, rejects by
reason; from the time series, the aircraft spread at t = 0 and from ``--from`` seconds on
(max, mean; :func:`~cpf_guidance.session.runfolder.aircraft_formation`) and the cross-track
RMS from then. For two folders, also the per-frame differences: aircraft positions and cross-track
errors of run 1 minus run 2 at the same session time, and whether the event times agree.

Usage::

    python tools/compare_runs.py runs/a runs/b [--from 60]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cpf_guidance.mission import load_mission  # noqa: E402
from cpf_guidance.session.runfolder import (  # noqa: E402
    aircraft_formation, read_events, read_timeseries,
)

PER_AIRCRAFT = ("cross_track_rms_m", "along_track_rms_m", "events", "exchanges",
                "messages_received", "speed_commands", "speed_refused")


def _fmt(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders of the same mission")
    ap.add_argument("--from", dest="from_s", type=float, default=60.0,
                    help="session time (s) the steady-state figures start at")
    a = ap.parse_args(argv)
    mission = load_mission(a.runs[0] / "mission.yaml")
    ids = mission.ids
    summaries = [json.loads((r / "summary.json").read_text()) for r in a.runs]
    series = [read_timeseries(r) for r in a.runs]

    def row(name: str, values) -> None:
        print(f"| {name} | " + " | ".join(values) + " |")
    print("| figure | " + " | ".join(str(r) for r in a.runs) + " |")
    print("|---|" + "---|" * len(a.runs))
    row("outcome", [s["outcome"] for s in summaries])
    row("flight / wall time", [f"{s['duration_s']:.1f} s / {s['wall_s']:.1f} s"
                               for s in summaries])
    f = [s["formation"] for s in summaries]
    row("aircraft spread final / p95 / settle", [
        f"{_fmt(x['aircraft_spread_m'])} m / {_fmt(x['aircraft_spread_p95_m'])} m / "
        f"{_fmt(x['aircraft_settle_time_s'])} s" for x in f])
    row("θ spread final", [f"{_fmt(x['theta_spread_m'])} m" for x in f])
    for k in PER_AIRCRAFT:
        row(f"{k} {'/'.join(map(str, ids))}",
            ["/".join(_fmt(e.get(k)) for e in s["aircraft"]) for s in summaries])
    row("rejects", [json.dumps(s["totals"]["rejected_by_reason"]) for s in summaries])
    steady = []
    for t in series:
        form = aircraft_formation(mission, t)
        late = form.t_s >= a.from_s
        xt = [float(np.sqrt(np.mean(t[i]["cross_track_m"][t[i]["t_s"] >= a.from_s] ** 2)))
              for i in ids]
        steady.append((form, late, xt))
    row("aircraft spread at t = 0", [f"{_fmt(float(fm.spread_m[0]))} m" for fm, _, _ in steady])
    row(f"aircraft spread from {a.from_s:g} s max / mean", [
        f"{_fmt(float(np.nanmax(fm.spread_m[late])))} / "
        f"{_fmt(float(np.nanmean(fm.spread_m[late])))} m" for fm, late, _ in steady])
    row(f"cross-track RMS from {a.from_s:g} s", ["/".join(_fmt(x) for x in xt) + " m"
                                                 for _, _, xt in steady])
    if len(a.runs) == 2:
        events = [read_events(r) for r in a.runs]
        t1, t2 = series
        for i in ids:
            n = min(len(t1[i]["t_s"]), len(t2[i]["t_s"]))
            d = np.hypot(t1[i]["north_m"][:n] - t2[i]["north_m"][:n],
                         t1[i]["east_m"][:n] - t2[i]["east_m"][:n])
            late = t1[i]["t_s"][:n] >= a.from_s
            dx = t1[i]["cross_track_m"][:n] - t2[i]["cross_track_m"][:n]
            same = [t for t, _ in events[0].get(i, [])] == [t for t, _ in events[1].get(i, [])]
            print(f"aircraft {i}: run 1 − run 2 position {d[0]:.1f} m at t = 0, max "
                  f"{np.nanmax(d):.1f} m, from {a.from_s:g} s max {np.nanmax(d[late]):.1f} m; "
                  f"cross-track difference from {a.from_s:g} s RMS "
                  f"{np.sqrt(np.nanmean(dx[late] ** 2)):.3f} m; event times identical: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
