"""Campaign throughput on this machine: serial in-process vs Dask with 1 and 2 workers.

    python tools/bench_campaign.py [--runs 40] [--duration 20] [--workers 1,2]

The same runs (the paper's Fig. 3 mission, self-triggered, over a grid of μ and β, the shipped
paper sweep's outputs) are flown
  1. serially in this process through the worker's task function (execute_run) and the
     driver's commit of the run folder — the work of a run without Dask;
  2. through `run_campaign` on a LocalCluster of N single-threaded worker processes, for each N.
Throughput is runs per minute of wall time (the cluster's start-up is timed apart). The
scheduling overhead per run is (Dask with 1 worker − serial) / runs: task submission, the
scheduler, moving the run folder's bytes back to the driver. A no-op task's round trip is
printed too. The load average is printed because other processes share the cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cpf_guidance.campaign.execute import _task_payload, commit_run, execute_run, run_campaign
from cpf_guidance.campaign.expand import plan_campaign
from cpf_guidance.campaign.spec import load_campaign


def task_mean(out: Path) -> float:
    import json
    ts = [json.loads(p.read_text())["task_s"] for p in out.glob("runs/*/run.json")]
    return sum(ts) / len(ts)


def noop(x: int) -> int:
    return x


def make_plan(tmp: Path, runs: int, duration: float):
    mus = [0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1]
    betas = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95]
    n_b = max(1, -(-runs // len(mus)))
    doc = {"name": "bench", "mission": str(ROOT / "mission_configs" / "paper_fig3.yaml"),
           "duration_s": duration, "model": "unicycle",
           "grid": {"coordination.mu_m": mus, "coordination.beta": betas[:n_b]},
           "outputs": {"timeseries": False, "plots": False}}
    p = tmp / "bench.yaml"
    p.write_text(yaml.safe_dump(doc))
    plan = plan_campaign(load_campaign(p))
    if len(plan.runs) < runs:
        raise SystemExit(f"at most {len(plan.runs)} runs in this benchmark")
    from dataclasses import replace
    return replace(plan, runs=plan.runs[:runs])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    args = ap.parse_args()
    from distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory(prefix="cpf-bench-") as tmpdir:
        tmp = Path(tmpdir)
        plan = make_plan(tmp, args.runs, args.duration)
        n = len(plan.runs)
        print(f"{n} runs of the paper mission, {args.duration:g} s simulated each; "
              f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}")
        rows = []
        out = tmp / "serial"
        t0 = time.perf_counter()
        for r in plan.runs:
            commit_run(out, r, execute_run(_task_payload(r, plan)))
        serial = time.perf_counter() - t0
        rows.append(("serial, in-process", "-", serial, None, task_mean(out)))
        for w in [int(x) for x in args.workers.split(",")]:
            t0 = time.perf_counter()
            with LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                start = time.perf_counter() - t0
                client.submit(noop, 0, pure=False).result()  # warm the workers
                res = run_campaign(plan, tmp / f"dask{w}", client, progress=False)
                assert res.completed == n, res
                wall = res.wall_s
                t1 = time.perf_counter()
                k = 200
                for f in [client.submit(noop, i, pure=False) for i in range(k)]:
                    f.result()
                noop_ms = (time.perf_counter() - t1) / k * 1e3
            rows.append((f"Dask LocalCluster, {w} worker{'s' if w > 1 else ''}", f"{start:.1f}",
                         wall, noop_ms, task_mean(tmp / f"dask{w}")))
        print(f"\n{'':30} {'cluster start [s]':>17} {'wall [s]':>8} {'runs/min':>8} "
              f"{'wall/run [s]':>12} {'task [s]':>8} {'no-op task [ms]':>15}")
        for name, start, wall, noop_ms, task in rows:
            nm = f"{noop_ms:.2f}" if noop_ms is not None else "-"
            print(f"{name:30} {start:>17} {wall:8.2f} {n / wall * 60:8.1f} {wall / n:12.3f} "
                  f"{task:8.3f} {nm:>15}")
        d1 = next((r for r in rows if r[0].endswith(" 1 worker")), None)
        if d1 is not None:
            print(f"\nscheduling overhead per run (1 worker − serial): "
                  f"{(d1[2] - serial) / n * 1e3:.0f} ms of {serial / n * 1e3:.0f} ms a run; "
                  f"outside the task (1 worker wall/run − its task time): "
                  f"{(d1[2] / n - d1[4]) * 1e3:.0f} ms")
        print("task: mean time of a run inside execute_run (the simulation and packing its "
              "folder), from run.json")
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
