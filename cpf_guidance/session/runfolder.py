"""The run folder: time series, events, summary.json and plots of one run (DESIGN.md).

Layout of a run folder::

    summary.json      the contract other parts rely on (fields listed in DESIGN.md)
    mission.yaml      the mission exactly as flown (after overrides)
    timeseries.csv    one row per aircraft per guidance frame (columns: COLUMNS)
    events.csv        one row per coordination event (aircraft, t_s, kind, q_m, vr_mps, theta_m)
    plots/*.png       drawn by :mod:`cpf_guidance.session.report`

:class:`TeamLog` collects rows during a run (in-process or from the SITL's logs) and
:func:`summarize` turns them into the summary; both transports go through the same code.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tempfile
from array import array
from collections import abc
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Iterable, Iterator, Mapping

import numpy as np
import yaml

from cpf_guidance.core.agent import AgentStatus
from cpf_guidance.core.coordination import EventRecord
from cpf_guidance.mission import Mission, aircraft_path, reference_path
from cpf_guidance.results import AircraftTotals, RunOutcome
from cpf_guidance.vehicles.base import TRUTH_KEYS

__all__ = ["RunOutcome", "TeamLog", "AircraftTotals", "AircraftFormation", "summarize",
           "aircraft_formation", "along_path_progress", "write_run_folder", "read_timeseries",
           "COLUMNS"]

TRUTH_COLUMNS = TRUTH_KEYS  # what every vehicle's truth() has
AGENT_COLUMNS = ("gamma_m", "theta_m", "vr_mps", "q_m", "q_ref_m", "bound_m", "e1_m", "e2_m",
                 "roll_cmd_rad", "airspeed_cmd_mps", "altitude_cmd_m", "event")
COLUMNS = ("aircraft", "t_s", *TRUTH_COLUMNS, *AGENT_COLUMNS, "cross_track_m")


#: columns :func:`summarize` and :func:`aircraft_formation` read, kept in memory as float
#: arrays (8 bytes a frame each); every column goes to the log's spool file
KEPT_COLUMNS = ("t_s", "north_m", "east_m", "gamma_m", "theta_m", "cross_track_m")
#: rows of one aircraft buffered in memory before they are appended to its spool file
SPOOL_ROWS = 2048
#: rows read back from a spool file at a time (bounds the memory of a read-back)
READ_ROWS = 4096
_NO_AGENT = (math.nan,) * len(AGENT_COLUMNS)


class _Track:
    """One aircraft's rows: KEPT_COLUMNS in memory, every row in a binary spool file.

    A spool row is float64 ``[key set, t_s, TRUTH_COLUMNS, AGENT_COLUMNS, cross_track_m,
    extra columns]``: a value the row did not have is NaN, and the key set (an index into
    ``keysets``) says which keys the row had, so the row reads back as it was added."""

    def __init__(self, width: int) -> None:
        self.kept = {c: array("d") for c in KEPT_COLUMNS}
        self.buffer = array("d")  # rows not yet in the spool file
        self.width = width  # values of a spool row
        self.spool: IO[bytes] | None = None  # opened with the first full buffer
        self.spooled = 0  # rows in the spool file
        self.keysets: list[tuple[tuple[str, ...], bool]] = []  # (truth keys, has status)
        self.keyset_ids: dict[tuple[tuple[str, ...], bool], float] = {}
        self.hint_m = 0.0  # γ of the last row's virtual target (0 without one)

    @property
    def frames(self) -> int:
        return len(self.kept["t_s"])

    def flush(self) -> None:
        if not self.buffer:
            return
        if self.spool is None:
            self.spool = tempfile.TemporaryFile(prefix="cpf-teamlog-")
        self.spool.seek(0, io.SEEK_END)
        self.buffer.tofile(self.spool)
        self.spooled += len(self.buffer) // self.width
        self.buffer = array("d")

    def blocks(self) -> Iterator[np.ndarray]:
        """Every row, as (rows, width) float64 blocks of at most READ_ROWS rows."""
        self.flush()
        if self.spool is None:
            return
        self.spool.seek(0)
        left = self.spooled
        while left:
            k = min(left, READ_ROWS)
            yield np.fromfile(self.spool, dtype=np.float64, count=k * self.width).reshape(
                k, self.width)
            left -= k

    def widen(self, width: int) -> None:
        """Rows of ``width`` values from now on; the rows so far get NaN in the new columns."""
        self.flush()
        if self.spool is not None:
            old = np.concatenate(list(self.blocks()))
            new = np.full((len(old), width), math.nan)
            new[:, :self.width] = old
            self.spool.seek(0)
            self.spool.truncate()
            new.tofile(self.spool)
        self.width = width

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` rows."""
        self.flush()
        if n < self.spooled and self.spool is not None:
            self.spool.truncate(n * self.width * 8)
            self.spooled = n
        for a in self.kept.values():
            del a[n:]


