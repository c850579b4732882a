#!/usr/bin/env python3
"""The robustness table (docs/ROBUSTNESS.md), flown over the SITL (``cpf sitl``, lockstep,
MAVLink/UDP).

The default mission (three cpfuav on JSBSim, star topology 1–2, 1–3), shortened to
``--duration`` seconds, with T_max (``coordination.refresh_s``) and a silence timeout set:

- coordination loss 0 / 10 / 30 / 50 % × one-way delay 0 / 100 / 500 ms (``network``);
- one companion killed at mid-mission (aircraft 3, a leaf: 1 and 2 must keep formation);
- an autopilot link cut for 5 s at mid-mission (aircraft 2);
- the session under ``tools/fuzz_session.py``.

Per run, the aircraft's own figures first (the summary's, from truth): converged or not,
the final spread of every aircraft of the team along their paths (nearest path point minus
s_i, killed ones included) and its 95th percentile after settling, along-track and
cross-track RMS after settling per aircraft; then the largest spread over the second half of
the aircraft still commanded, the final θ spread (of the aircraft still coordinating: the
virtual targets' states) and the largest θ spread over the second half (where the
mid-mission faults are), events and coordination messages sent per aircraft, messages
rejected, neighbours dropped, outcome. Prints a Markdown table and
writes it, with every run folder, under ``--out``.

Usage::

    python tools/robustness_table.py --out runs/robustness            # the whole table
    python tools/robustness_table.py --out /tmp/rt --quick            # 2 × 2 grid, 60 s
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from cpf_guidance.mission import default_mission_path, load_mission  # noqa: E402
from cpf_guidance.session.runfolder import read_timeseries  # noqa: E402
from cpf_guidance.session.sitl import SessionOptions, run_session  # noqa: E402

LOSSES = (0.0, 0.1, 0.3, 0.5)
DELAYS = (0.0, 0.1, 0.5)


def base_sets(duration_s: float, refresh_s: float, silence_s: float) -> list[str]:
    return [f"session.duration_s={duration_s}", f"coordination.refresh_s={refresh_s}",
            f"coordination.silence_timeout_s={silence_s}"]


def runs(args) -> list[tuple[str, dict, list[str]]]:
    """(name, row labels, overrides) of every run of the table."""
    mid = args.duration / 2
    out = []
    losses = (0.0, 0.3) if args.quick else LOSSES
    delays = (0.0, 0.5) if args.quick else DELAYS
    for loss in losses:
        for delay in delays:
            out.append((f"loss{int(loss * 100)}_delay{int(delay * 1000)}",
                        {"run": "network", "loss": loss, "delay_s": delay},
                        [f"network={{loss: {loss}, delay_s: {delay}}}"]))
    out.append(("kill3", {"run": f"companion 3 killed at {mid:g} s", "loss": 0.0,
                          "delay_s": 0.0},
                [f"faults=[{{t_s: {mid}, kind: kill_companion, aircraft: 3}}]"]))
    out.append(("cut2", {"run": f"aircraft 2 autopilot link cut {mid:g}-{mid + 5:g} s",
                         "loss": 0.0, "delay_s": 0.0},
                [f"faults=[{{t_s: {mid}, kind: autopilot_link_cut, aircraft: 2, "
                 f"duration_s: 5}}]"]))
    out.append(("fuzzed", {"run": "under tools/fuzz_session.py", "loss": 0.0, "delay_s": 0.0,
                           "fuzz": True}, []))
    return out


def max_spread_second_half(run: Path) -> float:
    """The largest θ spread (aircraft still coordinating) over the second half of the run,
    where the mid-mission faults happen: how well the formation holds."""
    ts = read_timeseries(run)
    ids = sorted(ts)
    n = min(len(ts[i]["t_s"]) for i in ids)
    th = np.array([ts[i]["theta_m"][n // 2:n] for i in ids])
    with np.errstate(invalid="ignore"):
        sp = np.nanmax(th, axis=0) - np.nanmin(th, axis=0)
    return float(np.nanmax(sp)) if np.isfinite(sp).any() else math.nan


def max_along_spread_second_half(run: Path, mission) -> float:
    """The aircraft themselves: the largest spread over the second half of the run of
    (nearest point of each aircraft's own path to where it is, minus its along offset s_i),
    among the aircraft still commanded (a killed or lost companion's aircraft loiters)."""
    from cpf_guidance.mission import aircraft_path

    ts = read_timeseries(run)
    ids = sorted(ts)
    n = min(len(ts[i]["t_s"]) for i in ids)
    rows = []
    for i in ids:
        path = aircraft_path(mission, i)
        s_i = mission.aircraft_by_id(i).along_m
        d = ts[i]
        g = [path.nearest(d["north_m"][k], d["east_m"][k], d["gamma_m"][k]
                          if math.isfinite(d["gamma_m"][k]) else 0.0, 500.0) - s_i
             if math.isfinite(d["gamma_m"][k]) else math.nan for k in range(n // 2, n)]
        rows.append(g)
    a = np.array(rows)
    with np.errstate(invalid="ignore"):
        sp = np.nanmax(a, axis=0) - np.nanmin(a, axis=0)
    return float(np.nanmax(sp)) if np.isfinite(sp).any() else math.nan


def fly(name: str, sets: list[str], out: Path, fuzz: bool, seed: int) -> tuple[dict, dict | None]:
    mission = load_mission(default_mission_path(), sets)
    folder = out / name
    if not fuzz:
        return run_session(SessionOptions(mission, folder, plots=False)), None
    argv = [sys.executable, "-m", "cpf_guidance", "sitl", str(default_mission_path()),
            "--out", str(folder), "--no-plots", "--quiet",
            *[x for kv in sets for x in ("--set", kv)]]
    sitl = subprocess.Popen(argv, cwd=ROOT)
    try:
        subprocess.run([sys.executable, str(ROOT / "tools" / "fuzz_session.py"), str(folder),
                        "--seed", str(seed)], check=True, timeout=600)
        sitl.wait(600)
    finally:
        if sitl.poll() is None:
            sitl.kill()
    return (json.loads((folder / "summary.json").read_text()),
            json.loads((folder / "fuzz.json").read_text()))


def row(name: str, labels: dict, s: dict, folder: Path, fz: dict | None) -> dict:
    ac = s["aircraft"]
    return {
        "name": name, **labels,
        "outcome": s["outcome"],
        "converged": s["converged"],
        "aircraft_spread_m": s["formation"]["aircraft_spread_m"],
        "aircraft_spread_p95_m": s["formation"]["aircraft_spread_p95_m"],
        "aircraft_settle_time_s": s["formation"]["aircraft_settle_time_s"],
        "along_track_rms_m": [a["along_track_rms_m"] for a in ac],
        "cross_track_rms_m": [a["cross_track_rms_m"] for a in ac],
        "max_along_spread_second_half_m": max_along_spread_second_half(
            folder, load_mission(folder / "mission.yaml")),
        "theta_spread_m": s["formation"]["theta_spread_m"],
        "max_spread_second_half_m": max_spread_second_half(folder),
        "theta_settle_time_s": s["formation"]["theta_settle_time_s"],
        "events": [a["events"] for a in ac],
        "messages_sent": [a["messages_sent"] for a in ac],
        "messages_received": [a["messages_received"] for a in ac],
        "messages_rejected": s["totals"]["messages_rejected"],
        "rejected_by_reason": s["totals"]["rejected_by_reason"],
        "dropped": {a["id"]: [(d["neighbour"], d["why"], d["t_s"]) for d in a["dropped"]]
                    for a in ac if a["dropped"]},
        "network": s.get("network"),
        "kernel_drops": s["session"]["kernel_drops"],
        "wall_s": s["wall_s"],
        "fuzz": fz,
    }


def _f(x, spec=".2f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def markdown(rows: list[dict], args) -> str:
    lines = [f"Default mission (3 cpfuav, JSBSim), {args.duration:g} s over the SITL "
             f"(lockstep, signed coordination), "
             f"T_max = {args.refresh:g} s, silence timeout {args.silence:g} s, seed "
             f"{args.seed}.", "",
             "| run | loss | delay (ms) | converged | aircraft spread (m) "
             "| aircraft spread p95 (m) | along-track RMS (m) | cross-track RMS (m) "
             "| max spread of the commanded aircraft, 2nd half (m) | final θ spread (m) "
             "| max θ spread, 2nd half (m) | events | messages sent | rejected | dropped "
             "| outcome |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        drops = sum(1 for v in r["dropped"].values() for d in v if d[1] != "readmitted")
        lines.append(
            f"| {r['run']} | {r['loss']:.0%} | {r['delay_s'] * 1000:.0f} | "
            f"{'yes' if r['converged'] else 'NO'} | {_f(r['aircraft_spread_m'], '.3f')} | "
            f"{_f(r['aircraft_spread_p95_m'], '.3f')} | "
            f"{' / '.join(_f(x) for x in r['along_track_rms_m'])} | "
            f"{' / '.join(_f(x) for x in r['cross_track_rms_m'])} | "
            f"{_f(r['max_along_spread_second_half_m'], '.2f')} | "
            f"{_f(r['theta_spread_m'], '.3f')} | {_f(r['max_spread_second_half_m'], '.3f')} | "
            f"{' / '.join(str(x) for x in r['events'])} | "
            f"{' / '.join(str(x) for x in r['messages_sent'])} | {r['messages_rejected']} | "
            f"{drops} | {r['outcome']} |")
    fz = next((r for r in rows if r.get("fuzz")), None)
    if fz is not None:
        lines += ["", f"Fuzzer: {fz['fuzz']['sent']} datagrams "
                  f"({', '.join(f'{k} {n}' for k, n in fz['fuzz']['by_kind'].items())}); "
                  f"rejected {fz['messages_rejected']}: "
                  + ", ".join(f"{k} {n}" for k, n in fz["rejected_by_reason"].items())
                  + f"; kernel drops {fz['kernel_drops']}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="folder for the run folders and the table")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--refresh", type=float, default=2.0, help="T_max, s")
    ap.add_argument("--silence", type=float, default=10.0, help="silence timeout, s")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="2 × 2 grid")
    ap.add_argument("--only", action="append", help="run only these (by name)")
    args = ap.parse_args(argv)
    if args.quick and args.duration == 120.0:
        args.duration = 60.0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, labels, sets in runs(args):
        if args.only and name not in args.only:
            continue
        t0 = time.perf_counter()
        full = base_sets(args.duration, args.refresh, args.silence) + [f"seed={args.seed}"] + sets
        s, fz = fly(name, full, out, labels.pop("fuzz", False), args.seed)
        rows.append(row(name, labels, s, out / name, fz))
        print(f"{name}: {s['outcome']}, {'converged' if s['converged'] else 'NOT converged'}, "
              f"aircraft spread {_f(s['formation']['aircraft_spread_m'], '.3f')} m, "
              f"θ spread {_f(s['formation']['theta_spread_m'], '.3f')} m "
              f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    (out / "table.json").write_text(json.dumps(rows, indent=1))
    text = markdown(rows, args)
    (out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
