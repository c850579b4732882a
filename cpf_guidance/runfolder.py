"""The run folder: time series, events, summary.json and plots of one run (DESIGN.md).

Layout of a run folder::

    summary.json      the contract other parts rely on (fields listed in DESIGN.md)
    mission.yaml      the mission exactly as flown (after overrides)
    timeseries.csv    one row per aircraft per guidance frame (columns: COLUMNS)
    events.csv        one row per coordination event (aircraft, t_s, kind, q_m, vr_mps, theta_m)
    plots/*.png       drawn by :mod:`cpf_guidance.report`

:class:`TeamLog` collects rows during a run (in-process or from the SITL's logs) and
:func:`summarize` turns them into the summary; both transports go through the same code.
"""

from __future__ import annotations

import csv
import enum
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from cpf_guidance.core.agent import AgentStatus
from cpf_guidance.core.coordination import EventRecord
from cpf_guidance.mission import Mission, aircraft_path

__all__ = ["RunOutcome", "TeamLog", "AircraftTotals", "summarize", "write_run_folder",
           "read_timeseries", "COLUMNS"]

TRUTH_COLUMNS = ("north_m", "east_m", "alt_m", "course_rad", "groundspeed_mps",
                 "airspeed_mps", "roll_rad")
AGENT_COLUMNS = ("gamma_m", "theta_m", "vr_mps", "q_m", "q_ref_m", "bound_m", "e1_m", "e2_m",
                 "roll_cmd_rad", "airspeed_cmd_mps", "altitude_cmd_m", "event")
COLUMNS = ("aircraft", "t_s", *TRUTH_COLUMNS, *AGENT_COLUMNS, "cross_track_m")


class RunOutcome(enum.Enum):
    """Why a run ended."""

    COMPLETED = "completed"
    CRASH = "crash"
    STALL = "stall"
    ENVELOPE = "left_envelope"
    NUMERICAL_FAILURE = "numerical_failure"
    TRIM_FAILED = "trim_failed"
    INTERRUPTED = "interrupted"
    CHILD_DIED = "child_died"
    TIMEOUT = "timeout"

    @property
    def ok(self) -> bool:
        return self is RunOutcome.COMPLETED


