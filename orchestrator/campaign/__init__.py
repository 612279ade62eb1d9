"""Dispersion campaigns on dask (``python -m orchestrator campaign``).

Modules
-------
``dispersions``  the dispersion laws of a campaign (JSON/TOML), draws per run
``config``       :class:`CampaignConfig` (what runs), :class:`CampaignResult` (what happened)
``runners``      ``run_one(spec) -> summary`` in a worker: the master (:func:`master_run`) or a synthetic one
``pool``         a worker's loaded scenarios and FMU instances, reused from run to run (reset)
``prefix``       common-prefix campaigns: the nominal flight to T saved once, every run from T
``executor``     :func:`run_campaign` on a dask cluster, every finished run stored at once
``store``        :class:`RunStore`, the SQLite store of runs (resume, no duplicates)
``summary``      the campaign's summary.json and plots
``timing``       the invocation's phases (wall and CPU time), in summary.json
``worker_exit``  the plugin that ends a closed worker of the campaign's cluster at once
``cli``          the command line
"""
from orchestrator.campaign.cli import _cli, add_arguments, main, parse_controllers
from orchestrator.campaign.config import (DEFAULT_DISPERSIONS, STORE_NAME, TOLERANCES, CampaignConfig, CampaignResult,
                                         Runner)
from orchestrator.campaign.executor import execute_run, make_client, run_campaign
from orchestrator.campaign.runners import (OPENLOOP, RUNNERS, default_openloop_scenario, master_overrides, master_run,
                                           resolve_runner, synthetic_run)
from orchestrator.campaign.summary import plot_campaign, summarize

__all__ = ["CampaignConfig", "CampaignResult", "DEFAULT_DISPERSIONS", "OPENLOOP", "RUNNERS", "Runner", "STORE_NAME", "TOLERANCES",
           "_cli", "add_arguments", "default_openloop_scenario", "execute_run", "main", "make_client",
           "master_overrides", "master_run", "parse_controllers", "plot_campaign", "resolve_runner", "run_campaign",
           "summarize", "synthetic_run"]
