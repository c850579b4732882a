"""Campaigns: Monte Carlo runs and parameter sweeps of missions, on Dask distributed.

- :mod:`.spec`: the campaign file (YAML → validated :class:`CampaignSpec`);
- :mod:`.expand`: the runs of a campaign, each mission validated, each with its key;
- :mod:`.execute`: one Dask task per run, the run folders, resume, progress;
- :mod:`.results`: the results table (Parquet and CSV), rebuilt from the run folders;
- :mod:`.report`: the campaign's plots and markdown summary;
- :mod:`.cli`: ``cpf campaign``.

In code::

    plan = plan_campaign(load_campaign("campaigns/paper_sweep.yaml"))
    with dask_client() as client:                 # or dask_client("tcp://host:8786")
        run_campaign(plan, "out/paper_sweep", client)
    df = build_table(plan, "out/paper_sweep")

Dask, pandas and matplotlib are imported when first used, not on import.
"""

from cpf_guidance.campaign.execute import (
                                           CampaignResult,
                                           RunState,
                                           RunStatus,
                                           dask_client,
                                           execute_run,
                                           run_campaign,
                                           scan_runs,
)
from cpf_guidance.campaign.expand import CampaignPlan, RunSpec, plan_campaign, run_key
from cpf_guidance.campaign.report import draw_report
from cpf_guidance.campaign.results import FIGURES, build_table, write_table
from cpf_guidance.campaign.spec import (
                                           CampaignError,
                                           CampaignFile,
                                           CampaignSpec,
                                           load_campaign,
                                           parse_campaign,
)

__all__ = [
    "CampaignSpec", "CampaignFile", "CampaignError", "load_campaign", "parse_campaign",
    "CampaignPlan", "RunSpec", "plan_campaign", "run_key",
    "RunStatus", "RunState", "CampaignResult", "execute_run", "run_campaign", "scan_runs",
    "dask_client", "FIGURES", "build_table", "write_table", "draw_report",
]
