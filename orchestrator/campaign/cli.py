"""``python -m orchestrator campaign``: the command line of dispersion campaigns."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from orchestrator.campaign.config import DEFAULT_DISPERSIONS, STORE_NAME, CampaignConfig
from orchestrator.campaign.dispersions import load_dispersions
from orchestrator.campaign.executor import ClusterStart, run_campaign
from orchestrator.campaign.runners import OPENLOOP, default_openloop_scenario, master_overrides, resolve_runner
from orchestrator.campaign.store import StoreLock


def parse_controllers(text: str) -> tuple[tuple[str, ...], dict[str, str]]:
    """``"zeroth,openloop,mine=x.ssd"`` -> (("zeroth", "openloop", "mine"), {"mine": "x.ssd"}).

    Raises
    ------
    ValueError
        Empty or repeated labels, or labels that are not identifiers.
    """
    labels, scenario_for = [], {}
    for item in (c.strip() for c in text.split(",")):
        if not item:
            continue
        label, eq, path = item.partition("=")
        label = label.strip()
        if not label.isidentifier():
            raise ValueError(f"--controllers: {label!r} is not a valid label")
        if eq:
            if not path.strip():
                raise ValueError(f"--controllers: {item!r}: expected label=scenario")
            scenario_for[label] = path.strip()
        labels.append(label)
    if not labels or len(set(labels)) != len(labels):
        raise ValueError(f"--controllers = {text!r}: expected distinct labels")
    return tuple(labels), scenario_for


def check_controller_labels(controllers: Sequence[str], scenario_for: Mapping[str, str]) -> None:
    """Refuse, before anything is dispatched, a label that is no guidance order, ``openloop`` or LABEL=SCENARIO."""
    from fmus.guidance.law import ORDERS

    for label in controllers:
        if label != OPENLOOP and label not in scenario_for and label not in ORDERS:
            raise ValueError(f"--controllers: {label!r} is not a guidance order ({', '.join(ORDERS)}), "
                             f"{OPENLOOP!r} or LABEL=SCENARIO")


def preflight(config: CampaignConfig) -> None:
    """Read each controller's scenario and check the first draw's overrides against it, before any dispatch.

    Raises
    ------
    ValueError
        One line: a scenario cannot be read, or a dispersed parameter or a controller does not fit it.
    """
    import shutil

    from orchestrator import master, ssp
    from orchestrator.master import runtemp

    for c in config.controllers:
        spec = config.spec(0, c)
        scenario = spec["scenario"]
        if c in (spec.get("scenario_for") or {}):
            scenario = spec["scenario_for"][c]
        elif c == OPENLOOP:
            scenario = spec.get("openloop_scenario") or default_openloop_scenario(scenario)
        work = runtemp.make_temp_dir("orchestrator_preflight_")
        try:
            fmu_dirs = [Path(d) for d in spec["fmu_dirs"]] if spec.get("fmu_dirs") else None
            sc = master.load_scenario(Path(scenario), work, fmu_dirs)
            ssp.check_overrides(sc.structure, sc.model_descriptions,
                                master_overrides(spec, sc.structure, sc.model_descriptions))
            if config.common_prefix_to_s is not None:
                from orchestrator.campaign.prefix import check_dispersions

                check_dispersions(config.dispersions, sc.structure, sc.model_descriptions, config.common_prefix_to_s)
        except ssp.SSPError as exc:
            raise ValueError(f"controller {c!r}: {exc}") from None
        finally:
            shutil.rmtree(work, ignore_errors=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``campaign`` subcommand's options to ``parser``."""
    parser.add_argument("scenario", help="scenario file (.ssp or .ssd)")
    parser.add_argument("--runs", type=int, required=True, help="number of dispersion draws")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    parser.add_argument("--scheduler", default=None,
                        help="address of an existing dask scheduler (default: an embedded LocalCluster)")
    parser.add_argument("--workers", type=int, default=2,
                        help="worker processes of the embedded LocalCluster (default 2)")
    parser.add_argument("--out", type=Path, default=Path("results/campaign"), help="output folder")
    parser.add_argument("--dispersions", type=Path, default=DEFAULT_DISPERSIONS,
                        help=f"dispersion file, JSON or TOML (default {DEFAULT_DISPERSIONS.name})")
    parser.add_argument("--controllers", default="zeroth",
                        help="comma-separated controllers, each run on the same draws: guidance orders "
                             "(zeroth, first, first_pulse, ...: the scenario's controller 'order'), "
                             "'openloop' (the open-loop scenario), or LABEL=SCENARIO to run another "
                             "scenario as it is (default zeroth)")
    parser.add_argument("--openloop-scenario", type=Path, default=None,
                        help="scenario of the 'openloop' controller (default: open_loop.ssp/.ssd beside "
                             "the scenario)")
    parser.add_argument("--steps-per-stage", type=int, default=None, help="master steps per stage")
    parser.add_argument("--fmu-dir", type=Path, action="append", default=None,
                        help="where the FMUs of an .ssd are (repeatable; default ./build, then <repo>/build)")
    parser.add_argument("--keep-run-files", action="store_true",
                        help="keep each run's CSV and summary under OUT/runs/")
    parser.add_argument("--max-step-wall-time", type=float, default=None, metavar="S",
                        help="abandon a run whose doStep does not return within S s (stored as failed, timeout)")
    parser.add_argument("--common-prefix-to", type=float, default=None, metavar="T",
                        help="fly the nominal scenario to T s once per controller, save every FMU's state in "
                             "OUT/prefix/, and start every run there with its draw (the dispersions must be "
                             "tunable parameters; a resumed campaign does not fly the prefix again)")
    parser.add_argument("--no-reuse", action="store_true",
                        help="load the scenario and instantiate every FMU anew for every run (default: each "
                             "worker keeps them and resets the instances between runs; same results)")
    parser.add_argument("--runner", default="master", choices=("master", "synthetic"),
                        help="'master' (the FMUs) or 'synthetic' (a stand-in, to check a cluster)")