@dataclass
class AircraftTotals:
    """Counters of one aircraft at the end of a run."""

    events: int = 0
    refreshes: int = 0
    messages_sent: int = 0
    messages_received: int = 0
    messages_rejected: int = 0
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    exchanges: int = 0
    roll_saturated_s: float = 0.0
    airspeed_saturated_s: float = 0.0
    vr_saturated_s: float = 0.0
    dropped: list[tuple[float, int, str]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


class TeamLog:
    """Rows of a run, per aircraft; extra columns (airframe data) are kept when present."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.rows: dict[int, list[dict[str, float]]] = {a.id: [] for a in mission.aircraft}
        self.events: dict[int, list[EventRecord]] = {a.id: [] for a in mission.aircraft}
        self.totals: dict[int, AircraftTotals] = {a.id: AircraftTotals() for a in mission.aircraft}
        self.extra_columns: list[str] = []
        self._known_keys: frozenset[str] = frozenset(TRUTH_COLUMNS)
        self._paths = {a.id: aircraft_path(mission, a.id) for a in mission.aircraft}

    def add(self, aid: int, t_s: float, truth: dict[str, float], status: AgentStatus | None,
            altitude_cmd_m: float = math.nan) -> None:
        row: dict[str, float] = {"t_s": t_s}
        row.update(truth)
        if not truth.keys() <= self._known_keys:  # a new extra column (in order of arrival)
            for k in truth:
                if k not in TRUTH_COLUMNS and k not in self.extra_columns:
                    self.extra_columns.append(k)
            self._known_keys = frozenset(TRUTH_COLUMNS) | frozenset(self.extra_columns)
        if status is not None:
            row.update(gamma_m=status.gamma_m, theta_m=status.theta_m, vr_mps=status.vr_mps,
                       q_m=status.q_m, q_ref_m=status.q_ref_m, bound_m=status.bound_m,
                       e1_m=status.e1_m, e2_m=status.e2_m, roll_cmd_rad=status.roll_cmd_rad,
                       airspeed_cmd_mps=status.airspeed_cmd_mps, altitude_cmd_m=altitude_cmd_m,
                       event=float(status.event))
            hint = status.gamma_m
        else:
            prev = self.rows[aid][-1] if self.rows[aid] else None
            hint = prev["gamma_m"] if prev and "gamma_m" in prev else 0.0
        xt, _ = self._paths[aid].cross_track(truth["north_m"], truth["east_m"], hint,
                                             window_m=500.0)
        row["cross_track_m"] = xt
        self.rows[aid].append(row)

    def column(self, aid: int, name: str) -> np.ndarray:
        return np.array([r.get(name, math.nan) for r in self.rows[aid]], dtype=float)


def _settle_time(t: np.ndarray, x: np.ndarray, band: float) -> float | None:
    """First time after which |x| stays inside ``band`` until the end; None if it never does."""
    if len(t) == 0:
        return None
    outside = np.nonzero(~(np.abs(x) < band))[0]
    if len(outside) == 0:
        return float(t[0])
    k = outside[-1] + 1
    return float(t[k]) if k < len(t) else None


def summarize(log: TeamLog, *, model: str, transport: str, wall_s: float,
              outcome: RunOutcome, reason: str = "", extra: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """The summary.json contract (DESIGN.md), from a run's log."""
    m = log.mission
    ids = [a.id for a in m.aircraft]
    n_frames = min((len(log.rows[i]) for i in ids), default=0)
    t = log.column(ids[0], "t_s")[:n_frames] if n_frames else np.zeros(0)
    duration = n_frames / m.guidance.rate_hz  # simulated time covered by the frames
    # formation spread of θ at each frame
    thetas = np.array([log.column(i, "theta_m")[:n_frames] for i in ids])
    # the spread of the aircraft still coordinating (a killed companion logs no θ)
    alive = np.isfinite(thetas) if n_frames else np.zeros((len(ids), 0), bool)
    if n_frames and len(ids) > 1 and alive[:, -1].sum() >= 2:
        with np.errstate(invalid="ignore"):
            spread = np.where(alive.sum(axis=0) >= 2, np.nanmax(thetas, axis=0)
                              - np.nanmin(thetas, axis=0), np.nan)
        spread = np.where(np.isnan(spread), np.inf, spread)
        final_spread = float(spread[-1])
        settle = _settle_time(t, spread, m.evaluation.settle_band_m)
        live = alive[:, -1]
        mean_speed = float(np.mean(np.gradient(thetas[live].mean(axis=0), t)
                                   [-max(2, n_frames // 20):]))
    else:
        final_spread, settle, mean_speed = 0.0 if len(ids) == 1 else math.nan, None, math.nan
    aircraft = []
    for i in ids:
        tot = log.totals[i]
        ti = log.column(i, "t_s")
        xt = log.column(i, "cross_track_m")
        band = m.evaluation.cross_track_band_m
        s = _settle_time(ti, xt, band)
        settled = s is not None and len(ti) > 0 and s <= ti[0] + 0.8 * (ti[-1] - ti[0])
        if not settled:
            inside = np.nonzero(np.abs(xt) < band)[0]
            s = float(ti[inside[0]]) if len(inside) else (
                float(ti[len(ti) // 2]) if len(ti) else None)
        mask = ti >= s if s is not None else np.zeros(len(ti), bool)
        rms = float(np.sqrt(np.mean(xt[mask] ** 2))) if mask.any() else math.nan
        entry: dict[str, Any] = {
            "id": i,
            "events": tot.events,
            "refreshes": tot.refreshes,
            "messages_sent": tot.messages_sent,
            "messages_received": tot.messages_received,
            "messages_rejected": tot.messages_rejected,
            "rejected_by_reason": dict(sorted(tot.rejected_by_reason.items())),
            "exchanges": tot.exchanges,
            "cross_track_rms_m": rms,
            "cross_track_settle_s": s,
            "cross_track_settled": bool(settled),
            "cross_track_max_after_settle_m": float(np.max(np.abs(xt[mask]))) if mask.any()
            else math.nan,
            "roll_saturated_s": tot.roll_saturated_s,
            "airspeed_saturated_s": tot.airspeed_saturated_s,
            "vr_saturated_s": tot.vr_saturated_s,
            "dropped": [{"t_s": a, "neighbour": b, "why": c} for a, b, c in tot.dropped],
        }
        entry.update(tot.extra)
        aircraft.append(entry)
    c = m.coordination
    summary: dict[str, Any] = {
        "mission": m.name,
        "model": model,
        "transport": transport,
        "coordination": c.mode,
        "protocol": c.protocol,
        "beta": c.beta,
        "mu_m": c.mu_m,
        "refresh_s": c.refresh_s,
        "seed": m.seed,
        "outcome": outcome.value,
        "reason": reason,
        "duration_s": duration,
        "wall_s": wall_s,
        "real_time_factor": duration / wall_s if wall_s > 0 else math.inf,
        "guidance_rate_hz": m.guidance.rate_hz,
        "periodic_equivalent_updates": max(n_frames, 0),
        "formation": {
            "final_spread_m": final_spread,
            "settle_time_s": settle,
            "settle_band_m": m.evaluation.settle_band_m,
            "mean_speed_mps": mean_speed,
        },
        "totals": {
            "events": sum(a["events"] for a in aircraft),
            "messages_sent": sum(a["messages_sent"] for a in aircraft),
            "messages_rejected": sum(a["messages_rejected"] for a in aircraft),
            "rejected_by_reason": _sum_counts(a["rejected_by_reason"] for a in aircraft),
        },
        "aircraft": aircraft,
    }
    if extra:
        summary.update(extra)
    return _jsonable(summary)


def _sum_counts(counts: Iterable[dict[str, int]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, n in c.items():
            out[k] = out.get(k, 0) + n
    return dict(sorted(out.items()))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, (np.floating, np.integer)):
        return _jsonable(x.item())
    return x


def write_run_folder(out: Path, log: TeamLog, summary: dict[str, Any],
                     plots: bool = True) -> Path:
    """Write the time series, events, mission and summary; draw the plots."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mission.yaml").write_text(
        yaml.safe_dump(log.mission.model_dump(mode="json", by_alias=True), sort_keys=False))
    cols = [*COLUMNS, *log.extra_columns]
    with open(out / "timeseries.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for aid, rows in log.rows.items():
            for r in rows:
                w.writerow([aid if c == "aircraft" else _fmt(r.get(c, math.nan)) for c in cols])
    with open(out / "events.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["aircraft", "t_s", "kind", "q_m", "vr_mps", "theta_m"])
        for aid, evs in log.events.items():
            for e in evs:
                w.writerow([aid, _fmt(e.t_s), int(e.kind), _fmt(e.q_m), _fmt(e.vr_mps),
                            _fmt(e.theta_m)])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plots:
        from cpf_guidance.report import draw_plots
        draw_plots(out)
    return out


def _fmt(v: float) -> str:
    return repr(float(v))


def read_timeseries(folder: Path) -> dict[int, dict[str, np.ndarray]]:
    """timeseries.csv as {aircraft id: {column: array}}."""
    with open(Path(folder) / "timeseries.csv", newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        data = np.array([[float(x) for x in row] for row in r], dtype=float) if True else None
    if data.size == 0:
        return {}
    out: dict[int, dict[str, np.ndarray]] = {}
    ids = data[:, 0].astype(int)
    for aid in sorted(set(ids.tolist())):
        sel = data[ids == aid]
        out[aid] = {h: sel[:, k] for k, h in enumerate(header)}
    return out


def read_events(folder: Path) -> dict[int, list[tuple[float, int]]]:
    out: dict[int, list[tuple[float, int]]] = {}
    with open(Path(folder) / "events.csv", newline="") as fh:
        r = csv.DictReader(fh)
        for row in r:
            out.setdefault(int(row["aircraft"]), []).append((float(row["t_s"]), int(row["kind"])))
    return out