class _Columns(abc.Mapping):
    """The formation columns of one aircraft of a TeamLog, each read when looked up."""

    NAMES = ("t_s", "north_m", "east_m", "gamma_m")

    def __init__(self, log: "TeamLog", aid: int) -> None:
        self._log, self._aid = log, aid

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.NAMES:
            raise KeyError(name)
        return self._log.column(self._aid, name)

    def __iter__(self) -> Iterator[str]:
        return iter(self.NAMES)

    def __len__(self) -> int:
        return len(self.NAMES)


class TeamLog:
    """Rows of a run, per aircraft; extra columns (airframe data) are kept when present.

    Memory stays small however long the run: only KEPT_COLUMNS are held in memory (what
    :func:`summarize` reads), every row goes to a spool file as the run goes (SPOOL_ROWS at a
    time) and is read back from it by :meth:`column` (other columns), :meth:`row_dicts` and
    :meth:`write_timeseries`."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.events: dict[int, list[EventRecord]] = {a.id: [] for a in mission.aircraft}
        self.totals: dict[int, AircraftTotals] = {a.id: AircraftTotals() for a in mission.aircraft}
        self.extra_columns: list[str] = []
        self._known_keys: frozenset[str] = frozenset(TRUTH_COLUMNS)
        self._paths = {a.id: aircraft_path(mission, a.id) for a in mission.aircraft}
        self._tracks = {a.id: _Track(self._width) for a in mission.aircraft}

    @property
    def _width(self) -> int:
        return len(COLUMNS) + len(self.extra_columns)  # the key set in place of "aircraft"

    @property
    def _spool_columns(self) -> list[str]:
        return ["", *COLUMNS[1:], *self.extra_columns]

    def add(self, aid: int, t_s: float, truth: dict[str, float], status: AgentStatus | None,
            altitude_cmd_m: float = math.nan) -> None:
        if not truth.keys() <= self._known_keys:  # a new extra column (in order of arrival)
            for k in truth:
                if k not in TRUTH_COLUMNS and k not in self.extra_columns:
                    self.extra_columns.append(k)
            self._known_keys = frozenset(TRUTH_COLUMNS) | frozenset(self.extra_columns)
            for tr in self._tracks.values():
                tr.widen(self._width)
        tr = self._tracks[aid]
        if status is not None:
            agent: tuple[float, ...] = (
                status.gamma_m, status.theta_m, status.vr_mps, status.q_m, status.q_ref_m,
                status.bound_m, status.e1_m, status.e2_m, status.roll_cmd_rad,
                status.airspeed_cmd_mps, altitude_cmd_m, float(status.event))
            hint = status.gamma_m
        else:
            agent, hint = _NO_AGENT, tr.hint_m
        north, east = truth["north_m"], truth["east_m"]
        xt, _ = self._paths[aid].cross_track(north, east, hint, window_m=500.0)
        ks = (tuple(truth), status is not None)
        ks_id = tr.keyset_ids.get(ks)
        if ks_id is None:
            ks_id = tr.keyset_ids[ks] = float(len(tr.keysets))
            tr.keysets.append(ks)
        g = truth.get
        tr.buffer.append(ks_id)
        tr.buffer.append(t_s)
        tr.buffer.extend([g(c, math.nan) for c in TRUTH_COLUMNS])
        tr.buffer.extend(agent)
        tr.buffer.append(xt)
        if self.extra_columns:
            tr.buffer.extend([g(c, math.nan) for c in self.extra_columns])
        k = tr.kept
        k["t_s"].append(t_s)
        k["north_m"].append(north)
        k["east_m"].append(east)
        k["gamma_m"].append(agent[0])
        k["theta_m"].append(agent[1])
        k["cross_track_m"].append(xt)
        tr.hint_m = status.gamma_m if status is not None else 0.0
        if len(tr.buffer) >= SPOOL_ROWS * tr.width:
            tr.flush()

    def frames(self, aid: int) -> int:
        """Rows logged for aircraft ``aid``."""
        return self._tracks[aid].frames

    def column(self, aid: int, name: str) -> np.ndarray:
        """One column of aircraft ``aid``'s rows (NaN where a row did not have it)."""
        tr = self._tracks[aid]
        if name in tr.kept:
            return np.array(tr.kept[name], dtype=float)
        cols = self._spool_columns
        if name not in cols or not name:
            return np.full(tr.frames, math.nan)
        j = cols.index(name)
        parts = [b[:, j].copy() for b in tr.blocks()]
        return np.concatenate(parts) if parts else np.zeros(0)

    def row_dicts(self, aid: int) -> Iterator[dict[str, float]]:
        """Aircraft ``aid``'s rows as they were added: {column: value} of the keys each had
        (t_s, the truth's keys, the agent's columns when it had a status, cross_track_m)."""
        tr = self._tracks[aid]
        index = {c: j for j, c in enumerate(self._spool_columns)}
        keys = [("t_s", *truth, *(AGENT_COLUMNS if has_status else ()), "cross_track_m")
                for truth, has_status in tr.keysets]
        sel = [[index[c] for c in ks] for ks in keys]
        for block in tr.blocks():
            for row in block.tolist():
                k = int(row[0])
                yield dict(zip(keys[k], [row[j] for j in sel[k]]))

    @property
    def rows(self) -> dict[int, list[dict[str, float]]]:
        """{aircraft: its rows as :meth:`row_dicts` gives them} (reads the whole log back)."""
        return {aid: list(self.row_dicts(aid)) for aid in self._tracks}

    def truncate(self, aid: int, n: int) -> None:
        """Keep only the first ``n`` rows of aircraft ``aid`` (a process that stopped early)."""
        self._tracks[aid].truncate(n)

    def series(self) -> dict[int, Mapping[str, np.ndarray]]:
        """What :func:`aircraft_formation` reads: {aircraft: {t_s, north_m, east_m, gamma_m}},
        each column read (copied) when looked up."""
        return {aid: _Columns(self, aid) for aid in self._tracks}

    def write_timeseries(self, path: Path) -> None:
        """timeseries.csv: the header (COLUMNS, then the extra columns), then every row of
        each aircraft in turn, values as ``repr(float)`` (NaN where a row did not have it)."""
        with open(path, "w", newline="") as fh:
            csv.writer(fh).writerow([*COLUMNS, *self.extra_columns])
            for aid, tr in self._tracks.items():
                head = f"{aid},"
                for block in tr.blocks():
                    fh.writelines([head + ",".join(map(repr, row[1:])) + "\r\n"
                                   for row in block.tolist()])