def main(args: argparse.Namespace) -> int:
    """Run the ``campaign`` subcommand; return 0 if every run is stored and none failed.

    Runs that missed their target are finished runs (counted per controller in the summary,
    ``verdicts``); options, the controllers, the scenarios and the store are checked before
    anything is dispatched (exit 2, one line).
    """
    from orchestrator.campaign.timing import PhaseClock

    clock = PhaseClock(startup=True)
    cluster_start = None
    try:
        if args.runs < 1:
            raise ValueError(f"--runs = {args.runs}: expected >= 1")
        if args.scheduler is None and args.workers < 1:
            raise ValueError(f"--workers = {args.workers}: expected >= 1")
        if args.seed < 0:
            raise ValueError(f"--seed = {args.seed}: expected >= 0")
        from orchestrator.master.settings import MAX_STEPS_PER_STAGE

        if args.steps_per_stage is not None and not 1 <= args.steps_per_stage <= MAX_STEPS_PER_STAGE:
            raise ValueError(f"--steps-per-stage = {args.steps_per_stage}: expected 1 to {MAX_STEPS_PER_STAGE}")
        if args.max_step_wall_time is not None and not (math.isfinite(args.max_step_wall_time)
                                                        and args.max_step_wall_time > 0):
            raise ValueError(f"--max-step-wall-time = {args.max_step_wall_time}: expected a number of seconds > 0")
        if args.common_prefix_to is not None:
            if not math.isfinite(args.common_prefix_to):
                raise ValueError(f"--common-prefix-to = {args.common_prefix_to}: expected a time in s")
            if args.runner != "master":
                raise ValueError("--common-prefix-to needs the master runner (the FMUs' saved states)")
        controllers, scenario_for = parse_controllers(args.controllers)
        if args.runner == "master":
            check_controller_labels(controllers, scenario_for)
        if Path(args.scenario).is_file() and not (Path(args.out) / STORE_NAME).exists() \
                and not StoreLock.in_use(args.out):
            # A new campaign: its workers spawn and import while this process reads the dispersions and
            # the scenarios and opens the store (a resumed one may have nothing left to run).
            cluster_start = ClusterStart(args.scheduler, args.workers)
        extra: dict[str, Any] = {}
        if scenario_for:
            extra["scenario_for"] = scenario_for
        if args.openloop_scenario:
            extra["openloop_scenario"] = str(args.openloop_scenario)
        if args.fmu_dir:
            extra["fmu_dirs"] = [str(Path(d).resolve()) for d in args.fmu_dir]
        if args.max_step_wall_time is not None:
            extra["max_step_wall_time_s"] = float(args.max_step_wall_time)
        dispersions = load_dispersions(args.dispersions)
        runner = resolve_runner(args.runner)
        config = CampaignConfig(scenario=str(args.scenario), runs=args.runs, seed=args.seed,
                                controllers=controllers, dispersions=dispersions, out_dir=args.out,
                                steps_per_stage=args.steps_per_stage, keep_run_files=args.keep_run_files,
                                extra=extra, reuse=not args.no_reuse,
                                common_prefix_to_s=args.common_prefix_to)
        from orchestrator.master import runtemp

        runtemp.sweep_dead()
        clock.mark("checks")
        if args.runner == "master":
            preflight(config)  # the scenarios and the first draw's overrides, before anything is dispatched
        clock.mark("preflight")
        result = run_campaign(config, runner, scheduler=args.scheduler, workers=args.workers, clock=clock,
                              cluster_start=cluster_start)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"campaign: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if cluster_start is not None:
            cluster_start.close()  # a check failed before the runs: the cluster started for nothing
    print(f"campaign {result.status}: {result.message}; {result.stored} new runs in "
          f"{result.wall_time_s:.1f} s ({result.runs_per_minute:.1f} runs/min on {result.workers} workers); "
          f"summary {result.summary_path}")
    mem = result.summary.get("workers_memory") or {}
    if mem:
        print("  workers' peak RSS: " + ", ".join(f"{v:.0f}" for v in mem["peak_rss_mib"].values()) + " MiB")
    for c, s in result.summary["per_controller"].items():
        w = s["final_weight_lb"]
        v = s["verdicts"]
        print(f"  {c:12s} ok {s['ok']}/{s['runs']}, target met {v['met']}, missed {v['missed']}, "
              f"final weight {w.get('mean', math.nan):.0f} +- {w.get('std', math.nan):.0f} lb")
    total_failed = sum(s["failed"] for s in result.summary["per_controller"].values())
    return 0 if result.status == "complete" and total_failed == 0 else 1


def _cli(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestrator.campaign", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return main(parser.parse_args(argv))
