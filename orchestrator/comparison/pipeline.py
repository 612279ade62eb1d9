"""The report's comparison (``python -m orchestrator compare``): Tables 7.1, 7.2, 8.1, 8.2, figures, report.md.

What it does, in order:

1. builds what is missing (:func:`orchestrator.build.build_all`) and packs the
   scenarios ``ssp/closed_loop.ssd`` and ``ssp/open_loop.ssd`` into ``.ssp``
   archives with those FMUs (:func:`orchestrator.ssp.pack_ssp`);
2. runs, through the FMUs and the SSP archives with the master
   (:func:`orchestrator.master.run_gauss_seidel`, exactly what
   ``python -m orchestrator run`` does), the closed loop of every guidance
   order (``guidance.order`` overridden) and the open loop (the shooting
   optimum played back), each into ``DIR/runs/<method>/`` (CSV of every
   communication point + summary.json);
3. solves the shooting problem once more, in-process and cold, to time it
   (Table 7.2) and to get its costates (Table 8.1), and evaluates the
   open-loop first-order multipliers of chapters 5 and 8 at t0 = 35 s and at
   staging (Table 8.1, Figs. 8.2-8.3);
4. writes the tables (Markdown + CSV), the figures (PNG), ``report.md`` and
   ``summary.json`` into DIR, and prints Table 7.1.

With ``--q-max Q`` it also flies the orders zeroth, first and first_pulse under
the dynamic-pressure limit Q and plays back the q-limited optimum
(:mod:`orchestrator.comparison.qlimit`, into ``DIR/runs/qmax/``), and writes
``table_qlimit.md/.csv`` and ``fig_qlimit_q_vs_limit.png`` (a few minutes more:
the q-limited guidance updates are slower).

The runs are independent: with ``--jobs 2`` (default on 2 or more cores) they
go to two worker processes. Every number in the tables is read back from the
run's own ``summary.json`` (the master's), so a table row equals the single
``run`` of the same scenario.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from orchestrator.comparison import qlimit as ql
from orchestrator.comparison import tables as tb
from orchestrator.comparison.case import scenario_case, solve_shooting_timed
from orchestrator.comparison.multipliers import open_loop_multipliers
from orchestrator.comparison.orders import CHAPTER_8_ORDERS, ORDERS, REPORT_ORDERS
from orchestrator.comparison.rundata import GUIDANCE, RunData, end_game, load_run, method_result, run_traces
from orchestrator.ssp.resolve import default_build_dir
from orchestrator.comparison.runs import (CLOSED_LOOP_SSD, OPEN_LOOP_SSD, REPO_ROOT, Progress, RunSpec, _default_jobs, _num,
                                         prepare_scenarios, run_all)


#: Columns of Tables 7.1 and 7.2 printed to the terminal (the files have them all).
TERMINAL_7_1 = ("method", "t_f [s]", "t_f report [s]", "weight_f [lb]", "weight_f report [lb]", "gamma err [deg]",
                "h err [ft]", "gap to shooting [lb]", "gap to shooting [%]", "report gap [lb]", "report gap [%]")


TERMINAL_QLIMIT = ("method", "t_f [s]", "weight_f [lb]", "gap to constrained optimum [lb]",
                   "gap to constrained optimum [%]", "peak q [lbf/ft2]", "t of peak q [s]", "h err [ft]",
                   "gamma err [deg]")


TERMINAL_7_2 = ("method", "compute time [s]", "per update [ms]", "ratio to shooting", "report CPU [s]",
                "report ratio")


@dataclass
class CompareResult:
    """Everything the comparison produced (also in ``DIR/summary.json``)."""

    out_dir: Path
    methods: dict = field(default_factory=dict)        # method -> MethodResult
    runs: dict = field(default_factory=dict)           # method -> RunData
    shooting_solve: dict = field(default_factory=dict)
    multipliers: list = field(default_factory=list)    # MultiplierResult
    profiles: dict = field(default_factory=dict)       # figure number -> {method: trace}
    tables: dict = field(default_factory=dict)         # name -> Table
    figures: list = field(default_factory=list)        # FigureFile
    notes: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    available_orders: tuple = ()
    status: str = "ok"
    q_max_lbf_ft2: Optional[float] = None
    qlimit_runs: dict = field(default_factory=dict)    # row key -> RunData (compare --q-max)

    def summary(self) -> dict:
        """JSON-able summary: every number of the tables, the runs, the timings."""
        return {
            "status": self.status,
            "methods": {m: asdict(r) for m, r in self.methods.items()},
            "shooting_solve": {k: v for k, v in self.shooting_solve.items() if k != "result"},
            "multipliers": [asdict(m) for m in self.multipliers],
            "tables": {n: {"title": t.title, "rows": t.as_records(), "notes": list(t.notes)}
                       for n, t in self.tables.items()},
            "figures": [{"number": f.number, "file": f.path.name, "title": f.title, "curves": list(f.curves)}
                        for f in self.figures],
            "available_orders": list(self.available_orders),
            "timings": self.timings, "notes": self.notes,
            "runs": {m: str(r.run_dir) for m, r in self.runs.items()},
            "q_max_lbf_ft2": self.q_max_lbf_ft2,
            "qlimit_runs": {m: str(r.run_dir) for m, r in self.qlimit_runs.items()},
        }


def guidance_orders() -> tuple[str, ...]:
    """The orders the guidance offers: the keys of the registry :data:`fmus.guidance.law.ORDERS`.

    The Guidance FMU ships this same ``fmus`` package and builds its
    :class:`~fmus.guidance.law.GuidanceLaw` from its ``order`` parameter, so
    these are the orders its ``order`` parameter accepts.
    """
    return tuple(ORDERS)


def compare(out_dir: Path, *, orders: Sequence[str] = REPORT_ORDERS, include_shooting: bool = True,
            steps_stage1: Optional[int] = None, steps_stage2: Optional[int] = None,
            build_dir: Optional[Path] = None, jobs: Optional[int] = None, multipliers: bool = True,
            figures: bool = True, progress: Progress = print,
            q_max_lbf_ft2: Optional[float] = None) -> CompareResult:
    """Run the whole comparison and write it into ``out_dir`` (see the module docstring).

    Parameters
    ----------
    out_dir : Path
        Destination (tables, figures, report.md, summary.json, runs/).
    orders : sequence of str
        Guidance orders to run in closed loop.
    include_shooting : bool
        Run the open loop (shooting optimum played back) and time the shooting solve.
    steps_stage1, steps_stage2 : int, optional
        Communication steps per stage (default: the scenarios', 400 each).
    build_dir : Path, optional
        FMUs and .ssp archives (default :func:`orchestrator.ssp.default_build_dir`).
    jobs : int, optional
        Worker processes for the runs (default: min(2, cores)).
    multipliers : bool
        Compute Table 8.1 (open-loop multipliers) and Figs. 8.2-8.3.
    figures : bool
        Write the PNG figures.
    progress : callable
        Receives one line per event.
    q_max_lbf_ft2 : float, optional
        Also run the dynamic-pressure-limit comparison with this limit, lbf/ft^2
        (:mod:`orchestrator.comparison.qlimit`).

    Returns
    -------
    CompareResult
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    build_dir = Path(build_dir) if build_dir is not None else default_build_dir()
    jobs = _default_jobs() if jobs is None else int(jobs)
    cr = CompareResult(out_dir)
    progress(f"compare: building FMUs and packing scenarios into {build_dir}")
    archives, skipped = prepare_scenarios(build_dir, progress)
    cr.notes.extend(skipped)
    closed_ssp, open_ssp = archives.get(CLOSED_LOOP_SSD.stem), archives.get(OPEN_LOOP_SSD.stem)
    cr.timings["prepare_s"] = time.perf_counter() - t_start
    cr.available_orders = guidance_orders()
    specs = []
    runs_dir = out_dir / "runs"
    for order in orders:
        if closed_ssp is None:
            cr.notes.append(f"guidance order {order!r} not run: no {CLOSED_LOOP_SSD.stem}.ssp")
            continue
        if order not in cr.available_orders:
            cr.notes.append(f"guidance order {order!r} is not offered by the guidance FMU "
                            f"({', '.join(cr.available_orders)}); not run")
            continue
        specs.append(RunSpec(order, closed_ssp, runs_dir / order, {GUIDANCE: {"order": order}},
                             steps_stage1, steps_stage2))
    if include_shooting and open_ssp is None:
        cr.notes.append(f"shooting open loop not run: no {OPEN_LOOP_SSD.stem}.ssp")
    elif include_shooting:
        specs.append(RunSpec("shooting", open_ssp, runs_dir / "shooting", {}, steps_stage1, steps_stage2))
    if q_max_lbf_ft2 is not None:
        cr.q_max_lbf_ft2 = float(q_max_lbf_ft2)
        q_specs, q_notes = ql.qlimit_specs(cr.q_max_lbf_ft2, archives, runs_dir, steps_stage1, steps_stage2)
        specs += q_specs
        cr.notes.extend(q_notes)
    case = scenario_case()
    if include_shooting:
        # Alone, before the runs, so that its time (Table 7.2) is not shared with the workers.
        progress(f"[{time.perf_counter() - t_start:6.1f} s] shooting solve (cold, in-process) ...")
        try:
            cr.shooting_solve = solve_shooting_timed(case.shooting_problem())
        except Exception as exc:  # noqa: BLE001 -- reported in the tables
            cr.shooting_solve = {"status": "failed", "message": f"{type(exc).__name__}: {exc}",
                                 "wall_time_s": math.nan}
        ss = cr.shooting_solve
        progress(f"[{time.perf_counter() - t_start:6.1f} s] shooting solve {ss['status']}: "
                 f"t_f = {_num(ss.get('t_f_s')):.3f} s, {ss.get('iterations')} iterations, "
                 f"{_num(ss.get('wall_time_s')):.2f} s")
    progress(f"compare: {len(specs)} runs ({', '.join(s.method for s in specs)}) on {min(jobs, len(specs))} "
             "worker process(es)")
    slow_first = sorted(specs, key=lambda sp: (not sp.method.startswith(ql.PREFIX),  # slowest first; stable
                                               sp.method not in CHAPTER_8_ORDERS))
    summaries, walls = run_all(slow_first, jobs, progress, t_start)
    cr.timings["runs_wall_s"] = dict(walls)
    for spec in specs:
        try:
            run = load_run(spec.out_dir, spec.method)
        except (FileNotFoundError, json.JSONDecodeError):
            s = summaries.get(spec.method, {"status": "failed", "message": "no summary.json"})
            run = RunData(spec.method, spec.out_dir, s, ("time [s]",), np.zeros((0, 1)))
        if spec.method.startswith(ql.PREFIX):
            cr.qlimit_runs[spec.method[len(ql.PREFIX):]] = run
            continue
        cr.runs[spec.method] = run
        ct = _num(cr.shooting_solve.get("wall_time_s")) if spec.method == "shooting" else None
        cr.methods[spec.method] = method_result(run, ct)
    for m, run in cr.runs.items():
        eg = end_game(run) if m != "shooting" else None
        if eg is not None:
            cr.timings.setdefault("end_game", {})[m] = eg
            if abs(eg["alpha_deg"] - eg["previous_alpha_deg"]) > 20.0:
                cr.notes.append(f"End game of {tb.LABELS.get(m, m)}: the last guidance update (t = {eg['t_s']:.4f} s, "
                                f"predicted time-to-go {eg['time_to_go_s']:.4f} s) commanded alpha = "
                                f"{eg['alpha_deg']:.1f} deg after {eg['previous_alpha_deg']:.1f} deg; the plant flies "
                                "it until V reaches V_f inside that step (the guidance's end-game hold, parameter "
                                "freeze_time_to_go_s, did not cover that update).")
    if multipliers:
        t0 = time.perf_counter()
        progress(f"[{time.perf_counter() - t_start:6.1f} s] Table 8.1: open-loop multipliers (chapters 5, 6, 8)")
        mres, profiles, mnotes = open_loop_multipliers(case, cr.shooting_solve.get("result"))
        cr.multipliers, cr.profiles = mres, profiles
        cr.notes.extend(mnotes)
        cr.timings["multipliers_s"] = time.perf_counter() - t0
        progress(f"[{time.perf_counter() - t_start:6.1f} s] Table 8.1 done ({time.perf_counter() - t0:.1f} s)")
    write_outputs(cr, figures=figures, progress=progress)
    cr.timings["total_s"] = time.perf_counter() - t_start
    failed = [m for m, r in cr.methods.items() if r.status != "ok"]
    failed += [f"{ql.PREFIX}{m}" for m, r in cr.qlimit_runs.items() if r.summary.get("status") != "ok"]
    cr.status = "ok" if not failed else "failed: " + ", ".join(failed)
    _write_summary(cr)
    progress(f"[{cr.timings['total_s']:6.1f} s] compare: done, results in {out_dir}")
    return cr


def _write_summary(cr: CompareResult) -> Path:
    from orchestrator.master.recorder import write_summary

    return write_summary(cr.out_dir / "summary.json", cr.summary())


def build_tables(cr: CompareResult) -> dict[str, tb.Table]:
    """Tables 7.1, 7.2, 8.1, 8.2 from what the comparison holds."""
    methods = list(cr.methods.values())
    seven = [r for r in methods if r.method not in CHAPTER_8_ORDERS]
    out = {"table_7_1": tb.table_7_1(seven), "table_7_2": tb.table_7_2(seven)}
    out["table_8_1"] = tb.table_8_1(cr.multipliers)
    eight = [r for r in methods if r.method in ("first", "first_pulse", "shooting") + CHAPTER_8_ORDERS]
    out["table_8_2"] = tb.table_8_2(eight, cr.available_orders)
    if cr.q_max_lbf_ft2 is not None:
        q_runs = dict(cr.qlimit_runs)
        if ql.UNCONSTRAINED in cr.runs:
            q_runs[ql.UNCONSTRAINED] = cr.runs[ql.UNCONSTRAINED]
        out["table_qlimit"] = ql.qlimit_table([ql.row_from_summary(k, r.summary, str(r.run_dir))
                                               for k, r in q_runs.items()], cr.q_max_lbf_ft2)
    return out


def write_outputs(cr: CompareResult, *, figures: bool = True, progress: Progress = print) -> None:
    """Tables (md + csv), figures (png) and report.md into ``cr.out_dir``; prints Table 7.1."""
    from orchestrator.comparison import figures as fg
    from orchestrator.comparison import report

    cr.tables = build_tables(cr)
    for t in cr.tables.values():
        tb.write_table(t, cr.out_dir)
    progress("")
    progress(cr.tables["table_7_1"].select(TERMINAL_7_1).to_text())
    progress(cr.tables["table_7_2"].select(TERMINAL_7_2).to_text())
    if "table_qlimit" in cr.tables:
        progress(cr.tables["table_qlimit"].select(TERMINAL_QLIMIT).to_text())
    if figures:
        t0 = time.perf_counter()
        traces = {m: run_traces(r) for m, r in cr.runs.items()}
        labels = dict(tb.LABELS)
        seven = {m: t for m, t in traces.items() if m not in CHAPTER_8_ORDERS}
        cr.figures = fg.closed_loop_figures(seven, cr.out_dir, labels, fg.CHAPTER_7_FIGURES)
        eight = {m: traces[m] for m in ("first_ch8", "first_pulse_ch8", "first", "first_pulse", "shooting")
                 if m in traces}
        labels8 = dict(labels, first="HJB first (closed loop)", first_pulse="HJB pulse (closed loop)",
                       first_ch8="new first (closed loop)", first_pulse_ch8="new pulse (closed loop)")
        cr.figures += fg.closed_loop_figures(eight, cr.out_dir, labels8, fg.CHAPTER_8_CLOSED_LOOP_FIGURES)
        for number, title, t0_key in (("8.2", "Open-loop multipliers at staging conditions", "stage"),
                                      ("8.3", "Open-loop multipliers at first-stage initial conditions", "35")):
            prof = cr.profiles.get(number, {})
            points = {m.method: {"P_V": m.P_V, "P_gamma": m.P_gamma} for m in cr.multipliers
                      if (m.method.startswith("hjb") or (m.method.startswith("ch8") and m.method not in prof))
                      and (abs(m.t0_s - 35.0) < 1e-9) == (t0_key == "35")}
            t0v = next((m.t0_s for m in cr.multipliers if (abs(m.t0_s - 35.0) < 1e-9) == (t0_key == "35")), None)
            cr.figures.append(fg.multiplier_profile_figure(number, title, prof, cr.out_dir, labels, points, t0v))
        if cr.q_max_lbf_ft2 is not None:
            q_runs = dict(cr.qlimit_runs)
            if ql.UNCONSTRAINED in cr.runs:
                q_runs[ql.UNCONSTRAINED] = cr.runs[ql.UNCONSTRAINED]
            cr.figures.append(ql.q_figure(q_runs, cr.q_max_lbf_ft2, cr.out_dir))
        cr.timings["figures_s"] = time.perf_counter() - t0
        progress(f"  {len(cr.figures)} figures written ({cr.timings['figures_s']:.1f} s)")
    text = report.render_report(tables=cr.tables, figures=cr.figures, methods=cr.methods, notes=cr.notes,
                                shooting_solve={k: v for k, v in cr.shooting_solve.items() if k != "result"},
                                timings=cr.timings)
    report.write_report(cr.out_dir / "report.md", text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m orchestrator compare``."""
    parser.add_argument("--out", type=Path, default=Path("results/compare"),
                        help="output folder (default: results/compare)")
    parser.add_argument("--orders", default=",".join(REPORT_ORDERS),
                        help="guidance orders to run, comma-separated (default: all: %(default)s)")
    parser.add_argument("--no-shooting", action="store_true", help="skip the open loop and the shooting solve")
    parser.add_argument("--steps-per-stage", type=int, default=None,
                        help="communication steps per stage (default: the scenarios', 400)")
    parser.add_argument("--build-dir", type=Path, default=None, help="FMUs and .ssp archives (default: <repo>/build in a checkout, else ./build)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes for the runs (default: min(2, cores))")
    parser.add_argument("--no-multipliers", action="store_true", help="skip Table 8.1 and Figs. 8.2-8.3")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--q-max", type=float, default=None, metavar="Q",
                        help="also fly zeroth, first, first_pulse and the constrained optimum under the "
                             "dynamic-pressure limit Q lbf/ft^2 (Appendix C; table_qlimit, a few minutes more)")


def main(args: argparse.Namespace) -> int:
    """Run the comparison; exit code 0 if every run completed, 1 otherwise, 2 on a usage error."""
    orders = [o.strip() for o in str(args.orders).split(",") if o.strip()]
    bad = [o for o in orders if o not in REPORT_ORDERS]
    if bad:
        print(f"error: unknown order(s) {', '.join(bad)}; expected some of {', '.join(REPORT_ORDERS)}", file=sys.stderr)
        return 2
    if args.steps_per_stage is not None and args.steps_per_stage < 1:
        print(f"error: --steps-per-stage = {args.steps_per_stage}: expected >= 1", file=sys.stderr)
        return 2
    if args.q_max is not None and not (math.isfinite(args.q_max) and args.q_max > 0.0):
        print(f"error: --q-max = {args.q_max!r}: expected a dynamic-pressure limit > 0 lbf/ft^2", file=sys.stderr)
        return 2
    try:
        cr = compare(args.out, orders=orders, include_shooting=not args.no_shooting,
                     steps_stage1=args.steps_per_stage, steps_stage2=args.steps_per_stage,
                     build_dir=args.build_dir, jobs=args.jobs, multipliers=not args.no_multipliers,
                     figures=not args.no_figures, progress=lambda line: print(line, flush=True),
                     q_max_lbf_ft2=args.q_max)
    except Exception as exc:  # noqa: BLE001 -- one line, no traceback, like the other subcommands
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    if cr.status != "ok":
        print(f"error: {cr.status}", file=sys.stderr)
        return 1
    return 0