def _settle_time(t: np.ndarray, x: np.ndarray, band: float) -> float | None:
    """First time after which |x| stays inside ``band`` until the end; None if it never does."""
    if len(t) == 0:
        return None
    outside = np.nonzero(~(np.abs(x) < band))[0]
    if len(outside) == 0:
        return float(t[0])
    k = outside[-1] + 1
    return float(t[k]) if k < len(t) else None


#: a figure counts as settled when it entered its band for good within this fraction of the
#: run (a figure that only came inside during the last fifth has not shown it stays there)
SETTLED_BY_FRACTION = 0.8
#: γ window (m) of the nearest-point search that follows an aircraft from frame to frame: far
#: more than it flies in a frame, less than a survey leg
PROGRESS_WINDOW_M = 50.0
#: γ window (m) around the virtual target of the first frame's search (as TeamLog's cross-track)
FIRST_WINDOW_M = 500.0


def _settled_by(settle_s: float | None, t: np.ndarray) -> bool:
    """True when ``settle_s`` is known and comes within SETTLED_BY_FRACTION of the run ``t``."""
    return bool(settle_s is not None and len(t) > 0
                and settle_s <= t[0] + SETTLED_BY_FRACTION * (t[-1] - t[0]))


def along_path_progress(path: Any, north_m: np.ndarray, east_m: np.ndarray,
                        gamma_m: np.ndarray | None = None, start_hint_m: float = 0.0
                        ) -> np.ndarray:
    """An aircraft's own progress along its path, from where it is (m of γ, the reference
    path's parameter, as the virtual target's γ_i).

    γ*_k = the parameter of the point of ``path`` nearest to the position (north_m[k],
    east_m[k]), searched within PROGRESS_WINDOW_M of γ*_{k−1}: the progress is continuous,
    unwrapped over the laps of a closed path, and does not jump to a neighbouring survey leg.
    The first frame is searched within FIRST_WINDOW_M of the virtual target's γ (``gamma_m[0]``)
    when it is finite, else anywhere, nearest to ``start_hint_m``. A frame with no finite
    position is NaN (the search goes on from the last known progress).
    """
    n = len(north_m)
    out = np.full(n, math.nan)
    g0 = float(gamma_m[0]) if gamma_m is not None and len(gamma_m) else math.nan
    hint, window = (g0, FIRST_WINDOW_M) if math.isfinite(g0) else (start_hint_m, math.inf)
    for k in range(n):
        pn, pe = float(north_m[k]), float(east_m[k])
        if not (math.isfinite(pn) and math.isfinite(pe)):
            continue
        hint = path.nearest(pn, pe, hint, window)
        out[k] = hint
        window = PROGRESS_WINDOW_M
    return out


