#!/usr/bin/env python3
"""Real-time factor of the lockstep SITL against the in-process autopilot road, side by side.

For each team size N (default 3 and 10), the same mission is flown twice:

- ``cpf sitl`` (lockstep, one ``cpf vehicle`` process + N ``cpf companion`` processes over
  UDP on loopback): ``loop`` is the vehicle's frame loop (from the first frame to the last),
  ``total`` the whole session (process start-up, imports, JSBSim trim and the run folder
  included);
- ``run_inprocess(road="autopilot")`` (what ``cpf simulate`` runs for JSBSim: the same
  stand-ins and companion cores without sockets): ``loop`` is the run minus a two-frame run
  of the same mission (vehicle creation and imports cancel out), ``total`` the whole call.

Columns are real-time factors (simulated s per wall s) and the cost ratio SITL / in-process
(loop against loop). The N-aircraft mission is the base mission with aircraft added on
parallel offsets (ids 1..N, a ring topology beyond 3). Default base: the shipped default
mission (JSBSim), else ``mission_configs/paper_fig3.yaml`` at 20 Hz with unicycles::

    python tools/bench_sitl.py [--mission M.yaml] [--model unicycle|jsbsim] [--sizes 3 10]
                               [--duration 60] [--repeat 3] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cpf_guidance.mission import (
    apply_overrides,
    default_mission_path,
    parse_mission,
    read_mission_data,
)
from cpf_guidance.simulate import run_inprocess
from cpf_guidance.sitl.session import SessionOptions, run_session


def team_of(data: dict, n: int) -> dict:
    """The mission data with ``n`` aircraft: the first ones as they are, more added on the
    next parallel offsets (same spacing, along the same start line)."""
    d = copy.deepcopy(data)
    base = d["aircraft"]
    if n <= len(base):
        d["aircraft"] = base[:n]
    else:
        a0, a1 = base[0], base[min(1, len(base) - 1)]
        step = (a1.get("lateral_m", 0.0) - a0.get("lateral_m", 0.0)) or 20.0
        last = base[-1]
        for k in range(len(base), n):
            a = copy.deepcopy(last)
            a["id"] = max(x["id"] for x in d["aircraft"]) + 1
            a["lateral_m"] = last.get("lateral_m", 0.0) + step * (k - len(base) + 1)
            start = dict(a.get("start", {}))
            if "east_m" in start and "lateral_m" in last:
                start["east_m"] = start["east_m"] + (a["lateral_m"] - last["lateral_m"])
            a["start"] = start
            a.pop("link", None)
            if "gamma0_m" in a and a["gamma0_m"] is not None:
                a["gamma0_m"] = float(2 * k)
            d["aircraft"].append(a)
    topo = d.get("coordination", {}).get("topology")
    if isinstance(topo, dict) or n > 3:
        d.setdefault("coordination", {})["topology"] = "ring" if n > 3 else "complete"
    d["name"] = f"{d.get('name', 'mission')}_n{n}"
    return d


def bench(mission, model: str, repeat: int) -> dict:
    sitl_loop, sitl_total, inp_loop, inp_total, phases = [], [], [], [], []
    two_frames = mission.with_overrides(session={**mission.session.model_dump(),
                                                "duration_s": 2.0 / mission.guidance.rate_hz})
    dur = mission.session.duration_s
    run_inprocess(two_frames, model, None, plots=False, road="autopilot")  # imports, caches
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench_sitl_") as tmp:
            t0 = time.perf_counter()
            s = run_session(SessionOptions(mission, Path(tmp) / "run", model=model,
                                           plots=False))
            sitl_total.append(dur / (time.perf_counter() - t0))
            if s["outcome"] != "completed":
                raise RuntimeError(f"sitl: {s['outcome']}: {s['reason']}")
            sitl_loop.append(s["session"]["loop_real_time_factor"])
            frames = max(s["session"]["frames"], 1)
            phases.append({k: v / frames * 1e6 for k, v in s["session"]["phases_s"].items()})
        t0 = time.perf_counter()
        run_inprocess(two_frames, model, None, plots=False, road="autopilot")
        t1 = time.perf_counter()
        run_inprocess(mission, model, None, plots=False, road="autopilot")
        t2 = time.perf_counter()
        inp_total.append(dur / (t2 - t1))
        inp_loop.append(dur / max((t2 - t1) - (t1 - t0), 1e-9))
    med = statistics.median
    return {"sitl_loop": med(sitl_loop), "sitl_total": med(sitl_total),
            "inproc_loop": med(inp_loop), "inproc_total": med(inp_total),
            "phases_us": {k: med(p[k] for p in phases) for k in phases[0]}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", help="base mission (default: the shipped default, else "
                    "paper_fig3 at 20 Hz)")
    ap.add_argument("--model", choices=["unicycle", "jsbsim"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 10])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    sets = list(args.set)
    if args.mission:
        path = Path(args.mission)
    elif default_mission_path().exists():
        path = default_mission_path()
    else:
        path = ROOT / "mission_configs" / "paper_fig3.yaml"
        sets = ["guidance.rate_hz=20", "coordination.mu_m=0.01", *sets]
    data = apply_overrides(read_mission_data(path), [*sets,
                                                     f"session.duration_s={args.duration}"])
    rows = []
    for n in args.sizes:
        m = parse_mission(team_of(data, n), f"{path.name} with {n} aircraft")
        model = args.model or m.model.default
        r = bench(m, model, args.repeat)
        rows.append((n, model, m.guidance.rate_hz, r))
        print(f"  N={n} done", file=sys.stderr)
    print(f"base mission {path.name}, {args.duration:g} s simulated, median of {args.repeat}; "
          f"real-time factors (higher is faster)")
    print(f"{'N':>3} {'model':>8} {'rate':>5} | {'sitl loop':>9} {'sitl total':>10} | "
          f"{'inproc loop':>11} {'inproc total':>12} | {'cost sitl/inproc':>16}")
    for n, model, rate, r in rows:
        print(f"{n:>3} {model:>8} {rate:>5g} | {r['sitl_loop']:>9.1f} {r['sitl_total']:>10.1f} | "
              f"{r['inproc_loop']:>11.1f} {r['inproc_total']:>12.1f} | "
              f"{r['inproc_loop'] / r['sitl_loop']:>15.2f}×")
    print("\nwhere a lockstep frame of the SITL goes (vehicle process, µs per frame, median):")
    names = list(rows[0][3]["phases_us"])
    print(f"{'N':>3} | " + " ".join(f"{n:>16}" for n in names) + f" | {'frame':>7}")
    for n, _, _, r in rows:
        ph = r["phases_us"]
        print(f"{n:>3} | " + " ".join(f"{ph[k]:>16.0f}" for k in names)
              + f" | {sum(ph.values()):>7.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
