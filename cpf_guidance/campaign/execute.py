"""Running a campaign on Dask distributed: one task per run, one run folder per task.

The driver (this process) is the only writer of the campaign folder::

    DIR/campaign.json        the plan: every run's index, key and parameters
    DIR/campaign.yaml        a copy of the campaign file
    DIR/runs/<key>/          one run folder per run (summary.json, mission.yaml, events.csv,
                             timeseries.csv, bands.csv, run.json; failed.json if it failed)
    DIR/results.parquet, DIR/results.csv, DIR/report/

A task (:func:`execute_run`) flies one mission in a worker's temporary directory and returns
the folder's files as bytes, so workers need no shared filesystem with the driver. The driver
writes them into ``runs/.tmp-<key>-<pid>/`` and renames that to ``runs/<key>`` — a run folder
is there complete or not at all, whatever interrupts the driver. On start the driver removes
stale ``.tmp-*`` folders, holds ``DIR/.lock`` (one driver per folder), and skips every run
whose folder holds a summary.json (the simulation finished, whatever its outcome; with
``retry_failed`` the non-completed ones run again). A run that raised (no summary.json, only
failed.json) runs again on the next start.

Run states: ``completed`` (outcome completed), ``failed`` (the simulation ended early: crash,
stall, numerical failure; the reason is the summary's), ``error`` (the task raised; the
reason is the exception, the traceback is in failed.json), ``pending`` (not run yet).
"""

from __future__ import annotations

import contextlib
import enum
import fcntl
import json
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cpf_guidance.campaign.expand import RUN_FORMAT, CampaignPlan, RunSpec
from cpf_guidance.records import read_json
from cpf_guidance.results import RunOutcome
from cpf_guidance.mission import parse_mission
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.runfolder import aircraft_formation

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["RunStatus", "RunState", "CampaignResult", "execute_run", "run_campaign",
           "scan_runs", "dask_client", "write_plan", "CampaignLocked"]

RUNS = "runs"
BANDS_POINTS = 400  # rows of bands.csv at most


class RunStatus(enum.Enum):
    COMPLETED = "completed"
    FAILED = "failed"  # the simulation ended early (the summary's outcome)
    ERROR = "error"  # the task raised
    PENDING = "pending"

    @property
    def done(self) -> bool:
        """Skipped on resume (a run that raised is tried again)."""
        return self in (RunStatus.COMPLETED, RunStatus.FAILED)


@dataclass(frozen=True)
class RunState:
    status: RunStatus
    summary: dict[str, Any] | None = None
    failure: dict[str, Any] | None = None
    info: dict[str, Any] | None = None  # run.json

    @property
    def reason(self) -> str:
        if self.failure:
            return str(self.failure.get("reason", ""))
        return ""


@dataclass
class CampaignResult:
    total: int
    skipped: int = 0  # already done before this start
    submitted: int = 0
    completed: int = 0  # this start's runs, by status
    failed: int = 0
    errors: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    keys_run: list[str] = field(default_factory=list)

    @property
    def pending(self) -> int:
        return self.submitted - self.completed - self.failed - self.errors


class CampaignLocked(RuntimeError):
    """Another driver holds the campaign folder."""


# --------------------------------------------------------------------------- the task
def _task_payload(run: RunSpec, plan: CampaignPlan) -> dict[str, Any]:
    out = plan.campaign.spec.outputs
    return {"key": run.key, "index": run.index, "model": run.model, "mission": run.mission,
            "plots": out.plots, "timeseries": out.timeseries}


