"""``cpf campaign CAMPAIGN.yaml --out DIR [--scheduler ADDRESS] [--workers N]``.

Validates the campaign and every run's mission (exit 2 on a bad file, naming the field), then
runs what is not done yet on Dask — a local cluster of N single-threaded worker processes
(default: one per core) or the scheduler at ADDRESS — and (re)builds DIR/results.parquet,
DIR/results.csv and DIR/report/. Re-running the same command resumes. Exit 0 when every run
completed, 1 when some failed or the campaign was interrupted, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cpf_guidance.argtypes import positive_int
from cpf_guidance.outdir import check_writable_folder, refuse_foreign_campaign_folder

__all__ = ["register", "cmd_campaign"]

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``campaign`` subcommand to the ``cpf`` parser."""
    c = subparsers.add_parser(
        "campaign", help="run a Monte Carlo / parameter sweep on Dask (resumable)",
        description=__doc__.split("\n\n")[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("campaign", help="campaign file (YAML; see docs/campaigns.md)")
    c.add_argument("--out", required=True, metavar="DIR",
                   help="campaign folder (created; resumed if it is a campaign's, with its "
                        "campaign.json; else it must be empty; must be writable; checked by "
                        "--dry-run too)")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler (e.g. tcp://10.0.0.5:8786); default: a local "
                        "cluster")
    c.add_argument("--workers", type=positive_int, metavar="N",
                   help="worker processes of the local cluster (default: the machine's cores)")
    c.add_argument("--retry-failed", action="store_true",
                   help="run again the runs whose simulation ended early (crash, stall, …)")
    c.add_argument("--dry-run", action="store_true",
                   help="validate every run, print how many there are and how many are done")
    c.add_argument("--report-only", action="store_true",
                   help="rebuild the table and the report from the run folders; run nothing")
    c.add_argument("--quiet", action="store_true", help="no progress display")
    c.set_defaults(func=cmd_campaign)
    return c


def cmd_campaign(args: argparse.Namespace) -> int:
    from cpf_guidance.campaign.execute import (
        CampaignLocked,
        dask_client,
        run_campaign,
        scan_runs,
        write_plan,
    )
    from cpf_guidance.campaign.expand import plan_campaign
    from cpf_guidance.campaign.spec import CampaignError, load_campaign

    try:
        plan = plan_campaign(load_campaign(args.campaign))
    except CampaignError as exc:
        print(exc, file=sys.stderr)
        return EXIT_BAD_INPUT
    refuse_foreign_campaign_folder(args.out, "--out")
    out = check_writable_folder(args.out, "--out", create=not args.dry_run)
    states = scan_runs(out, plan)
    done = sum(s.status.done for s in states.values())
    dup = f" ({plan.duplicates} duplicates dropped)" if plan.duplicates else ""
    print(f"{plan.name}: {len(plan.runs)} runs{dup}, {done} already done in {out}",
          file=sys.stderr)
    if args.dry_run:
        return EXIT_OK
    if args.scheduler and args.workers:
        print("note: --workers sizes the local cluster; it is ignored with --scheduler",
              file=sys.stderr)
    interrupted = False
    if not args.report_only:
        try:
            with dask_client(args.scheduler, args.workers) as client:
                res = run_campaign(plan, out, client, retry_failed=args.retry_failed,
                                   progress=not args.quiet)
        except CampaignLocked as exc:
            print(exc, file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:  # during the cluster's start or close
            res = None
            interrupted = True
        if res is not None:
            interrupted = res.interrupted
            print(f"{plan.name}: {res.submitted} submitted, {res.completed} completed, "
                  f"{res.failed} failed, {res.errors} errors, {res.skipped} skipped "
                  f"(done before) in {res.wall_s:.1f} s", file=sys.stderr)
    else:
        write_plan(out, plan)
    return _finish(plan, out, interrupted)


def _finish(plan, out: Path, interrupted: bool) -> int:
    from cpf_guidance.campaign.execute import scan_runs
    from cpf_guidance.campaign.report import draw_report
    from cpf_guidance.campaign.results import build_table, write_table

    states = scan_runs(out, plan)
    df = build_table(plan, out, states)
    pq, _ = write_table(df, out)
    files = draw_report(plan, out, df)
    counts = df["status"].value_counts().to_dict()
    print(f"table: {pq} ({len(df)} rows: " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + ")", file=sys.stderr)
    print(f"report: {out / 'report'} ({len(files) - 1} plots)", file=sys.stderr)
    if interrupted:
        print(f"interrupted: run the same command again to resume "
              f"({counts.get('pending', 0)} runs pending)", file=sys.stderr)
        return EXIT_RUN_FAILED
    bad = counts.get("failed", 0) + counts.get("error", 0) + counts.get("pending", 0)
    return EXIT_OK if bad == 0 else EXIT_RUN_FAILED
