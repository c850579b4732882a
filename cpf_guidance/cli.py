"""The ``cpf`` command.

    cpf check MISSION.yaml                       validate; print every problem or exit 0
    cpf simulate [MISSION.yaml] --out DIR        the whole team in one process (no sockets)
         [--model unicycle|jsbsim] [--coordination periodic|event|self]
         [--duration S] [--seed N] [--set KEY=VALUE ...]
    cpf report DIR                               (re)draw the plots of a run folder
    cpf campaign CAMPAIGN.yaml --out DIR         a sweep / Monte Carlo on Dask (resumable)
         [--scheduler ADDRESS] [--workers N]

Exit codes: 0 success; 1 the run ended early (crash, stall, a child died, interrupted: the
summary names the reason); 2 bad input (mission file, arguments).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cpf_guidance.mission import MissionError, default_mission_path, load_mission

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _mission_overrides(args: argparse.Namespace) -> list[str]:
    sets = list(getattr(args, "set", None) or [])
    if getattr(args, "coordination", None):
        sets.append(f"coordination.mode={args.coordination}")
    if getattr(args, "duration", None) is not None:
        sets.append(f"session.duration_s={args.duration}")
    if getattr(args, "seed", None) is not None:
        sets.append(f"seed={args.seed}")
    return sets


def load_for(args: argparse.Namespace):
    path = Path(args.mission) if args.mission else default_mission_path()
    return load_mission(path, _mission_overrides(args))


def cmd_check(args: argparse.Namespace) -> int:
    try:
        m = load_mission(args.mission, list(args.set or []))
    except MissionError as exc:
        print(exc, file=sys.stderr)
        return EXIT_BAD_INPUT
    from cpf_guidance.mission import mission_graph
    g = mission_graph(m)
    print(f"{args.mission}: ok — {len(m.aircraft)} aircraft, path {m.path.type}, "
          f"coordination {m.coordination.mode}/{m.coordination.protocol}, "
          f"λ2 = {g.algebraic_connectivity():.3f}, {m.session.duration_s:g} s")
    return EXIT_OK


def _num(x: object, spec: str) -> str:
    """A summary number formatted, or 'n/a' (a NaN is stored as null in summary.json)."""
    return format(x, spec) if isinstance(x, (int, float)) else "n/a"


def _print_summary(s: dict) -> None:
    f = s["formation"]
    print(f"{s['mission']} [{s['model']}, {s['transport']}, {s['coordination']}]: "
          f"{s['outcome']}{' — ' + s['reason'] if s['reason'] else ''}")
    print(f"  {s['duration_s']:.1f} s simulated in {s['wall_s']:.2f} s "
          f"({_num(s['real_time_factor'], '.1f')}× real time); final spread "
          f"{_num(f['final_spread_m'], '.4g')} m, settled at {f['settle_time_s']} s")
    for a in s["aircraft"]:
        print(f"  aircraft {a['id']}: {a['events']} events / {s['periodic_equivalent_updates']} "
              f"periodic, {a['messages_sent']} sent, {a['messages_rejected']} rejected, "
              f"cross-track RMS {_num(a['cross_track_rms_m'], '.3g')} m")


def cmd_simulate(args: argparse.Namespace) -> int:
    from cpf_guidance.simulate import run_inprocess
    try:
        mission = load_for(args)
    except MissionError as exc:
        print(exc, file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        summary, _ = run_inprocess(mission, args.model, Path(args.out), plots=not args.no_plots,
                                   progress=sys.stderr.isatty() and not args.quiet)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_RUN_FAILED
    if not args.quiet:
        _print_summary(summary)
        print(f"  run folder: {args.out}")
    return EXIT_OK if summary["outcome"] == "completed" else EXIT_RUN_FAILED


def cmd_report(args: argparse.Namespace) -> int:
    from cpf_guidance.report import draw_plots
    folder = Path(args.folder)
    if not (folder / "summary.json").exists():
        print(f"{folder}: not a run folder (no summary.json)", file=sys.stderr)
        return EXIT_BAD_INPUT
    files = draw_plots(folder)
    for f in files:
        print(f)
    summary = json.loads((folder / "summary.json").read_text())
    _print_summary(summary)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cpf", description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("check", help="validate a mission file")
    c.add_argument("mission")
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a mission field (e.g. coordination.mu_m=0.01)")
    c.set_defaults(func=cmd_check)

    s = sub.add_parser("simulate", help="run the whole team in one process")
    s.add_argument("mission", nargs="?", help="mission file (default: the shipped default)")
    s.add_argument("--out", required=True, help="run folder to write")
    s.add_argument("--model", choices=["unicycle", "jsbsim"],
                   help="vehicle model (default: the mission's model.default)")
    s.add_argument("--coordination", choices=["periodic", "event", "self"])
    s.add_argument("--duration", type=float, help="simulated seconds")
    s.add_argument("--seed", type=int)
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a mission field (repeatable)")
    s.add_argument("--no-plots", action="store_true")
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser("report", help="(re)draw the plots of a run folder")
    r.add_argument("folder")
    r.set_defaults(func=cmd_report)

    from cpf_guidance.campaign.cli import register as register_campaign
    register_campaign(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
