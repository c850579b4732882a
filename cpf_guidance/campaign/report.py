"""The campaign report (``DIR/report/``): plots of the figures against what was varied, and a
markdown summary. Only the plots whose parameters were varied are drawn.

- ``events_spread_vs_beta.png``, ``events_spread_vs_mu.png``: coordination events (all
  aircraft) and the aircraft's final spread (truth) against β (lines per μ) and against μ
  (lines per β), a panel per coordination mode;
- ``spread_crosstrack_vs_loss.png``, ``spread_crosstrack_vs_turbulence.png``: the aircraft's
  final spread and worst cross-track RMS against the loss rate (lines per turbulence case)
  and against turbulence (lines per loss rate);
- ``metrics_vs_<parameter>.png``: events, spread and cross-track against any other varied
  parameter (wind, delay, T_max, team_size, a random draw, …);
- ``distributions.png``: the figures' distributions over seeds and draws, a box per group
  (median, quartiles, 10-90 % whiskers);
- ``bands_over_time.png``: the aircraft's spread, θ spread and worst |cross-track| against
  time, median and 10-90 % band over the runs of each group (from each run's bands.csv).

Every line is the median over the runs that share its x, line and panel values (seeds, draws
and any parameter not on the plot), with the 10-90 % band shaded. Only completed runs enter
the plots and medians; README.md counts the others and lists why they failed.
"""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cpf_guidance.campaign.execute import RunStatus
from cpf_guidance.campaign.expand import CampaignPlan
from cpf_guidance.campaign.results import FIGURES

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["draw_report", "write_readme", "parameter_kind"]

LABELS = {
    "events_total": "events (all aircraft)",
    "aircraft_spread_m": "final aircraft spread [m]",
    "theta_spread_m": "final θ spread [m]",
    "cross_track_rms_max_m": "cross-track RMS, worst [m]",
    "aircraft_settle_time_s": "aircraft settle time [s]",
}
SHORT = {"events_total": "events", "aircraft_spread_m": "spread",
         "theta_spread_m": "thetaspread", "cross_track_rms_max_m": "crosstrack",
         "aircraft_settle_time_s": "settle"}
PARTNER = {"beta": "mu", "mu": "beta", "loss": "turbulence", "turbulence": "loss"}
SYMBOL = {"beta": "β", "mu": "μ [m]", "loss": "loss rate", "turbulence": "turbulence",
          "mode": "mode"}
MAX_LINES = 8
MAX_GROUPS = 12


def parameter_kind(plan: CampaignPlan, name: str) -> str:
    """What a varied column is about: beta, mu, mode, loss, turbulence, seed or other."""
    paths = [name]
    grid = plan.campaign.spec.grid.get(name)
    if isinstance(grid, dict):  # a bundle: what its overrides touch
        paths = sorted({p for b in grid.values() for p in b})
    if name in ("rep", "seed") or paths == ["seed"]:
        return "seed"
    for kind, test in (("beta", lambda p: p == "coordination.beta"),
                       ("mu", lambda p: p == "coordination.mu_m"),
                       ("mode", lambda p: p == "coordination.mode"),
                       ("loss", lambda p: p == "network.loss"),
                       ("turbulence", lambda p: p.startswith("environment.turbulence"))):
        if any(test(p) for p in paths):
            return kind
    return "other"


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_").lower()