def _wrap(x: np.ndarray, lap_m: float) -> np.ndarray:
    """x wrapped into [−lap/2, lap/2) (a new array; its temporaries computed in place)."""
    y = x + 0.5 * lap_m
    np.remainder(y, lap_m, out=y)
    y -= 0.5 * lap_m
    return y


@dataclass(frozen=True)
class AircraftFormation:
    """The formation of the aircraft themselves, from truth, over the frames all logged.

    For aircraft i at frame k, with γ*_i its :func:`along_path_progress` and s_i its
    along-track offset (the same s_i as the virtual target's θ_i = γ_i − s_i):

    - a_i = γ*_i − s_i: where the aircraft is on the formation's common along-track axis;
    - e_i = a_i − ā, its along-track error, ā the mean of a_j over every aircraft of the
      mission (killed or lost ones too): positive ahead of the team, Σ_i e_i = 0;
    - spread = max_i e_i − min_i e_i.

    On a closed path of lap L the differences are taken modulo the lap: ā is a_1 plus the
    mean of the a_j − a_1 wrapped into [−L/2, L/2), and e_i is wrapped the same way (an
    aircraft a whole lap ahead is in formation).

    Attributes
    ----------
    ids : the mission's aircraft ids, the rows of the arrays.
    t_s : (frames,) frame times, s.
    progress_m : (aircraft, frames) γ*_i, m.
    error_m : (aircraft, frames) e_i, m.
    """

    ids: tuple[int, ...]
    t_s: np.ndarray
    progress_m: np.ndarray
    error_m: np.ndarray

    @property
    def spread_m(self) -> np.ndarray:
        """(frames,) max − min of the along-track errors, m (NaN where one is unknown)."""
        if self.error_m.shape[1] == 0:
            return np.zeros(0)
        return self.error_m.max(axis=0) - self.error_m.min(axis=0)


def aircraft_formation(mission: Mission, series: Mapping[int, Mapping[str, np.ndarray]]
                       ) -> AircraftFormation:
    """The :class:`AircraftFormation` of a run; ``series[aid]`` holds aircraft ``aid``'s columns
    ``t_s``, ``north_m``, ``east_m`` and (optional) ``gamma_m``, as a TeamLog or a
    timeseries.csv has them. Frames are matched by index; frames beyond the shortest
    aircraft's are left out (all of them when an aircraft of the mission logged none)."""
    ids = mission.ids
    n = min((len(series[i]["t_s"]) if i in series else 0 for i in ids), default=0)
    progress = np.full((len(ids), n), math.nan)
    for r, aid in enumerate(ids):
        if n == 0:
            break
        d, a = series[aid], mission.aircraft_by_id(aid)
        gamma = d.get("gamma_m")
        progress[r] = along_path_progress(
            aircraft_path(mission, aid), d["north_m"][:n], d["east_m"][:n],
            None if gamma is None else gamma[:n],
            a.gamma0_m if a.gamma0_m is not None else 0.0)
    along = progress - np.array([mission.aircraft_by_id(i).along_m for i in ids])[:, None]
    ref = reference_path(mission.path)
    if n == 0:
        error = along
    elif ref.closed:
        lap = ref.length_m
        mean = along[0] + _wrap(along - along[0], lap).mean(axis=0)
        error = _wrap(along - mean, lap)
    else:
        error = along - along.mean(axis=0)
    t = np.asarray(series[ids[0]]["t_s"][:n], float) if n else np.zeros(0)
    return AircraftFormation(tuple(ids), t, progress, error)


