"""Campaigns on a local Dask cluster of two worker processes (one cluster for the module)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cloudpickle
import pandas as pd
import pytest
import yaml

from cpf_guidance.campaign import execute
from cpf_guidance.campaign.execute import RunStatus, execute_run, run_campaign, scan_runs
from cpf_guidance.campaign.expand import plan_campaign
from cpf_guidance.campaign.report import draw_report
from cpf_guidance.campaign.results import build_table, write_table
from cpf_guidance.campaign.spec import load_campaign
from cpf_guidance.cli import main
from cpf_guidance.mission import parse_mission
from cpf_guidance.session.inprocess import run_inprocess

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "mission_configs" / "paper_fig3.yaml"
VOLATILE = ("wall_s", "real_time_factor", "loop_wall_s")

# the module's tests share one cluster (a module-scoped fixture): under pytest-xdist
# (--dist loadgroup) one worker runs them all
pytestmark = [pytest.mark.timeout(120), pytest.mark.slow,
              pytest.mark.xdist_group("test_campaign_run")]
# the workers unpickle this module's task functions by value, wherever they run
cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(processes=True, n_workers=2, threads_per_worker=1,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


def campaign(tmp_path: Path, grid: dict, name: str = "c.yaml", **extra) -> Path:
    doc = {"name": "small", "mission": str(PAPER), "duration_s": 3.0, "grid": grid, **extra}
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def plan_of(path: Path):
    return plan_campaign(load_campaign(path))


def stable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in VOLATILE}


def test_two_workers_give_the_summaries_of_runs_one_by_one(tmp_path, client):
    plan = plan_of(campaign(tmp_path, {"coordination.mode": ["periodic", "event", "self"],
                                       "coordination.mu_m": [0.0, 0.01]},
                            set={"network.loss": 0.2}, repetitions=2))
    out = tmp_path / "out"
    res = run_campaign(plan, out, client, progress=False)
    assert (res.submitted, res.completed, res.failed, res.errors) == (12, 12, 0, 0)
    pids = set()
    for run in plan.runs:
        folder = out / "runs" / run.key
        got = json.loads((folder / "summary.json").read_text())
        pids.add(json.loads((folder / "run.json").read_text())["pid"])
        want, _ = run_inprocess(parse_mission(run.mission), run.model, plots=False)
        assert stable(got) == stable(json.loads(json.dumps(want))), run.params
    assert len(pids) == 2  # both workers flew runs
    seeds = {json.loads((out / "runs" / r.key / "summary.json").read_text())["seed"]
             for r in plan.runs}
    assert len(seeds) == 2  # repetitions changed the seed (and, with loss, the events)


def test_resume_skips_completed_runs(tmp_path, client):
    path = campaign(tmp_path, {"coordination.mu_m": [0.0, 0.001, 0.01]})
    out = tmp_path / "out"
    first = run_campaign(plan_of(path), out, client, progress=False)
    assert first.completed == 3
    plan = plan_of(path)
    mtimes = {r.key: (out / "runs" / r.key / "summary.json").stat().st_mtime_ns
              for r in plan.runs}
    again = run_campaign(plan, out, client, progress=False)
    assert (again.skipped, again.submitted) == (3, 0)
    assert {k: (out / "runs" / k / "summary.json").stat().st_mtime_ns for k in mtimes} == mtimes
    # one more grid value: only the new run is flown
    bigger = plan_of(campaign(tmp_path, {"coordination.mu_m": [0.0, 0.001, 0.01, 0.05]}))
    third = run_campaign(bigger, out, client, progress=False)
    assert (third.skipped, third.submitted, third.completed) == (3, 1, 1)
    assert {k: (out / "runs" / k / "summary.json").stat().st_mtime_ns for k in mtimes} == mtimes


def broken_task(task: dict) -> dict:
    """The real task, except for the run with μ = 0.001, which raises."""
    if task["mission"]["coordination"]["mu_m"] == 0.001:
        raise RuntimeError("deliberately broken run")
    return execute_run(task)


def test_failed_runs_are_recorded_and_the_rest_complete(tmp_path, client):
    # λ_v = 1000 makes the RK4 step unstable: the simulation ends with a numerical failure
    plan = plan_of(campaign(tmp_path, {"coordination.mu_m": [0.0, 0.001, 0.01],
                                       "model.unicycle.lambda_v": [15.0, 1000.0]}))
    out = tmp_path / "out"
    res = run_campaign(plan, out, client, progress=False, task=broken_task)
    assert (res.completed, res.failed, res.errors) == (2, 2, 2)
    states = scan_runs(out, plan)
    for run in plan.runs:
        st = states[run.key]
        folder = out / "runs" / run.key
        if run.params["coordination.mu_m"] == 0.001:
            assert st.status is RunStatus.ERROR
            assert "deliberately broken run" in st.reason
            assert not (folder / "summary.json").exists()
            assert "RuntimeError" in json.loads((folder / "failed.json").read_text())["traceback"]
        elif run.params["model.unicycle.lambda_v"] == 1000.0:
            assert st.status is RunStatus.FAILED
            assert st.reason.startswith("numerical_failure")
            assert (folder / "failed.json").exists() and (folder / "summary.json").exists()
        else:
            assert st.status is RunStatus.COMPLETED
    df = build_table(plan, out, states)
    assert sorted(df["status"]) == ["completed"] * 2 + ["error"] * 2 + ["failed"] * 2
    assert df.loc[df["status"] == "error", "events_total"].isna().all()
    # a resume runs again only the runs that raised; the simulation failures stand
    again = run_campaign(plan, out, client, progress=False)
    assert (again.skipped, again.submitted, again.completed, again.failed) == (4, 2, 1, 1)


def test_interrupt_leaves_complete_folders_and_resumes(tmp_path, client, monkeypatch):
    path = campaign(tmp_path, {"coordination.mu_m": [0.0, 0.001, 0.01, 0.02, 0.05, 0.1]})
    out = tmp_path / "out"
    real = execute.Progress.update
    calls = {"n": 0}

    def ctrl_c_after_two(self, ok):
        real(self, ok)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(execute.Progress, "update", ctrl_c_after_two)
    plan = plan_of(path)
    res = run_campaign(plan, out, client, progress=False)
    monkeypatch.undo()
    assert res.interrupted and res.completed == 2
    folders = [p for p in (out / "runs").iterdir()]
    assert len(folders) == 2 and all((p / "summary.json").is_file() for p in folders)
    df = build_table(plan, out)
    assert (df["status"] == "pending").sum() == 4
    rest = run_campaign(plan, out, client, progress=False)
    assert (rest.skipped, rest.submitted, rest.completed) == (2, 4, 4)


def test_table_and_report(tmp_path, client):
    path = campaign(tmp_path, {"coordination.mode": ["event", "self"],
                               "coordination.mu_m": [0.0, 0.01],
                               "network.loss": [0.0, 0.3]}, repetitions=2)
    plan = plan_of(path)
    out = tmp_path / "out"
    run_campaign(plan, out, client, progress=False)
    df = build_table(plan, out)
    pq, csv = write_table(df, out)
    back = pd.read_parquet(pq)
    assert len(back) == 16 and (back["status"] == "completed").all()
    for col in ("coordination.mode", "coordination.mu_m", "network.loss", "rep",
                "aircraft_spread_m", "converged", "theta_spread_m", "events_total",
                "cross_track_rms_max_m", "wall_s"):
        assert col in back.columns
    assert back["network_lost"].gt(0).any()
    assert len(pd.read_csv(csv)) == 16
    files = {p.name for p in draw_report(plan, out, df)}
    assert {"events_spread_vs_mu.png", "spread_crosstrack_vs_loss.png", "distributions.png",
            "bands_over_time.png", "README.md"} <= files
    assert "events_spread_vs_beta.png" not in files  # β was not varied
    readme = (out / "report" / "README.md").read_text()
    assert "## Medians per group" in readme and "| event | 0 | 0 |" in readme


def test_cli_against_a_running_scheduler(tmp_path, client, capsys):
    path = campaign(tmp_path, {"coordination.beta": [0.2, 0.5]})
    out = tmp_path / "out"
    argv = ["campaign", str(path), "--out", str(out), "--scheduler",
            client.scheduler.address, "--quiet"]
    assert main(argv) == 0
    assert len(pd.read_parquet(out / "results.parquet")) == 2
    assert (out / "report" / "events_spread_vs_beta.png").is_file()
    assert json.loads((out / "campaign.json").read_text())["varied"] == ["coordination.beta"]
    assert main(argv) == 0
    assert "2 skipped" in capsys.readouterr().err
