"""Plots of a run folder (``cpf report DIR``), drawn from its files alone.

- trajectories.png: the aircraft's paths and flown trajectories (north up, east right);
- coordination.png: θ_i − mean θ (the paper's Fig. 3b), the aircraft's own along-track errors
  (truth), and the formation spread of both, the aircraft's beside θ's (Fig. 3c);
- speeds.png: ground speed, airspeed and the airspeed command;
- events.png: event instants per aircraft (Fig. 3d);
- trigger.png: |q̃_i| against its bound β|q_i| + μ (Fig. 4);
- cross_track.png: cross-track error per aircraft;
- airframe.png (JSBSim runs): bank and command, altitude error, airspeed error, throttle.
"""

from __future__ import annotations

import json
import os
import threading
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cpf_guidance.session.runfolder import aircraft_formation, read_events, read_timeseries  # noqa: E402
from cpf_guidance.mission import aircraft_path, load_mission  # noqa: E402

__all__ = ["FIGURES", "draw_plots"]

#: the figures of a run folder's plots/, in the order they are drawn (airframe.png: runs
#: whose time series has the airframe's columns, JSBSim)
FIGURES = ("trajectories.png", "coordination.png", "speeds.png", "events.png", "trigger.png",
           "cross_track.png", "airframe.png")


#: the figures' fixed margins (inches): room for the tick labels and the y label on the left,
#: the suptitle and an axes title above, the x tick labels and label below, and between two
#: rows the upper one's tick labels and the lower one's title. Fixed, not measured: a
#: layout engine (constrained or tight) measures every text of a figure once more before
#: it is drawn, which costs more than the drawing itself
LEFT_IN, RIGHT_IN, TOP_IN, BOTTOM_IN, GAP_IN = 0.9, 0.2, 0.55, 0.5, 0.55
FIG_WIDTH_IN = 8.0


def _fig(rows: int = 1, cols: int = 1, h: float = 3.2):
    """A figure of ``rows`` × ``cols`` axes, each row ``h`` inches high, laid out with the
    fixed margins above."""
    height_in = h * rows
    fig, axes = plt.subplots(rows, cols, figsize=(FIG_WIDTH_IN, height_in), squeeze=False)
    axes_h_in = (height_in - TOP_IN - BOTTOM_IN - (rows - 1) * GAP_IN) / rows
    fig.subplots_adjust(left=LEFT_IN / FIG_WIDTH_IN, right=1.0 - RIGHT_IN / FIG_WIDTH_IN,
                        bottom=BOTTOM_IN / height_in, top=1.0 - TOP_IN / height_in,
                        hspace=GAP_IN / axes_h_in, wspace=0.25)
    return fig, axes


def _paths_from_mission(folder: Path):
    mission = load_mission(folder / "mission.yaml")
    return mission, {a.id: aircraft_path(mission, a.id) for a in mission.aircraft}


#: frames of an aircraft drawn at most: a longer run is drawn every k-th frame (and every
#: frame with an event, and the last), so the memory and time of its plots stay bounded
PLOT_FRAMES = 20000