def _is_numeric(values: list[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _levels(plan: CampaignPlan, df: pd.DataFrame, name: str) -> list[Any]:
    vals = [v for v in df[name].dropna().unique().tolist()]
    if name in plan.levels:
        order = [str(v) if isinstance(v, (list, dict)) else v for v in plan.levels[name]]
        return [v for v in order if v in vals] + [v for v in vals if v not in order]
    return sorted(vals) if _is_numeric(vals) else vals


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.4g}"
    return str(v)


def _quantiles(values: Any) -> tuple[float, float, float]:
    import numpy as np

    a = np.asarray(values, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return math.nan, math.nan, math.nan
    q = np.quantile(a, [0.5, 0.1, 0.9])
    return float(q[0]), float(q[1]), float(q[2])


def _mode_column(plan: CampaignPlan, df: pd.DataFrame) -> str | None:
    for name in plan.varied:
        if parameter_kind(plan, name) == "mode":
            return name
    if "coordination" in df and df["coordination"].nunique() > 1:
        return "coordination"
    return None


def _set_yscale(ax: Any, metric: str, values: Any) -> None:
    import numpy as np

    a = np.asarray(values, float)
    a = a[np.isfinite(a) & (a > 0)]
    if metric in ("aircraft_spread_m", "theta_spread_m") and a.size:
        ax.set_yscale("log")
    elif a.size and a.max() / max(a.min(), 1e-300) > 50:
        ax.set_yscale("log")


def _x_axis(plan: CampaignPlan, df: pd.DataFrame, x: str) -> tuple[list[Any], bool, bool]:
    """(levels, numeric, binned)"""
    lv = _levels(plan, df, x)
    numeric = _is_numeric(lv)
    return lv, numeric, numeric and len(lv) > 12


def _plot_vs(plan: CampaignPlan, df: pd.DataFrame, x: str, metrics: list[str],
             hue: str | None, panel: str | None, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    panels = _levels(plan, df, panel) if panel else [None]
    hues = _levels(plan, df, hue) if hue else [None]
    lv, numeric, binned = _x_axis(plan, df, x)
    fig, axes = plt.subplots(len(metrics), len(panels), figsize=(max(6.4, 3.6 * len(panels) + 1.2),
                             2.8 * len(metrics)), squeeze=False, constrained_layout=True,
                             sharex=True)
    kind = parameter_kind(plan, x)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, pv in enumerate(panels):
        sub = df if panel is None else df[df[panel] == pv]
        for i, m in enumerate(metrics):
            ax = axes[i][j]
            for h, hv in enumerate(hues):
                part = sub if hue is None else sub[sub[hue] == hv]
                if part.empty:
                    continue
                c = colors[h % len(colors)]
                label = None if hue is None else f"{SYMBOL.get(parameter_kind(plan, hue), hue)}"\
                                                 f" = {_fmt(hv)}"
                if binned:
                    xs = part[x].astype(float).to_numpy()
                    ys = part[m].astype(float).to_numpy()
                    ax.scatter(xs, ys, s=6, alpha=0.35, color=c)
                    edges = np.unique(np.quantile(xs, np.linspace(0, 1, 11)))
                    centers, med, lo, hi = [], [], [], []
                    for a, b in zip(edges[:-1], edges[1:]):
                        sel = (xs >= a) & (xs <= b)
                        if sel.any():
                            q = _quantiles(ys[sel])
                            centers.append(0.5 * (a + b))
                            med.append(q[0]), lo.append(q[1]), hi.append(q[2])
                    pos = centers
                else:
                    pos, med, lo, hi = [], [], [], []
                    for k, v in enumerate(lv):
                        q = _quantiles(part.loc[part[x] == v, m])
                        if math.isnan(q[0]):
                            continue
                        pos.append(v if numeric else k)
                        med.append(q[0]), lo.append(q[1]), hi.append(q[2])
                if not pos:
                    continue
                ax.plot(pos, med, "o-", color=c, ms=3.5, lw=1.3, label=label)
                ax.fill_between(pos, lo, hi, color=c, alpha=0.15, lw=0)
            _set_yscale(ax, m, sub[m])
            if numeric and kind == "mu" and any(v == 0 for v in lv):
                pos_vals = [v for v in lv if v > 0]
                ax.set_xscale("symlog", linthresh=min(pos_vals) if pos_vals else 1.0)
            if not numeric:
                ax.set_xticks(range(len(lv)), [_fmt(v) for v in lv])
            if j == 0:
                ax.set_ylabel(LABELS.get(m, m), fontsize=8)
            if i == 0 and panel is not None:
                ax.set_title(f"{pv}", fontsize=9)
            if i == len(metrics) - 1:
                ax.set_xlabel(SYMBOL.get(kind, x), fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3, which="both", lw=0.4)
    if hue is not None:
        axes[0][-1].legend(fontsize=6.5, loc="best")
    rest = [n for n in plan.varied if n not in (x, hue, panel)]
    fig.suptitle(f"{plan.name}\n" + textwrap.fill(
        "median and 10-90 % band over " + (", ".join("seeds" if n == "rep" else n for n in rest)
                                           if rest else "runs with the same values"), 100),
        fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _groups(plan: CampaignPlan, df: pd.DataFrame) -> list[str]:
    """Columns that define a group for distributions and the medians table."""
    mode = _mode_column(plan, df)
    grid = [n for n in plan.varied if plan.sources.get(n) == "grid"
            and parameter_kind(plan, n) != "seed"]
    if grid:
        return grid
    return [mode] if mode else []


def _group_items(df: pd.DataFrame, cols: list[str]
                 ) -> list[tuple[list[str], pd.DataFrame]]:
    """(the group's values, formatted; its rows), in the order of first appearance."""
    if not cols:
        return [(["all runs"], df)]
    out = []
    for key, part in df.groupby(cols, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        out.append(([_fmt(v) for v in key], part))
    return out


def _at_most(plan: CampaignPlan, df: pd.DataFrame, most: int
             ) -> tuple[list[str], list[tuple[list[str], pd.DataFrame]]]:
    """The grouping columns and groups of the runs; grouped by the mode column alone (or
    not at all) when the full grouping gives more than ``most`` groups."""
    cols = _groups(plan, df)
    items = _group_items(df, cols)
    if len(items) > most:
        mode = _mode_column(plan, df)
        cols = [mode] if mode else []
        items = _group_items(df, cols)
    return cols, items


def _plot_distributions(plan: CampaignPlan, df: pd.DataFrame, path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cols, items = _at_most(plan, df, MAX_GROUPS)
    metrics = ["aircraft_spread_m", "cross_track_rms_max_m", "aircraft_settle_time_s",
               "theta_spread_m", "events_total"]
    fig, axes = plt.subplots(len(metrics), 1, figsize=(max(8.0, 0.7 * len(items) + 2), 9.5),
                             squeeze=False, constrained_layout=True)
    for i, m in enumerate(metrics):
        ax = axes[i][0]
        data = [np.asarray(p[m], float)[np.isfinite(np.asarray(p[m], float))] for _, p in items]
        if not any(len(d) for d in data):
            ax.set_visible(False)
            continue
        ax.boxplot([d if len(d) else [np.nan] for d in data], whis=(10, 90), showfliers=True,
                   flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(items) + 1), [", ".join(k) for k, _ in items], rotation=30,
                      ha="right", fontsize=7)
        ax.set_ylabel(LABELS[m], fontsize=8)
        _set_yscale(ax, m, np.concatenate([d for d in data if len(d)]))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, lw=0.4)
    rest = [("seeds" if n == "rep" else n) for n in plan.varied if n not in cols]
    over = ", ".join(rest) if rest else "runs"
    by = ", ".join(cols) if cols else "all runs"
    fig.suptitle(f"{plan.name}: distribution by {by}\n"
                 + textwrap.fill(f"over {over}", 90)
                 + "\n(line: median; box: quartiles; whiskers: 10-90 %)", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_bands(plan: CampaignPlan, df: pd.DataFrame, out: Path, path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cols, items = _at_most(plan, df, MAX_LINES)
    panels = [("aircraft_spread_m", "aircraft spread [m]", "log"),
              ("theta_spread_m", "θ spread [m]", "log"),
              ("cross_track_abs_max_m", "worst |cross-track| [m]", "linear")]
    series = []
    for label, part in items:
        runs = []
        for key in part["key"]:
            run = _read_bands(out / "runs" / key / "bands.csv")
            if run is not None:
                runs.append(run)
        if runs:
            series.append((label, runs))
    if not series:
        return None
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 8), squeeze=False,
                             constrained_layout=True, sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, runs) in enumerate(series):
        t = max((r["t_s"] for r in runs), key=len)
        c = colors[k % len(colors)]
        for row, (name, _, _) in enumerate(panels):
            ys = np.array([np.interp(t, r["t_s"], r[name], right=np.nan) for r in runs
                           if name in r])
            if not len(ys):
                continue
            with np.errstate(all="ignore"):
                med = np.nanmedian(ys, axis=0)
                lo, hi = np.nanquantile(ys, 0.1, axis=0), np.nanquantile(ys, 0.9, axis=0)
            ax = axes[row][0]
            ax.plot(t, med, color=c, lw=1.2, label=f"{', '.join(label)} ({len(runs)} runs)")
            ax.fill_between(t, lo, hi, color=c, alpha=0.15, lw=0)
    for row, (_, ylabel, scale) in enumerate(panels):
        axes[row][0].set_yscale(scale)
        axes[row][0].set_ylabel(ylabel, fontsize=8)
    axes[-1][0].set_xlabel("t [s]", fontsize=8)
    axes[0][0].legend(fontsize=6.5, loc="best")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3, lw=0.4)
        ax.tick_params(labelsize=7)
    by = ", ".join(cols) if cols else "all runs"
    fig.suptitle(f"{plan.name}\nmedian and 10-90 % band over the runs of each group ({by})",
                 fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _read_bands(path: Path) -> dict[str, Any] | None:
    """A run's bands.csv as {column: array}; None when absent, unreadable or empty."""
    import numpy as np

    try:
        with open(path) as fh:
            header = fh.readline().strip().split(",")
        a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError):  # absent or unreadable: the run has no bands
        return None
    if not a.size or a.shape[1] != len(header) or "t_s" not in header:
        return None
    return {h: a[:, k] for k, h in enumerate(header)}


def draw_report(plan: CampaignPlan, out: str | Path, df: pd.DataFrame) -> list[Path]:
    """Draw the plots of ``out/report`` and write its README.md; returns the files."""
    out = Path(out)
    rep = out / "report"
    rep.mkdir(parents=True, exist_ok=True)
    for old in rep.glob("*.png"):  # a plot of a parameter no longer varied must not linger
        old.unlink()
    ok = df[df["status"] == RunStatus.COMPLETED.value]
    written: list[Path] = []
    if not ok.empty:
        panel = _mode_column(plan, ok)
        xs = [n for n in plan.varied if parameter_kind(plan, n) not in ("seed", "mode")]
        kinds = {n: parameter_kind(plan, n) for n in xs}
        by_kind = {k: n for n, k in kinds.items() if k != "other"}
        for x in xs:
            k = kinds[x]
            if ok[x].nunique() < 2:
                continue
            metrics = {"beta": ["events_total", "aircraft_spread_m"],
                       "mu": ["events_total", "aircraft_spread_m"],
                       "loss": ["aircraft_spread_m", "cross_track_rms_max_m"],
                       "turbulence": ["aircraft_spread_m", "cross_track_rms_max_m"]}.get(
                k, ["events_total", "aircraft_spread_m", "cross_track_rms_max_m"])
            hue = by_kind.get(PARTNER.get(k, ""))
            if hue is not None and ok[hue].nunique() > MAX_LINES:
                hue = None
            name = (f"{'_'.join(SHORT[m] for m in metrics)}_vs_{k}.png" if k != "other"
                    else f"metrics_vs_{_slug(x)}.png")
            written.append(_plot_vs(plan, ok, x, metrics, hue, panel, rep / name))
        p = _plot_distributions(plan, ok, rep / "distributions.png")
        if p:
            written.append(p)
        p = _plot_bands(plan, ok, out, rep / "bands_over_time.png")
        if p:
            written.append(p)
    written.append(write_readme(plan, out, df, [p.name for p in written]))
    return written


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def write_readme(plan: CampaignPlan, out: Path, df: pd.DataFrame, plots: list[str]) -> Path:
    spec = plan.campaign.spec
    counts = df["status"].value_counts().to_dict()
    lines = [f"# Campaign `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    models = ", ".join(sorted({r.model for r in plan.runs}))
    lines += [f"- base mission: `{plan.campaign.mission_path.name}`; model: {models}",
              f"- runs: {len(df)} — " + ", ".join(f"{counts.get(s.value, 0)} {s.value}"
                                                  for s in RunStatus),
              "- table: `results.parquet` (and `results.csv`), one row per run"]
    if plan.duplicates:
        lines.append(f"- {plan.duplicates} duplicate run(s) dropped (same parameters as another)")
    lines += ["", "## What varies", ""]
    for n in plan.varied:
        src = plan.sources.get(n, "")
        if n in plan.levels:
            vals = ", ".join(_fmt(v) for v in plan.levels[n])
        elif n == "rep":
            vals = f"{spec.repetitions.count} repetitions (mission seeds)"
        else:
            d = spec.random.parameters[n] if spec.random else None
            vals = f"{spec.random.samples} draws: " + (
                d.model_dump_json(exclude_none=True) if d else "")
        lines.append(f"- `{n}` ({src}): {vals}")
    ok = df[df["status"] == RunStatus.COMPLETED.value]
    cols = _groups(plan, ok) if not ok.empty else []
    metrics = ["converged", "aircraft_spread_m", "aircraft_settle_time_s",
               "along_track_rms_max_m", "cross_track_rms_max_m", "theta_spread_m",
               "events_total", "events_max", "messages_sent_total"]
    if not ok.empty:
        lines += ["", "## Medians per group", "",
                  "Median over the completed runs of each group (seeds, draws"
                  + (" and parameters not shown" if cols else "") + "); converged: runs "
                  "whose aircraft settled in the mission's bands; aircraft spread (truth) "
                  "as median [10 %, 90 %].", ""]
        header = [*(cols or ["group"]), "runs", "converged", "aircraft spread [m]",
                  "aircraft settle [s]", "along-track RMS worst [m]",
                  "cross-track RMS worst [m]", "θ spread [m]", "events (all)",
                  "events (max/aircraft)", "messages"]
        rows = []
        for key, part in _group_items(ok, cols)[:300]:
            q = {m: _quantiles(part[m]) for m in metrics if m != "converged"}
            sp = q["aircraft_spread_m"]
            conv = part["converged"].fillna(False).astype(bool)
            rows.append([*key, str(len(part)), f"{int(conv.sum())}/{len(part)}",
                         f"{_fmt(sp[0])} [{_fmt(sp[1])}, {_fmt(sp[2])}]",
                         _fmt(q["aircraft_settle_time_s"][0]),
                         _fmt(q["along_track_rms_max_m"][0]),
                         _fmt(q["cross_track_rms_max_m"][0]), _fmt(q["theta_spread_m"][0]),
                         _fmt(q["events_total"][0]), _fmt(q["events_max"][0]),
                         _fmt(q["messages_sent_total"][0])])
        lines.append(_md_table(header, rows))
    if plots:
        lines += ["", "## Plots", ""]
        lines += [f"![{p}]({p})" for p in plots]
    bad = df[df["status"].isin(["failed", "error"])]
    if not bad.empty:
        lines += ["", "## Runs that did not complete", ""]
        rows = []
        for _, r in bad.head(50).iterrows():
            params = ", ".join(f"{n}={_fmt(r[n])}" for n in plan.varied)
            rows.append([f"`{r['key']}`", r["status"], params,
                         str(r["reason"]).replace("|", "\\|").replace("\n", " ")[:200]])
        lines.append(_md_table(["run", "status", "parameters", "reason"], rows))
        if len(bad) > 50:
            lines.append(f"\n… and {len(bad) - 50} more (see results.parquet)")
    lines += ["", "Columns of the table: " + ", ".join(f"`{k}`" for k in FIGURES) + ".", ""]
    p = out / "report" / "README.md"
    p.write_text("\n".join(lines))
    return p