def _bands_csv(log: Any) -> bytes:
    """The aircraft's spread (truth), the θ spread and the worst |cross-track| against time,
    at most BANDS_POINTS rows."""
    header = "t_s,aircraft_spread_m,theta_spread_m,cross_track_abs_max_m"
    ids = [a.id for a in log.mission.aircraft]
    n = min((log.frames(i) for i in ids), default=0)
    if n == 0:
        return f"{header}\n".encode()
    t = log.column(ids[0], "t_s")[:n]
    theta = np.array([log.column(i, "theta_m")[:n] for i in ids])
    xt = np.array([np.abs(log.column(i, "cross_track_m")[:n]) for i in ids])
    spread = theta.max(axis=0) - theta.min(axis=0)
    aircraft = aircraft_formation(log.mission, log.series()).spread_m
    worst = xt.max(axis=0)
    step = max(1, int(np.ceil(n / BANDS_POINTS)))
    sel = np.r_[np.arange(0, n, step), [n - 1]] if (n - 1) % step else np.arange(0, n, step)
    lines = [header]
    lines += [f"{float(t[k])!r},{float(aircraft[k])!r},{float(spread[k])!r},"
              f"{float(worst[k])!r}" for k in sel]
    return ("\n".join(lines) + "\n").encode()


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Fly one run (in a Dask worker); returns its summary and the run folder's files.

    Never raises for a failure of the run itself: an exception comes back as ``error``
    (type, message, traceback) with whatever the run wrote.
    """
    t0 = time.perf_counter()
    result: dict[str, Any] = {"key": task["key"], "summary": None, "error": None, "files": {},
                              "host": socket.gethostname(), "pid": os.getpid()}
    with tempfile.TemporaryDirectory(prefix=f"cpf-run-{task['key']}-") as tmp:
        folder = Path(tmp) / "run"
        try:
            mission = parse_mission(task["mission"], f"run {task['key']}")
            summary, log = run_inprocess(mission, task["model"], folder, plots=task["plots"])
            result["summary"] = summary
            (folder / "bands.csv").write_bytes(_bands_csv(log))
        except Exception as exc:  # recorded, never raised: the other runs go on
            result["error"] = {"type": type(exc).__name__, "message": str(exc),
                               "traceback": traceback.format_exc()}
        if folder.is_dir():
            for p in sorted(folder.rglob("*")):
                rel = p.relative_to(folder).as_posix()
                if p.is_file() and (task["timeseries"] or rel != "timeseries.csv"):
                    result["files"][rel] = p.read_bytes()
    result["task_s"] = time.perf_counter() - t0
    return result


# --------------------------------------------------------------------------- the folder
def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def _failure_of(result: dict[str, Any]) -> dict[str, Any] | None:
    if result.get("error"):
        e = result["error"]
        return {"status": RunStatus.ERROR.value, "reason": f"{e['type']}: {e['message']}",
                "traceback": e.get("traceback", "")}
    s = result.get("summary") or {}
    if RunOutcome.of(s) is not RunOutcome.COMPLETED:
        why = s.get("outcome", "?")
        return {"status": RunStatus.FAILED.value, "outcome": why,
                "reason": f"{why}: {s.get('reason', '')}".rstrip(": ")}
    return None


def commit_run(out: Path, run: RunSpec, result: dict[str, Any]) -> RunStatus:
    """Write one run's folder atomically (temp folder + rename); returns its status."""
    runs = out / RUNS
    tmp = runs / f".tmp-{run.key}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    files = dict(result.get("files") or {})
    summary_bytes = files.pop("summary.json", None)
    for rel, data in files.items():
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    info = {"key": run.key, "index": run.index, "params": run.params, "model": run.model,
            "run_format": RUN_FORMAT, "host": result.get("host"), "pid": result.get("pid"),
            "task_s": result.get("task_s")}
    (tmp / "run.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    failure = _failure_of(result)
    if failure is not None:
        (tmp / "failed.json").write_text(json.dumps(failure, indent=2) + "\n")
    if summary_bytes is not None and result.get("error") is None:
        (tmp / "summary.json").write_bytes(summary_bytes)
    final = runs / run.key
    if final.exists():
        old = runs / f".old-{run.key}-{os.getpid()}"
        os.rename(final, old)
        os.rename(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, final)
    return RunStatus(failure["status"]) if failure else RunStatus.COMPLETED


def read_run(folder: Path) -> RunState:
    """The state of one run folder (``pending`` when it is absent or unreadable)."""
    summary = read_json(folder / "summary.json")
    failure = read_json(folder / "failed.json")
    info = read_json(folder / "run.json")
    if isinstance(summary, dict):
        status = (RunStatus.COMPLETED if RunOutcome.of(summary) is RunOutcome.COMPLETED
                  else RunStatus.FAILED)
        if status is RunStatus.FAILED and not failure:
            failure = {"status": "failed", "reason": f"{summary.get('outcome')}: "
                                                     f"{summary.get('reason', '')}"}
        return RunState(status, summary, failure if status is RunStatus.FAILED else None, info)
    if isinstance(failure, dict):
        return RunState(RunStatus.ERROR, None, failure, info)
    return RunState(RunStatus.PENDING)


def scan_runs(out: Path, plan: CampaignPlan) -> dict[str, RunState]:
    """The state of every run of the plan, from the run folders."""
    return {r.key: read_run(Path(out) / RUNS / r.key) for r in plan.runs}


def _clean_stale(out: Path) -> None:
    runs = Path(out) / RUNS
    if runs.is_dir():
        for p in runs.iterdir():
            if p.name.startswith((".tmp-", ".old-")):
                shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    out.mkdir(parents=True, exist_ok=True)
    fh = open(out / ".lock", "w")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignLocked(f"{out} is in use by another `cpf campaign` "
                                 f"(one driver per campaign folder)") from None
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        yield
    finally:
        fh.close()


def write_plan(out: Path, plan: CampaignPlan) -> None:
    """campaign.json (the plan) and campaign.yaml (the file as given), atomically."""
    out.mkdir(parents=True, exist_ok=True)
    spec = plan.campaign.spec
    doc = {"name": spec.name, "description": spec.description,
           "campaign_file": str(plan.campaign.path), "mission": str(plan.campaign.mission_path),
           "run_format": RUN_FORMAT, "varied": list(plan.varied), "levels": plan.levels,
           "sources": plan.sources, "duplicates": plan.duplicates,
           "runs": [{"index": r.index, "key": r.key, "model": r.model, "params": r.params}
                    for r in plan.runs]}
    _write_json_atomic(out / "campaign.json", doc)
    tmp = out / f".campaign.yaml.{os.getpid()}.tmp"
    shutil.copyfile(plan.campaign.path, tmp)
    os.replace(tmp, out / "campaign.yaml")


# --------------------------------------------------------------------------- progress
class Progress:
    """Runs done, failed and remaining with an estimate of the time left.

    A tqdm bar on a terminal; elsewhere a plain line at most every ``every_s`` seconds.
    """

    def __init__(self, total: int, skipped: int, name: str, *, enabled: bool = True,
                 stream: Any = None, every_s: float = 10.0) -> None:
        self.total, self.skipped, self.name = total, skipped, name
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.every_s = every_s
        self.done = self.failed = 0
        self.t0 = time.perf_counter()
        self._last = -1e9
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm
            desc = f"{name} ({skipped} done before)" if skipped else name
            self.bar = tqdm(total=total, desc=desc, unit="run", file=self.stream,
                            mininterval=0.5, dynamic_ncols=True)
        elif enabled:
            self._line(force=True)

    def _eta(self) -> str:
        left = self.total - self.done
        el = time.perf_counter() - self.t0
        if self.done == 0 or left == 0:
            return "?" if left else "0s"
        s = el / self.done * left
        return f"{s / 60:.1f} min" if s >= 90 else f"{s:.0f} s"

    def _line(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < self.every_s:
            return
        self._last = now
        skipped = f", {self.skipped} done before" if self.skipped else ""
        print(f"{self.name}: {self.done}/{self.total} done, {self.failed} failed, "
              f"{self.total - self.done} remaining{skipped}, ~{self._eta()} left",
              file=self.stream, flush=True)

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed {self.failed}, remaining {self.total - self.done}",
                                     refresh=False)
            self.bar.update(1)
        elif self.enabled:
            self._line(force=self.done == self.total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- the driver
@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Client]:
    """A Dask client: to ``scheduler`` as given, or to a local cluster sized to the machine.

    The local cluster runs ``workers`` processes (default: the machine's cores) of one thread
    each (the simulation holds the GIL), dashboard off; it is closed on the way out.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    # The worker processes start with SIGINT ignored: a Ctrl-C at the terminal reaches the
    # whole process group, and it is the driver's to handle (cancel, record, close the
    # cluster), not a traceback from every worker.
    with _sigint_ignored():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    with cluster, Client(cluster) as client:
        yield client


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def run_campaign(plan: CampaignPlan, out: str | Path, client: Client, *,
                 retry_failed: bool = False, progress: bool = True,
                 task: Callable[[dict[str, Any]], dict[str, Any]] = execute_run,
                 stream: Any = None) -> CampaignResult:
    """Run every run of the plan not already done; each result lands in its run folder.

    ``task`` is the function a worker runs (default :func:`execute_run`; tests pass a broken
    one). Ctrl-C cancels what is queued and returns with ``interrupted`` set: every run folder
    is then complete or absent, and the next start resumes.
    """
    from distributed import as_completed

    out = Path(out)
    t0 = time.perf_counter()
    with _lock(out):
        _clean_stale(out)
        write_plan(out, plan)
        states = scan_runs(out, plan)
        todo = [r for r in plan.runs if not (states[r.key].status.done and not (
            retry_failed and states[r.key].status is RunStatus.FAILED))]
        res = CampaignResult(total=len(plan.runs), skipped=len(plan.runs) - len(todo))
        bar = Progress(len(todo), res.skipped, plan.name, enabled=progress, stream=stream)
        # Dask keys: the run key, plus this start's token — a task cancelled by an interrupt
        # may still be forgetting its key on a long-lived scheduler when the resume submits.
        token = uuid.uuid4().hex[:8]
        by_key = {f"cpf-run-{r.key}-{token}": r for r in todo}
        futures = []
        try:
            for dkey, r in by_key.items():
                futures.append(client.submit(task, _task_payload(r, plan), key=dkey, pure=False))
                res.submitted += 1
            for fut in as_completed(futures):
                run = by_key[fut.key]
                try:
                    result = fut.result()
                except Exception as exc:  # the task never returned (a worker died, …)
                    result = {"key": run.key, "files": {}, "error": {
                        "type": type(exc).__name__, "message": str(exc),
                        "traceback": "".join(traceback.format_exception(exc))}}
                fut.release()
                status = commit_run(out, run, result)
                res.keys_run.append(run.key)
                if status is RunStatus.COMPLETED:
                    res.completed += 1
                elif status is RunStatus.FAILED:
                    res.failed += 1
                else:
                    res.errors += 1
                bar.update(status is RunStatus.COMPLETED)
            futures = []
        except KeyboardInterrupt:
            res.interrupted = True
        finally:
            bar.close()
            if futures:
                with contextlib.suppress(Exception):
                    client.cancel(futures)
        res.wall_s = time.perf_counter() - t0
    return res
