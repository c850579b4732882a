#!/usr/bin/env python3
"""The CPF table on JSBSim: every JSBSim mission in every coordination mode, measured.

Runs each mission of ``--missions`` (default: the six JSBSim missions of mission_configs/)
in each mode of ``--modes`` (periodic, event, self) with ``cpf simulate``'s in-process
runner (model jsbsim, autopilot road, full mission duration unless ``--duration``), and
prints a Markdown table, one row per (mission, mode):

- outcome; events per aircraft and the largest share of the periodic count (one update
  per guidance frame); coordination messages sent (all aircraft);
- the aircraft's final spread (truth: max − min of their along-path positions minus s_i at
  the end), its settle time (spread inside ``evaluation.settle_band_m`` from then on) and
  whether the run converged (the summary's ``converged``); the virtual targets' final θ
  spread beside it;
- cross-track RMS after settling per aircraft (the summary's ``cross_track_rms_m``: from the
  time the aircraft stays within ``evaluation.cross_track_band_m`` = 5 m of its path), and
  the largest |cross-track| over the second half of the run;
- time each aircraft's roll command, airspeed command and coordination correction v_r sat
  at their limits (s).

Then it checks the project's acceptance bounds on the default mission (self-triggered):
calm: aircraft spread < 1 m, cross-track RMS < 2 m, updates ≤ 5 % of periodic; turbulence
(default_turbulence): aircraft spread < 2 m, cross-track RMS < 5 m. Exit 1 if one fails. Usage::

    python tools/jsbsim_table.py [--modes periodic event self] [--missions NAME ...]
                                 [--duration S] [--out table.md]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cpf_guidance.mission import load_mission  # noqa: E402
from cpf_guidance.session.inprocess import run_inprocess  # noqa: E402

MISSIONS = ("default", "default_turbulence", "circle_jsbsim", "circle_jsbsim_turbulence",
            "lawnmower_jsbsim", "lawnmower_jsbsim_turbulence")
MODES = ("periodic", "event", "self")


def _slash(values, fmt: str) -> str:
    return "/".join(format(v, fmt) if v is not None else "–" for v in values)


def measure(name: str, mode: str, duration: float | None) -> dict:
    sets = [f"coordination.mode={mode}"]
    if duration is not None:
        sets.append(f"session.duration_s={duration}")
    m = load_mission(ROOT / "mission_configs" / f"{name}.yaml", sets)
    s, log = run_inprocess(m, "jsbsim", None, plots=False)
    rows = []
    for a in s["aircraft"]:
        t = log.column(a["id"], "t_s")
        xt = log.column(a["id"], "cross_track_m")
        half = t >= t[-1] / 2 if len(t) else np.zeros(0, bool)
        rows.append({**a, "xt_max_2nd_half_m": float(np.max(np.abs(xt[half])))
                     if half.any() else float("nan")})
    return {"mission": name, "mode": mode, "summary": s, "aircraft": rows,
            "duration_s": s["duration_s"]}


def table(results: list[dict]) -> str:
    head = ("| mission | mode | s | outcome | converged | aircraft spread m | "
            "aircraft settle s | xt RMS after settling m | max abs xt 2nd half m | "
            "θ spread m | events per aircraft | max % of periodic | messages | "
            "roll sat s | airspeed sat s | v_r sat s |")
    sep = "|" + "---|" * (head.count("|") - 1)
    lines = [head, sep]
    for r in results:
        s, ac = r["summary"], r["aircraft"]
        periodic = s["periodic_equivalent_updates"] or 1
        f = s["formation"]
        spread, theta = f["aircraft_spread_m"], f["theta_spread_m"]
        settle = f["aircraft_settle_time_s"]
        lines.append(
            f"| {r['mission']} | {r['mode']} | {r['duration_s']:g} | {s['outcome']} | "
            f"{'yes' if s['converged'] else 'NO'} | "
            f"{'–' if spread is None else format(spread, '.3g')} | "
            f"{'–' if settle is None else format(settle, '.1f')} | "
            f"{_slash([a['cross_track_rms_m'] for a in ac], '.2f')} | "
            f"{_slash([a['xt_max_2nd_half_m'] for a in ac], '.2f')} | "
            f"{'–' if theta is None else format(theta, '.3g')} | "
            f"{_slash([a['events'] for a in ac], 'd')} | "
            f"{100 * max(a['events'] for a in ac) / periodic:.1f} | "
            f"{s['totals']['messages_sent']} | "
            f"{_slash([a['roll_saturated_s'] for a in ac], '.1f')} | "
            f"{_slash([a['airspeed_saturated_s'] for a in ac], '.1f')} | "
            f"{_slash([a['vr_saturated_s'] for a in ac], '.1f')} |")
    return "\n".join(lines)


def acceptance(results: list[dict]) -> list[tuple[str, bool]]:
    out = []
    by = {(r["mission"], r["mode"]): r for r in results}
    for name, spread_max, rms_max, share in (("default", 1.0, 2.0, 0.05),
                                             ("default_turbulence", 2.0, 5.0, None)):
        r = by.get((name, "self"))
        if r is None:
            continue
        s = r["summary"]
        spread = s["formation"]["aircraft_spread_m"]
        rms = [a["cross_track_rms_m"] for a in r["aircraft"]]
        out.append((f"{name}/self completed", s["outcome"] == "completed"))
        out.append((f"{name}/self final aircraft spread {_slash([spread], '.3g')} m < "
                    f"{spread_max:g} m",
                    spread is not None and spread < spread_max))
        out.append((f"{name}/self cross-track RMS {_slash(rms, '.2f')} m < {rms_max:g} m",
                    all(x is not None and x < rms_max for x in rms)))
        if share is not None:
            periodic = s["periodic_equivalent_updates"]
            per = by.get((name, "periodic"))
            if per is not None:
                periodic = max(a["events"] for a in per["aircraft"])
            worst = max(a["events"] for a in r["aircraft"])
            out.append((f"{name}/self updates {worst} ≤ {100 * share:g} % of periodic "
                        f"({periodic})", worst <= share * periodic))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--missions", nargs="+", default=list(MISSIONS))
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--duration", type=float, default=None, help="override every duration")
    ap.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = ap.parse_args()
    results = []
    for name in args.missions:
        for mode in args.modes:
            results.append(measure(name, mode, args.duration))
            print(f"  done {name} / {mode}", file=sys.stderr)
    text = table(results)
    checks = acceptance(results)
    text += "\n\n" + "\n".join(f"- {'PASS' if ok else 'FAIL'}: {what}" for what, ok in checks)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
