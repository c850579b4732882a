"""The ``cpf`` command.

    cpf check MISSION.yaml                       validate; print every problem or exit 0
    cpf simulate [MISSION.yaml] --out DIR        the whole team in one process (no sockets)
         [--model unicycle|jsbsim] [--coordination periodic|event|self]
         [--duration S] [--seed N] [--set KEY=VALUE ...]
    cpf report DIR                               (re)draw the plots of a run folder
    cpf campaign CAMPAIGN.yaml --out DIR         a sweep / Monte Carlo on Dask (resumable)
         [--scheduler ADDRESS] [--workers N]
    cpf sitl [MISSION.yaml] --out DIR            the multi-process SITL over MAVLink/UDP
         [--duration S] [--seed N] [--realtime] [--model ...] [--clock autopilot|unix]
         [--set KEY=VALUE ...] [--autopilot arduplane --arduplane PATH]
    cpf vehicle MISSION.yaml [--aircraft ID ...] autopilot stand-ins on their UDP ports
         [--model unicycle|jsbsim] [--lockstep|--realtime]
    cpf companion --mission MISSION.yaml --aircraft ID --autopilot URL
         [--clock autopilot|unix]                one aircraft's guidance (drop-in use)

Exit codes: 0 success; 1 the run ended early or did not fly (crash, stall, a child died,
interrupted, no clock: the summary names the reason); 2 bad input (a mission file, an
argument, an output folder, a port in use: one line on stderr names it; a mission file
with several problems lists them all).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cpf_guidance import argtypes as T
from cpf_guidance.errors import InputError
from cpf_guidance.mission import ConfigError, default_mission_path, load_mission
from cpf_guidance.outdir import check_writable_folder, prepare_run_folder
from cpf_guidance.runtime import log_to_stderr

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the option, what is wrong), exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _mission_overrides(args: argparse.Namespace) -> list[str]:
    sets = list(getattr(args, "set", None) or [])
    if getattr(args, "coordination", None):
        sets.append(f"coordination.mode={args.coordination}")
    if getattr(args, "duration", None) is not None:
        sets.append(f"session.duration_s={args.duration}")
    if getattr(args, "seed", None) is not None:
        sets.append(f"seed={args.seed}")
    if getattr(args, "clock", None):
        sets.append(f"session.clock={args.clock}")
    return sets


def load_for(args: argparse.Namespace):
    path = Path(args.mission) if args.mission else default_mission_path()
    return load_mission(path, _mission_overrides(args))


def check_model(mission, model: str) -> None:
    """The vehicle model fits the mission's airframes (JSBSim needs an airframe with a JSBSim
    model, and a rate that is a whole multiple of the guidance rate); InputError if not."""
    if model != "jsbsim":
        return
    from cpf_guidance.mission import airframe_spec
    from cpf_guidance.mission.airframes import available_airframes, load_airframe

    without: dict[str, list[int]] = {}
    for a in mission.aircraft:
        if not airframe_spec(mission, a.id).has_jsbsim:
            without.setdefault(a.airframe, []).append(a.id)
    if without:
        which = "; ".join(f"{name!r} (aircraft {', '.join(map(str, ids))})"
                          for name, ids in without.items())
        usable = [n for n in available_airframes() if load_airframe(n).has_jsbsim]
        raise InputError(f"--model jsbsim: airframe {which} has no JSBSim model; use --model "
                         f"unicycle, or give the aircraft an airframe with one "
                         f"({', '.join(usable)})")
    rate, guidance = mission.model.jsbsim.rate_hz, mission.guidance.rate_hz
    ratio = rate / guidance
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise InputError(f"--model jsbsim: model.jsbsim.rate_hz ({rate:g}) must be a whole "
                         f"multiple of guidance.rate_hz ({guidance:g})")


def cmd_check(args: argparse.Namespace) -> int:
    m = load_mission(args.mission, list(args.set or []))
    from cpf_guidance.mission import mission_graph
    g = mission_graph(m)
    print(f"{args.mission}: ok — {len(m.aircraft)} aircraft, path {m.path.type}, "
          f"coordination {m.coordination.mode}/{m.coordination.protocol}, "
          f"λ2 = {g.algebraic_connectivity():.3f}, {m.session.duration_s:g} s")
    return EXIT_OK


def _num(x: object, spec: str) -> str:
    """A summary number formatted, or 'n/a' (a NaN is stored as null in summary.json)."""
    return format(x, spec) if isinstance(x, (int, float)) else "n/a"


def _m(x: object, spec: str) -> str:
    """A length in metres formatted (whole metres from a kilometre on), or 'n/a'."""
    if not isinstance(x, (int, float)):
        return "n/a"
    if abs(x) >= 1000:
        spec = ("+" if "+" in spec else "") + ".0f"
    return f"{format(x, spec)} m"


def _print_summary(s: dict) -> None:
    """The one-line verdict, then the aircraft's figures first, the virtual targets' after."""
    f = s["formation"]
    failures = s.get("convergence_failures") or []
    verdict = ("" if "converged" not in s else "; converged" if s["converged"] else
               "; did NOT converge: " + "; ".join(x["why"] for x in failures))
    print(f"{s['mission']} [{s['model']}, {s['transport']}, {s['coordination']}]: "
          f"{s['outcome']}{' — ' + s['reason'] if s['reason'] else ''}{verdict}")
    a_settle = f.get("aircraft_settle_time_s")  # .get: a run folder older than the field
    th_settle = f.get("theta_settle_time_s")
    print(f"  aircraft spread {_m(f.get('aircraft_spread_m'), '.4g')} "
          + (f"(settled at {a_settle:.1f} s" if a_settle is not None else "(not settled")
          + f", p95 after {_m(f.get('aircraft_spread_p95_m'), '.3g')}; "
          f"band {f['settle_band_m']:g} m); virtual targets' θ spread "
          f"{_m(f.get('theta_spread_m'), '.4g')}, "
          + (f"settled at {th_settle:.1f} s" if th_settle is not None else "not settled"))
    print(f"  {s['duration_s']:.1f} s simulated in {s['wall_s']:.2f} s "
          f"({_num(s['real_time_factor'], '.1f')}× real time)")
    sess = s.get("session")
    if isinstance(sess, dict) and sess.get("loop_wall_s"):
        print(f"  lockstep loop {sess['loop_wall_s']:.2f} s "
              f"({_num(sess['loop_real_time_factor'], '.1f')}× real time; the rest is process "
              f"start-up and the run folder)" if sess.get("lockstep") else
              f"  real-time loop {sess['loop_wall_s']:.2f} s")
    for a in s["aircraft"]:
        print(f"  aircraft {a['id']}: along-track {_m(a.get('along_track_error_m'), '+.3g')} "
              f"(RMS {_m(a.get('along_track_rms_m'), '.3g')}), cross-track RMS "
              f"{_m(a['cross_track_rms_m'], '.3g')}; {a['events']} events / "
              f"{s['periodic_equivalent_updates']} periodic, {a['messages_sent']} sent, "
              f"{a['messages_rejected']} rejected")


def _finish(args: argparse.Namespace, summary: dict) -> int:
    """The end of a run command: its summary printed (unless --quiet), and its exit code."""
    if not args.quiet:
        _print_summary(summary)
        print(f"  run folder: {args.out}")
    from cpf_guidance.results import RunOutcome
    return EXIT_OK if RunOutcome.of(summary) is RunOutcome.COMPLETED else EXIT_RUN_FAILED


def cmd_simulate(args: argparse.Namespace) -> int:
    from cpf_guidance.runtime import StopSignals
    from cpf_guidance.session.inprocess import run_inprocess
    # Ctrl-C / SIGTERM from here on: the run ends at a frame boundary, its folder written
    # (installed before the folder is made, so that its existence says so)
    signals = StopSignals()
    try:
        mission = load_for(args)
        check_model(mission, args.model or mission.model.default)
        out = prepare_run_folder(args.out)
        summary, _ = run_inprocess(mission, args.model, out, plots=not args.no_plots,
                                   progress=sys.stderr.isatty() and not args.quiet,
                                   road=args.road, stop=lambda: signals.stopped)
    finally:
        signals.restore()
    return _finish(args, summary)


def _load_session_mission(args: argparse.Namespace):
    """The mission of ``cpf sitl``: the file given, else the shipped default."""
    if not args.mission and not default_mission_path().exists():
        raise InputError(f"no mission given and {default_mission_path()} does not exist "
                         f"yet: pass a mission file, e.g. mission_configs/paper_fig3.yaml")
    return load_for(args)


def cmd_sitl(args: argparse.Namespace) -> int:
    from cpf_guidance.session.sitl import SessionOptions, check_ports, run_session
    mission = _load_session_mission(args)
    if args.autopilot == "arduplane":
        return _sitl_arduplane(args, mission)
    check_model(mission, args.model or mission.model.default)
    check_ports(mission)
    out = prepare_run_folder(args.out)
    if mission.session.clock == "unix" and mission.session.standin_unix_time_s is None:
        print("cpf sitl: warning: session.clock is unix but the stand-ins have no GPS time "
              "(session.standin_unix_time_s is null): the companions will wait for a UNIX "
              "time and never fly", file=sys.stderr)
    opts = SessionOptions(mission, out, model=args.model,
                          realtime=args.realtime or not mission.session.lockstep,
                          plots=not args.no_plots,
                          progress=args.progress or (sys.stderr.isatty() and not args.quiet),
                          timeout_s=args.timeout, gcs=tuple(args.gcs or ()))
    summary = run_session(opts)
    return _finish(args, summary)


def _sitl_arduplane(args: argparse.Namespace, mission) -> int:
    """``cpf sitl --autopilot arduplane``: real ArduPlane SITL processes (session/arduplane.py)."""
    import os

    from cpf_guidance.session.arduplane import (
        ArduPlaneOptions, Physics, arduplane_problems, check_binary, run_arduplane_session,
    )
    from cpf_guidance.session.sitl import check_ports
    binary = args.arduplane or os.environ.get("CPF_ARDUPLANE")
    physics = Physics(args.physics)
    problems = [p for p in (check_binary(binary),) if p] + arduplane_problems(mission, physics)
    if args.arduplane_defaults and not Path(args.arduplane_defaults).is_file():
        problems.append(f"--arduplane-defaults {args.arduplane_defaults}: no such file")
    if problems:
        raise InputError("; ".join(problems))
    check_ports(mission)
    out = prepare_run_folder(args.out)
    opts = ArduPlaneOptions(mission, out, Path(binary), physics,
                            defaults=Path(args.arduplane_defaults) if args.arduplane_defaults
                            else None, plots=not args.no_plots,
                            progress=args.progress or (sys.stderr.isatty() and not args.quiet),
                            timeout_s=args.timeout)
    summary = run_arduplane_session(opts)
    return _finish(args, summary)


def _folder(path: str | None, option: str) -> Path | None:
    return None if path is None else check_writable_folder(path, option)


def cmd_vehicle(args: argparse.Namespace) -> int:
    from cpf_guidance.standin.process import VehicleOptions, run_vehicle
    log_to_stderr("cpf_guidance.standin.process", "cpf vehicle: ")
    mission = load_mission(args.mission, list(args.set or []))
    model = args.model or mission.model.default
    check_model(mission, model)
    opts = VehicleOptions(
        mission, model, tuple(args.aircraft or ()),
        lockstep=not args.realtime if (args.realtime or args.lockstep)
        else mission.session.lockstep,
        host=args.host, gcs=tuple(args.gcs or ()),
        log_dir=_folder(args.log_dir, "--log-dir"), tlog_dir=_folder(args.tlog_dir, "--tlog-dir"),
        report_json=args.report_json, lockstep_timeout_s=args.lockstep_timeout,
        wait_for_companions=args.wait_companions, exit_with_parent=args.exit_with_parent)
    return run_vehicle(opts)


def cmd_companion(args: argparse.Namespace) -> int:
    from cpf_guidance.companion.process import CompanionOptions, run_companion
    from cpf_guidance.companion.clock import ClockMode
    log_to_stderr("cpf_guidance.companion.process", "cpf companion: ")
    mission = load_mission(args.mission, list(args.set or []))
    if args.aircraft not in mission.ids:
        raise InputError(f"--aircraft {args.aircraft}: no aircraft with that id in "
                         f"{args.mission} (its aircraft: {', '.join(map(str, mission.ids))})")
    opts = CompanionOptions(
        mission, args.aircraft, args.autopilot, autopilot_system_id=args.autopilot_sysid,
        autopilot_component_id=args.autopilot_compid, lockstep=args.lockstep,
        coordination_bind=args.coordination_bind,
        log_dir=_folder(args.log_dir, "--log-dir"), tlog_dir=_folder(args.tlog_dir, "--tlog-dir"),
        autopilot_tlog=not args.no_autopilot_tlog, report_json=args.report_json,
        clock=ClockMode(args.clock) if args.clock else None,
        exit_with_parent=args.exit_with_parent)
    if args.wait_go and not sys.stdin.buffer.readline():
        print(f"cpf companion: aircraft {args.aircraft}: stdin closed before its go line: "
              f"not started", file=sys.stderr)
        return EXIT_RUN_FAILED
    return run_companion(opts)


def _read_run_folder(folder: Path) -> dict:
    """The summary of a run folder that ``cpf report`` can draw; InputError if it is not one."""
    from cpf_guidance.session.runfolder import read_timeseries
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    if not (folder / "summary.json").exists():
        raise InputError(f"{folder}: not a run folder (no summary.json)")
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{folder / 'summary.json'}: not a readable summary ({exc})") from None
    if not isinstance(summary, dict) or not {"mission", "formation", "aircraft"} <= set(summary):
        raise InputError(f"{folder / 'summary.json'}: not a run summary (no mission, "
                         f"formation and aircraft entries)")
    for name in ("timeseries.csv", "events.csv", "mission.yaml"):
        if not (folder / name).is_file():
            raise InputError(f"{folder}: no {name}: nothing to draw (a campaign run keeps its "
                             f"time series only with outputs.timeseries: true)")
    try:
        ts = read_timeseries(folder)
    except (OSError, UnicodeDecodeError, ValueError, StopIteration) as exc:
        raise InputError(f"{folder / 'timeseries.csv'}: not a readable time series "
                         f"({exc or 'empty file'})") from None
    if not ts:
        raise InputError(f"{folder / 'timeseries.csv'}: no rows: nothing to draw")
    load_mission(folder / "mission.yaml")  # a MissionError names what is wrong with it
    check_writable_folder(folder / "plots", "plots folder")
    return summary


def cmd_report(args: argparse.Namespace) -> int:
    from cpf_guidance.session.report import draw_plots
    folder = Path(args.folder)
    summary = _read_run_folder(folder)
    files = draw_plots(folder)
    for f in files:
        print(f)
    _print_summary(summary)
    return EXIT_OK


_OUT_HELP = ("run folder to write (created). Given again, the files of the earlier run are "
             "deleted first; a non-empty folder that is not a run folder is refused")


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """The options every command that flies a mission takes (simulate, sitl)."""
    p.add_argument("mission", nargs="?", help="mission file (default: the shipped default)")
    p.add_argument("--out", required=True, metavar="DIR", help=_OUT_HELP)
    p.add_argument("--model", choices=["unicycle", "jsbsim"],
                   help="vehicle model (default: the mission's model.default; jsbsim needs "
                        "airframes with a JSBSim model)")
    p.add_argument("--coordination", choices=["periodic", "event", "self"],
                   help="coordination mode (default: the mission's coordination.mode)")
    p.add_argument("--duration", type=T.positive_float, metavar="S",
                   help="simulated seconds (default: the mission's session.duration_s)")
    p.add_argument("--seed", type=T.seed, metavar="N",
                   help="mission seed (default: the mission's seed)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a mission field, VALUE in YAML (repeatable)")


def _add_parent_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop (writing the logs) when the process that started this one "
                        "exits: what cpf sitl asks of its children. Default: keep running, "
                        "as a process started by a person, systemd or a script should")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cpf", description=__doc__.split("\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("check", help="validate a mission file")
    c.add_argument("mission", help="mission file (YAML)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a mission field (e.g. coordination.mu_m=0.01)")
    c.set_defaults(func=cmd_check)

    s = sub.add_parser("simulate", help="run the whole team in one process")
    _add_run_options(s)
    s.add_argument("--road", choices=["direct", "autopilot"],
                   help="direct (agent ↔ vehicle) or autopilot (through the stand-in and the "
                        "companion core, as the SITL; default for jsbsim)")
    s.add_argument("--no-plots", action="store_true", help="write no plots (cpf report draws "
                   "them later)")
    s.add_argument("--quiet", action="store_true", help="print nothing on success")
    s.set_defaults(func=cmd_simulate)

    t = sub.add_parser("sitl", help="the multi-process SITL session over MAVLink/UDP")
    _add_run_options(t)
    t.add_argument("--realtime", action="store_true",
                   help="run against the wall clock (default: lockstep, as fast as possible)")
    t.add_argument("--clock", choices=["autopilot", "unix"],
                   help="the companions' time base (default: the mission's session.clock)")
    t.add_argument("--timeout", type=T.positive_float, metavar="S",
                   help="wall-time limit of the session, seconds")
    t.add_argument("--gcs", action="append", metavar="URL", type=T.gcs_url,
                   help="also stream every stand-in to this udpout URL (e.g. a GCS on "
                        "udpout:127.0.0.1:14550)")
    t.add_argument("--autopilot", choices=["standin", "arduplane"], default="standin",
                   help="the project's stand-ins (default) or real ArduPlane SITL processes")
    t.add_argument("--arduplane", metavar="PATH", help="the ArduPlane SITL binary (default: "
                   "$CPF_ARDUPLANE); built outside the project, which never ships ArduPilot")
    t.add_argument("--physics", choices=["builtin", "jsbsim"], default="jsbsim",
                   help="with --autopilot arduplane: ArduPlane's own plane model in real time "
                        "(builtin), or the mission's JSBSim airframes served to ArduPilot's JSON "
                        "backend, lockstep, faster than real time (jsbsim, the default)")
    t.add_argument("--arduplane-defaults", metavar="FILE",
                   help="with --autopilot arduplane: a parameter file of yours, read before "
                        "the project's own parameters")
    t.add_argument("--progress", action="store_true", help="progress line even if not a tty")
    t.add_argument("--no-plots", action="store_true", help="write no plots")
    t.add_argument("--quiet", action="store_true", help="print nothing on success")
    t.set_defaults(func=cmd_sitl)

    v = sub.add_parser(
        "vehicle", help="autopilot stand-ins, one MAVLink UDP port each",
        description="Autopilot stand-ins, one MAVLink UDP port each: aircraft[].link."
                    "autopilot_port of the mission, which must be set (e.g. --set "
                    "'aircraft[0].link.autopilot_port=14560'; cpf sitl picks free ports by "
                    "itself). Lockstep needs companions started with --lockstep, real time "
                    "companions without it: a mismatch is detected at the first datagram, "
                    "said on both sides, and both exit with status 2 once nothing has "
                    "cleared it for 5 s (one forged datagram ends nothing). Exit status: 0 "
                    "the run completed, 1 it ended early (vehicle.json names why), 2 bad "
                    "input or a lockstep mismatch.")
    v.add_argument("mission", help="mission file (YAML), its autopilot ports set")
    v.add_argument("--aircraft", type=T.mavlink_id, action="append", metavar="ID",
                   help="host this aircraft (repeatable; default: all)")
    v.add_argument("--model", choices=["unicycle", "jsbsim"],
                   help="vehicle model (default: the mission's model.default)")
    mode = v.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="wait for every companion's "
                      "CPF_LOCKSTEP_ACK each frame (default: the mission's session.lockstep)")
    mode.add_argument("--realtime", action="store_true", help="advance with the wall clock")
    v.add_argument("--host", default="127.0.0.1", type=T.host,
                   help="address to bind the ports on (default 127.0.0.1)")
    v.add_argument("--gcs", action="append", metavar="URL", type=T.gcs_url,
                   help="also stream to this udpout URL (repeatable)")
    v.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a mission field, VALUE in YAML (repeatable)")
    v.add_argument("--log-dir", metavar="DIR",
                   help="write truth records and vehicle.json here (created)")
    v.add_argument("--tlog-dir", metavar="DIR", help="write autopilot_<id>.tlog here (created)")
    v.add_argument("--lockstep-timeout", type=T.positive_float, default=10.0, metavar="S",
                   help="lockstep: end the run if a companion has not acknowledged a frame "
                        "within S seconds of wall time (default 10)")
    v.add_argument("--wait-companions", action="store_true",
                   help="real time: start the clock once every companion has spoken")
    _add_parent_option(v)
    v.add_argument("--report-json", action="store_true", help=argparse.SUPPRESS)
    v.add_argument("--profile", metavar="FILE", help="write cProfile statistics here")
    v.set_defaults(func=cmd_vehicle)

    c2 = sub.add_parser(
        "companion", help="one aircraft's guidance against an autopilot URL",
        description="One aircraft's guidance next to its autopilot. It runs until SIGINT or "
                    "SIGTERM (its logs written), saying on stderr when it engages, "
                    "disengages, rejoins or waits for a clock; with --log-dir its status "
                    "(companion_<id>.json) is rewritten every few seconds.")
    c2.add_argument("--mission", required=True, help="mission file (YAML)")
    c2.add_argument("--aircraft", type=T.mavlink_id, required=True, metavar="ID",
                    help="the aircraft this companion flies (its id in the mission)")
    c2.add_argument("--autopilot", required=True, metavar="URL", type=T.autopilot_url,
                    help="udpout://HOST:PORT (send to the autopilot), udpin://HOST:PORT "
                         "(listen for it), tcp://HOST:PORT or serial:///dev/ttyX:BAUD")
    c2.add_argument("--autopilot-sysid", type=T.mavlink_id, metavar="N",
                    help="the autopilot's MAVLink system id (default: the aircraft id)")
    c2.add_argument("--autopilot-compid", type=T.mavlink_id, default=1, metavar="N",
                    help="the autopilot's MAVLink component id (default 1)")
    c2.add_argument("--coordination-bind", metavar="HOST", type=T.host,
                    help="address to listen on for neighbours (default: the mission's "
                         "link.coordination_host)")
    c2.add_argument("--lockstep", action="store_true",
                    help="SITL only: acknowledge every frame (CPF_LOCKSTEP_ACK), as a "
                         "cpf vehicle --lockstep expects")
    c2.add_argument("--clock", choices=["autopilot", "unix"],
                    help="time base of the guidance and its time stamps: the autopilot's "
                         "time_boot_ms, or UNIX time from its SYSTEM_TIME (GPS time; what a "
                         "team of real aircraft needs). Default: the mission's session.clock")
    c2.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a mission field, VALUE in YAML (repeatable)")
    c2.add_argument("--log-dir", metavar="DIR",
                    help="write status records and the status/result file here (created)")
    c2.add_argument("--tlog-dir", metavar="DIR",
                    help="write coord_<id>.tlog (and the autopilot link) here (created)")
    c2.add_argument("--no-autopilot-tlog", action="store_true",
                    help="no companion_autopilot_<id>.tlog in --tlog-dir")
    _add_parent_option(c2)
    c2.add_argument("--report-json", action="store_true", help=argparse.SUPPRESS)
    # cpf sitl: imported and its mission loaded, bind nothing and send nothing until a line
    # arrives on stdin (its vehicle process is ready then); the companions start meanwhile
    c2.add_argument("--wait-go", action="store_true", help=argparse.SUPPRESS)
    c2.add_argument("--profile", metavar="FILE", help="write cProfile statistics here")
    c2.set_defaults(func=cmd_companion)

    r = sub.add_parser("report", help="(re)draw the plots of a run folder")
    r.add_argument("folder", help="a run folder (cpf simulate / sitl --out)")
    r.set_defaults(func=cmd_report)

    from cpf_guidance.campaign.cli import register as register_campaign
    register_campaign(sub)
    return p


# modules of the optional extras (pyproject.toml), by the extra that brings them
_EXTRA_OF_MODULE = {"jsbsim": "sim", "matplotlib": "sim", "pymavlink": "sim", "tqdm": "sim",
                    "dask": "campaign", "distributed": "campaign", "pandas": "campaign",
                    "pyarrow": "campaign"}


def _run(args: argparse.Namespace) -> int:
    """Run a subcommand; a missing optional dependency is bad input (exit 2, one line), named
    with the extra that installs it: the base install is the companion's."""
    try:
        return args.func(args)
    except ModuleNotFoundError as exc:
        extra = _EXTRA_OF_MODULE.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"cpf {args.command}: needs {exc.name}, which this install lacks: "
              f"pip install 'cpf-guidance[{extra}]'", file=sys.stderr)
        return EXIT_BAD_INPUT