def _drawn_frames(track: dict[int, dict[str, np.ndarray]]) -> np.ndarray | None:
    """The frame numbers drawn (the same for every aircraft), None for all of them."""
    n = max(len(d["t_s"]) for d in track.values())
    if n <= PLOT_FRAMES:
        return None
    every = -(-n // PLOT_FRAMES)
    picks = [np.arange(0, n, every), [n - 1]]
    for d in track.values():
        picks += [np.nonzero(d["event"] > 0)[0], [len(d["t_s"]) - 1]]
    return np.unique(np.concatenate(picks).astype(np.int64))


def draw_plots(folder: str | Path) -> list[Path]:
    """Draw every plot of a run folder into ``folder/plots``; returns the files written.

    The figures are independent (each its own data, figure and file): where the process can
    fork safely (POSIX, no other thread running) a copy of it draws about half of them
    (:data:`_COPY_DRAWS`) while this one draws the others, on a machine with two free cores
    in about half the time; the copy's figures are drawn here if it fails."""
    folder = Path(folder)
    plots = folder / "plots"
    plots.mkdir(exist_ok=True)
    data = _read(folder)
    if data is None:
        return []
    names = [n for n in FIGURES if n != "airframe.png" or "throttle_norm" in data.ts_first]
    mine = [n for n in names if n not in _COPY_DRAWS]
    theirs = [n for n in names if n in _COPY_DRAWS]
    pid = _fork() if theirs else 0
    if pid == 0:  # no copy: every figure here
        mine, theirs = names, []
    elif pid < 0:  # the copy: its figures, then it ends without the parent's clean-up
        code = 1
        try:
            _draw(folder, data, theirs)
            code = 0
        finally:
            os._exit(code)
    try:
        _draw(folder, data, mine)
    finally:
        failed = bool(theirs) and os.waitpid(pid, 0)[1] != 0
    if failed:
        _draw(folder, data, theirs)
    return [plots / n for n in names]


#: the figures a forked copy draws: about half of the drawing time (measured: coordination
#: alone is a third of it, trajectories and trigger a sixth each)
_COPY_DRAWS = frozenset({"speeds.png", "trigger.png", "cross_track.png", "airframe.png"})


def _fork() -> int:
    """A forked copy's pid here (and -1 in the copy), or 0 for no copy: not POSIX, or another
    thread runs (it would be forked mid-work, holding its locks)."""
    if not hasattr(os, "fork") or threading.active_count() > 1:
        return 0
    try:
        pid = os.fork()
    except OSError:
        return 0
    return pid if pid > 0 else -1


@dataclass(frozen=True)
class _RunData:
    """What the figures draw, read once from a run folder."""

    ts: dict[int, dict[str, np.ndarray]]  # every column, of the drawn frames
    track: dict[int, dict[str, np.ndarray]]  # the formation's columns, of every frame
    frames: np.ndarray | None  # the drawn frames' numbers; None: every frame
    events: dict[int, list[tuple[float, int]]]
    summary: dict
    mission: Any
    paths: dict

    @property
    def ts_first(self) -> dict[str, np.ndarray]:
        return next(iter(self.ts.values()))


def _read(folder: Path) -> _RunData | None:
    track = read_timeseries(folder, ("t_s", "north_m", "east_m", "gamma_m", "event"))
    if not track:
        return None
    frames = _drawn_frames(track)
    ts = read_timeseries(folder, frames=frames)
    mission, paths = _paths_from_mission(folder)
    return _RunData(ts, track, frames, read_events(folder),
                    json.loads((folder / "summary.json").read_text()), mission, paths)


def _draw(folder: Path, data: _RunData, names: list[str]) -> None:
    """Draw the figures ``names`` (of :data:`FIGURES`) into ``folder/plots``."""
    ts, track, frames, events, summary = (data.ts, data.track, data.frames, data.events,
                                          data.summary)
    mission, paths = data.mission, data.paths
    title = f"{summary['mission']} · {summary['model']} · {summary['coordination']}"
    plots = folder / "plots"

    def save(fig, name: str) -> None:
        fig.suptitle(title, fontsize=9)
        fig.savefig(plots / name, dpi=110)
        plt.close(fig)

    t0 = next(iter(ts.values()))["t_s"]
    n = min(len(d["t_s"]) for d in ts.values())

    # trajectories over the paths
    if "trajectories.png" in names:
        fig, ax = _fig(h=6.0)
        a = ax[0, 0]
        for aid, d in ts.items():
            g = d["gamma_m"]
            g = g[np.isfinite(g)]
            if len(g):
                gs = np.linspace(g.min() - 5.0, g.max() + 5.0, 600)
                pts = np.array([paths[aid].position(x) for x in gs])
                a.plot(pts[:, 1], pts[:, 0], "--", lw=0.8, color="0.6")
            (line,) = a.plot(d["east_m"], d["north_m"], lw=1.2, label=f"aircraft {aid}")
            a.plot(d["east_m"][0], d["north_m"][0], "o", color=line.get_color(), ms=4)
        a.set_xlabel("east (m)")
        a.set_ylabel("north (m)")
        east = np.concatenate([d["east_m"] for d in ts.values()])
        north = np.concatenate([d["north_m"] for d in ts.values()])
        extent = sorted([np.ptp(east), np.ptp(north)])
        if extent[0] > 0 and extent[1] / extent[0] < 6.0:
            a.set_aspect("equal", adjustable="datalim")
        else:  # a long straight formation: equal axes would squeeze it into one line
            a.set_title("(axes not to scale)", fontsize=8, loc="right")
        a.legend(fontsize=8)
        a.set_title("trajectories (solid) over the paths (dashed)", fontsize=9)
        save(fig, "trajectories.png")

    # coordination: the virtual targets' θ, the aircraft's own along-track errors (truth), and
    # the two spreads side by side
    if "coordination.png" in names:
        fig, ax = _fig(3, 1, h=2.6)
        th = np.array([d["theta_m"][:n] for d in ts.values()])
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a frame where no θ is known
            mean = np.nanmean(th, axis=0)
            spread = np.nanmax(th, axis=0) - np.nanmin(th, axis=0)
        for aid, d in ts.items():
            ax[0, 0].plot(t0[:n], d["theta_m"][:n] - mean, label=f"aircraft {aid}")
        ax[0, 0].set_ylabel("θ_i − mean θ (m)", fontsize=8)
        ax[0, 0].set_title("virtual targets", fontsize=8, loc="right")
        ax[0, 0].legend(fontsize=7)
        form = aircraft_formation(mission, track)  # every frame: the progress follows each one
        if frames is not None:
            form = replace(form, t_s=form.t_s[frames[frames < len(form.t_s)]],
                           progress_m=form.progress_m[:, frames[frames < len(form.t_s)]],
                           error_m=form.error_m[:, frames[frames < len(form.t_s)]])
        for r, aid in enumerate(form.ids):
            ax[1, 0].plot(form.t_s, form.error_m[r], label=f"aircraft {aid}")
        ax[1, 0].set_ylabel("along-track error (m)", fontsize=8)
        ax[1, 0].set_title("aircraft (truth): γ*_i − s_i − team mean", fontsize=8, loc="right")
        ax[2, 0].semilogy(form.t_s, np.maximum(form.spread_m, 1e-12), lw=1.4, color="C3",
                          label="aircraft (truth)")
        ax[2, 0].semilogy(t0[:n], np.maximum(spread, 1e-12), lw=1.0, ls="--", color="0.3",
                          label="virtual targets θ")
        ax[2, 0].axhline(summary["formation"]["settle_band_m"], color="0.5", ls=":",
                         label="settle band")
        ax[2, 0].set_ylabel("spread max − min (m)", fontsize=8)
        ax[2, 0].set_xlabel("t (s)")
        ax[2, 0].legend(fontsize=7)
        save(fig, "coordination.png")

    # speeds
    if "speeds.png" in names:
        fig, ax = _fig()
        for aid, d in ts.items():
            (l,) = ax[0, 0].plot(d["t_s"], d["groundspeed_mps"], lw=1.0, label=f"{aid} ground")
            ax[0, 0].plot(d["t_s"], d["airspeed_cmd_mps"], ":", lw=0.8, color=l.get_color(),
                          label=f"{aid} airspeed cmd")
        ax[0, 0].set_ylabel("speed (m/s)")
        ax[0, 0].set_xlabel("t (s)")
        ax[0, 0].legend(fontsize=7, ncol=3)
        save(fig, "speeds.png")

    # events
    if "events.png" in names:
        fig, ax = _fig(h=2.6)
        for k, aid in enumerate(sorted(ts)):
            times = [t for t, _ in events.get(aid, [])]
            ax[0, 0].vlines(times, k + 0.6, k + 1.4, lw=0.8)
        ax[0, 0].set_yticks(range(1, len(ts) + 1), [f"{a} ({len(events.get(a, []))})"
                                                      for a in sorted(ts)])
        ax[0, 0].set_ylabel("aircraft (events)")
        ax[0, 0].set_xlabel("t (s)")
        if n > 1:  # one frame: no time axis to span
            ax[0, 0].set_xlim(t0[0], t0[n - 1])
        save(fig, "events.png")

    # trigger condition
    if "trigger.png" in names:
        fig, ax = _fig(len(ts), 1, h=2.2)
        for k, (aid, d) in enumerate(sorted(ts.items())):
            qt = np.abs(d["q_ref_m"] - d["q_m"])
            ax[k, 0].semilogy(d["t_s"], np.maximum(qt, 1e-12), lw=0.8, label="|q̃|")
            ax[k, 0].semilogy(d["t_s"], np.maximum(d["bound_m"], 1e-12), lw=0.8,
                              label="β|q| + μ")
            ax[k, 0].set_ylabel(f"aircraft {aid}")
            ax[k, 0].legend(fontsize=7, loc="upper right")
        ax[-1, 0].set_xlabel("t (s)")
        save(fig, "trigger.png")

    # cross-track
    if "cross_track.png" in names:
        fig, ax = _fig()
        for aid, d in ts.items():
            ax[0, 0].plot(d["t_s"], d["cross_track_m"], lw=0.9, label=f"aircraft {aid}")
        ax[0, 0].set_ylabel("cross-track error (m)")
        ax[0, 0].set_xlabel("t (s)")
        ax[0, 0].legend(fontsize=8)
        save(fig, "cross_track.png")

    # airframe figures (JSBSim runs)
    if "airframe.png" in names:
        fig, ax = _fig(4, 1, h=2.0)
        for aid, d in ts.items():
            (l,) = ax[0, 0].plot(d["t_s"], np.degrees(d["roll_rad"]), lw=0.8, label=f"{aid}")
            ax[0, 0].plot(d["t_s"], np.degrees(d["roll_cmd_rad"]), ":", lw=0.7,
                          color=l.get_color())
            ax[1, 0].plot(d["t_s"], d["alt_m"] - d["altitude_cmd_m"], lw=0.8)
            ax[2, 0].plot(d["t_s"], d["airspeed_mps"] - d["airspeed_cmd_mps"], lw=0.8)
            ax[3, 0].plot(d["t_s"], d["throttle_norm"], lw=0.8)
        for k, lab in enumerate(["bank (deg), cmd dotted", "altitude error (m)",
                                 "airspeed error (m/s)", "throttle"]):
            ax[k, 0].set_ylabel(lab, fontsize=8)
        ax[0, 0].legend(fontsize=7, ncol=5)
        ax[-1, 0].set_xlabel("t (s)")
        save(fig, "airframe.png")