def _after_settling(t: np.ndarray, settle_s: float | None) -> np.ndarray:
    """The frames "after settling": from ``settle_s``, or over the second half of the run
    when the figure never settled (a fault that breaks the formation for good counts)."""
    if settle_s is not None:
        return t >= settle_s
    return t >= t[len(t) // 2] if len(t) else np.zeros(0, bool)


def _mean_speed(t: np.ndarray, x: np.ndarray) -> float:
    """Mean of dx/dt over the last twentieth of the run (at least 2 frames); NaN if < 2."""
    if len(t) < 2:
        return math.nan
    return float(np.mean(np.gradient(x, t)[-max(2, len(t) // 20):]))


def summarize(log: TeamLog, *, model: str, transport: str, wall_s: float,
              outcome: RunOutcome, reason: str = "", extra: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """The summary.json contract (DESIGN.md), from a run's log; complete for any log,
    however short (no frame, one frame, aircraft with fewer frames than others).

    Formation figures of the aircraft (truth, :class:`AircraftFormation`), over the frames
    every aircraft logged: ``aircraft_spread_m`` (at the last frame), ``aircraft_settle_time_s``
    (when the spread entered ``evaluation.settle_band_m`` for good), ``aircraft_settled``
    (settled within SETTLED_BY_FRACTION of the run), ``aircraft_spread_p95_m`` (95th
    percentile after settling: from ``aircraft_settle_time_s``, or over the second half of the
    run when the spread never settled); per aircraft
    ``along_track_error_m`` (e_i at the last frame: ahead of the team's mean, positive),
    ``along_track_rms_m`` (RMS of e_i over the same frames as the p95) and ``target_lag_m``
    (γ_i − γ*_i at the last frame: how far the aircraft is behind its own virtual target;
    null when it has none). The virtual targets' figures keep their names:
    ``theta_spread_m``, ``theta_settle_time_s`` (θ_i = γ_i − s_i of the aircraft still
    coordinating).

    ``converged``: the run ran to its end (``outcome`` completed), the aircraft spread settled
    inside ``evaluation.settle_band_m`` and every aircraft's cross-track error inside
    ``evaluation.cross_track_band_m``; ``convergence_failures`` says which did not. An
    outcome ``completed`` whose logs stop short of the session's frames becomes
    ``incomplete``.
    """
    m = log.mission
    ids = [a.id for a in m.aircraft]
    n_frames = min((log.frames(i) for i in ids), default=0)
    expected = int(round(m.session.duration_s * 1_000_000 / m.frame_us))
    if outcome is RunOutcome.COMPLETED and n_frames < expected:
        short = [i for i in ids if log.frames(i) < expected]
        outcome = RunOutcome.INCOMPLETE
        reason = (f"{reason}; " if reason else "") + (
            f"the logs of aircraft {', '.join(map(str, short))} stop after "
            f"{n_frames} of the session's {expected} frames")
    t = log.column(ids[0], "t_s")[:n_frames] if n_frames else np.zeros(0)
    duration = n_frames / m.guidance.rate_hz  # simulated time covered by the frames
    band = m.evaluation.settle_band_m
    # formation spread of θ at each frame
    thetas = np.array([log.column(i, "theta_m")[:n_frames] for i in ids]).reshape(
        len(ids), n_frames)
    # the spread of the aircraft still coordinating (a killed companion logs no θ)
    alive = np.isfinite(thetas)
    if n_frames and len(ids) > 1 and alive[:, -1].sum() >= 2:
        with np.errstate(invalid="ignore"):
            spread = np.where(alive.sum(axis=0) >= 2, np.nanmax(thetas, axis=0)
                              - np.nanmin(thetas, axis=0), np.nan)
        spread = np.where(np.isnan(spread), np.inf, spread)
        final_spread = float(spread[-1])
        settle = _settle_time(t, spread, band)
        mean_speed = _mean_speed(t, thetas[alive[:, -1]].mean(axis=0))
    else:
        final_spread, settle, mean_speed = 0.0 if len(ids) == 1 else math.nan, None, math.nan
    thetas = alive = spread = None  # (aircraft, frames) arrays: freed before the next ones
    # the aircraft themselves
    form = aircraft_formation(m, log.series())
    a_spread = form.spread_m
    a_settle = _settle_time(form.t_s, a_spread, band)
    a_settled = _settled_by(a_settle, form.t_s)
    after = _after_settling(form.t_s, a_settle)
    a_final = float(a_spread[-1]) if len(a_spread) else math.nan
    a_p95 = float(np.percentile(a_spread[after], 95)) if after.any() else math.nan
    xt_band = m.evaluation.cross_track_band_m
    aircraft = []
    failures: list[dict[str, Any]] = []
    for r, i in enumerate(ids):
        tot = log.totals[i]
        ti = log.column(i, "t_s")
        xt = log.column(i, "cross_track_m")
        s_raw = _settle_time(ti, xt, xt_band)
        settled = _settled_by(s_raw, ti)
        s = s_raw
        if not settled:
            inside = np.nonzero(np.abs(xt) < xt_band)[0]
            s = float(ti[inside[0]]) if len(inside) else (
                float(ti[len(ti) // 2]) if len(ti) else None)
        mask = ti >= s if s is not None else np.zeros(len(ti), bool)
        rms = float(np.sqrt(np.mean(xt[mask] ** 2))) if mask.any() else math.nan
        err = form.error_m[r]
        gamma_last = log.column(i, "gamma_m")[n_frames - 1] if n_frames else math.nan
        entry: dict[str, Any] = {
            "id": i,
            "along_track_error_m": float(err[-1]) if len(err) else math.nan,
            "along_track_rms_m": float(np.sqrt(np.mean(err[after] ** 2))) if after.any()
            else math.nan,
            "target_lag_m": float(gamma_last - form.progress_m[r, -1]) if n_frames
            else math.nan,
            "cross_track_rms_m": rms,
            "cross_track_settle_s": s,
            "cross_track_settled": bool(settled),
            "cross_track_max_after_settle_m": float(np.max(np.abs(xt[mask]))) if mask.any()
            else math.nan,
            "events": tot.events,
            "refreshes": tot.refreshes,
            "messages_sent": tot.messages_sent,
            "messages_received": tot.messages_received,
            "messages_rejected": tot.messages_rejected,
            "rejected_by_reason": dict(sorted(tot.rejected_by_reason.items())),
            "exchanges": tot.exchanges,
            "roll_saturated_s": tot.roll_saturated_s,
            "airspeed_saturated_s": tot.airspeed_saturated_s,
            "vr_saturated_s": tot.vr_saturated_s,
            "dropped": [{"t_s": a, "neighbour": b, "why": c} for a, b, c in tot.dropped],
        }
        entry.update(tot.extra)
        aircraft.append(entry)
        if not settled:
            failures.append(_failure(
                f"aircraft[{i}].cross_track_rms_m", i, rms, xt_band, s_raw,
                f"aircraft {i} cross-track RMS {_fmt_m(rms)} vs band {xt_band:g} m"))
    if n_frames == 0:  # no figure to judge
        failures = [{"figure": "frames", "aircraft": None, "value": 0, "band_m": None,
                     "settle_s": None, "why": "no frame was flown"}]
    elif not a_settled:
        failures.insert(0, _failure(
            "formation.aircraft_spread_m", None, a_final, band, a_settle,
            f"aircraft spread {_fmt_m(a_final)} vs settle band {band:g} m"))
    if not outcome.ok:
        failures.insert(0, {"figure": "outcome", "aircraft": None, "value": outcome.value,
                            "band_m": None, "settle_s": None,
                            "why": f"the run did not run to its end ({outcome.value})"})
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
        "converged": not failures,
        "convergence_failures": failures,
        "duration_s": duration,
        "wall_s": wall_s,
        "real_time_factor": duration / wall_s if wall_s > 0 else math.inf,
        "guidance_rate_hz": m.guidance.rate_hz,
        "periodic_equivalent_updates": max(n_frames, 0),
        "formation": {
            "aircraft_spread_m": a_final,
            "aircraft_spread_p95_m": a_p95,
            "aircraft_settle_time_s": a_settle,
            "aircraft_settled": a_settled,
            "theta_spread_m": final_spread,
            "theta_settle_time_s": settle,
            "settle_band_m": band,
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


def _failure(figure: str, aid: int | None, value: float, band_m: float,
             settle_s: float | None, what: str) -> dict[str, Any]:
    """One entry of ``convergence_failures``: the figure, its value against its band."""
    when = "never settled" if settle_s is None else f"settled only at {settle_s:.1f} s"
    return {"figure": figure, "aircraft": aid, "value": value, "band_m": band_m,
            "settle_s": settle_s, "why": f"{what} ({when})"}


def _fmt_m(x: float) -> str:
    """A length in metres: 3 significant digits, whole metres from a kilometre on."""
    if not math.isfinite(x):
        return "unknown"
    return f"{x:.0f} m" if abs(x) >= 1000 else f"{x:.3g} m"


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
    log.write_timeseries(out / "timeseries.csv")
    write_events(out / "events.csv", log)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plots:
        from cpf_guidance.session.report import draw_plots
        draw_plots(out)
    return out


def write_events(path: Path, log: TeamLog) -> None:
    """events.csv: one row per coordination event of each aircraft in turn."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["aircraft", "t_s", "kind", "q_m", "vr_mps", "theta_m"])
        for aid, evs in log.events.items():
            for e in evs:
                w.writerow([aid, _fmt(e.t_s), int(e.kind), _fmt(e.q_m), _fmt(e.vr_mps),
                            _fmt(e.theta_m)])


def _fmt(v: float) -> str:
    return repr(float(v))


#: lines of timeseries.csv parsed at a time by :func:`read_timeseries`
PARSE_LINES = 16384


def read_timeseries(folder: Path, columns: Iterable[str] | None = None,
                    frames: np.ndarray | None = None) -> dict[int, dict[str, np.ndarray]]:
    """timeseries.csv as {aircraft id: {column: array}}: every column, or only ``columns``
    (those the file has), of every frame, or only of each aircraft's frames numbered in
    ``frames`` (0 its first). Parsed by numpy PARSE_LINES lines at a time: the memory is the
    result's, 8 bytes a value."""
    with open(Path(folder) / "timeseries.csv", newline="") as fh:
        header = next(csv.reader([fh.readline()]))
        use = list(range(len(header))) if columns is None else [0, *(
            header.index(c) for c in dict.fromkeys(columns) if c in header and c != "aircraft")]
        names = [header[j] for j in use]
        keep = None if frames is None else np.unique(np.asarray(frames, dtype=np.int64))
        parts: dict[int, list[np.ndarray]] = {}
        seen: dict[int, int] = {}  # frames of each aircraft parsed so far
        while True:
            lines = [line for _, line in zip(range(PARSE_LINES), fh)]
            if not lines:
                break
            block = np.loadtxt(lines, delimiter=",", dtype=float, usecols=use, ndmin=2)
            ids = block[:, 0].astype(int)
            starts = np.r_[0, np.nonzero(np.diff(ids))[0] + 1, len(ids)]
            for a, b in zip(starts[:-1].tolist(), starts[1:].tolist()):
                aid, k0 = int(ids[a]), seen.get(int(ids[a]), 0)
                rows = block[a:b]
                if keep is not None:
                    lo, hi = np.searchsorted(keep, [k0, k0 + (b - a)])
                    rows = rows[keep[lo:hi] - k0]
                parts.setdefault(aid, []).append(rows)
                seen[aid] = k0 + (b - a)
    out: dict[int, dict[str, np.ndarray]] = {}
    for aid in sorted(parts):
        data = np.concatenate(parts[aid])
        out[aid] = {h: data[:, k] for k, h in enumerate(names)}
    return out


def read_events(folder: Path) -> dict[int, list[tuple[float, int]]]:
    out: dict[int, list[tuple[float, int]]] = {}
    with open(Path(folder) / "events.csv", newline="") as fh:
        r = csv.DictReader(fh)
        for row in r:
            out.setdefault(int(row["aircraft"]), []).append((float(row["t_s"]), int(row["kind"])))
    return out