def _run_profiled(args: argparse.Namespace) -> int:
    profile = getattr(args, "profile", None)
    if profile:  # cpf vehicle / companion --profile FILE: cProfile stats of the whole run
        import cProfile
        try:  # a file that cannot be written is said before the run, not after it
            Path(profile).open("wb").close()
        except OSError as exc:
            print(f"cpf {args.command}: --profile {profile}: cannot write it: "
                  f"{exc.strerror or exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        prof = cProfile.Profile()
        try:
            return prof.runcall(_run, args)
        finally:
            try:
                prof.dump_stats(profile)
            except OSError as exc:
                print(f"cpf {args.command}: --profile {profile}: not written: "
                      f"{exc.strerror or exc}", file=sys.stderr)
    return _run(args)


def main(argv: list[str] | None = None) -> int:
    """Run one ``cpf`` command; bad input of any kind is one message on stderr and exit 2
    (an :class:`InputError`: one line; a mission or campaign file: each of its problems)."""
    args = build_parser().parse_args(argv)
    try:
        return _run_profiled(args)
    except InputError as exc:
        print(f"cpf {args.command}: {exc}", file=sys.stderr)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
    except KeyboardInterrupt:  # before a run started (a run itself ends with its folder)
        print(f"cpf {args.command}: interrupted", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
