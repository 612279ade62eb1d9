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

The runs are independent: with ``--jobs 2`` (default on 2 or more cores) they
go to two worker processes. Every number in the tables is read back from the
run's own ``summary.json`` (the master's), so a table row equals the single
``run`` of the same scenario.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from orchestrator import tables as tb
from orchestrator.ssp import SSP_DIR, default_build_dir

#: Repository root.
REPO_ROOT = Path(__file__).resolve().parent.parent
#: Closed-loop guidance orders of the guidance FMU (its ``order`` parameter).
ORDERS: tuple[str, ...] = ("zeroth", "first", "first_pulse", "first_pulse_body", "first_ch8", "first_pulse_ch8")
#: Orders of Table 8.2 only (chapter 8 multipliers, fmus/guidance/chapter8_law.py): not in Table 7.1 and
#: Figs. 7.4-7.11 (they coincide with first / first_pulse), in Table 8.2 and Figs. 8.4-8.6. Each update
#: costs ~10-60 times one of chapter 5, so they are started first.
CHAPTER_8_ORDERS: tuple[str, ...] = ("first_pulse_ch8", "first_ch8")
#: Scenario files (SSD, packed into .ssp archives with the built FMUs).
CLOSED_LOOP_SSD = SSP_DIR / "closed_loop.ssd"
OPEN_LOOP_SSD = SSP_DIR / "open_loop.ssd"
#: Component names in those scenarios.
PLANT, GUIDANCE, OPENLOOP = "vehicle", "guidance", "openloop"

Progress = Callable[[str], None]
#: Columns of Tables 7.1 and 7.2 printed to the terminal (the files have them all).
TERMINAL_7_1 = ("method", "t_f [s]", "t_f report [s]", "weight_f [lb]", "weight_f report [lb]", "gamma err [deg]",
                "h err [ft]", "gap to shooting [lb]", "gap to shooting [%]", "report gap [lb]", "report gap [%]")
TERMINAL_7_2 = ("method", "compute time [s]", "per update [ms]", "ratio to shooting", "report CPU [s]",
                "report ratio")


# ----------------------------------------------------------------------
# One run (executed in a worker process)

@dataclass(frozen=True)
class RunSpec:
    """One co-simulation of the comparison.

    Attributes
    ----------
    method : str
        ``zeroth``, ``first``, ``first_pulse``, ``first_pulse_body`` or ``shooting``.
    scenario : Path
        The ``.ssp`` archive (or ``.ssd``) to run.
    out_dir : Path
        The run folder (``trajectory.csv``, ``summary.json``).
    overrides : mapping component -> {variable: value}
        Applied after the scenario's parameter bindings.
    steps_stage1, steps_stage2 : int or None
        Communication steps per stage (None: the scenario's, 400 each).
    fmu_dirs : tuple of Path
        Where the FMUs of a bare ``.ssd`` are.
    """

    method: str
    scenario: Path
    out_dir: Path
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    steps_stage1: Optional[int] = None
    steps_stage2: Optional[int] = None
    fmu_dirs: tuple[Path, ...] = ()


def run_scenario(scenario: Path, out_dir: Path, *, overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
                 steps_stage1: Optional[int] = None, steps_stage2: Optional[int] = None,
                 fmu_dirs: Sequence[Path] = (), plot: bool = False) -> dict:
    """Run one scenario with the Gauss-Seidel master; return its summary (also in ``out_dir/summary.json``).

    This is what ``python -m orchestrator run`` does: read the ``.ssp``/``.ssd``
    (:func:`orchestrator.ssp.read_scenario`), then
    :func:`orchestrator.master.run_gauss_seidel`.

    Raises
    ------
    orchestrator.ssp.SSPError, orchestrator.master.MasterError
        If the run cannot start (a failure during the run is status ``failed``).
    """
    from orchestrator import master, ssp

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="compare_") as work:
        structure, mds = ssp.read_scenario(Path(scenario), Path(work), list(fmu_dirs) or None)
        settings = structure.master
        if steps_stage1 is not None:
            settings = replace(settings, steps_stage1=int(steps_stage1))
        if steps_stage2 is not None:
            settings = replace(settings, steps_stage2=int(steps_stage2))
        typed = ssp.check_overrides(structure, mds, overrides)  # as ``run --set`` does
        result = master.run_gauss_seidel(structure, mds, out_dir, settings=settings, overrides=typed, plot=plot)
    return result.summary()


def _run_spec(spec: RunSpec) -> tuple[str, dict, float]:
    """Worker entry: (method, summary, wall time s); exceptions become a failed summary."""
    t0 = time.perf_counter()
    try:
        summary = run_scenario(spec.scenario, spec.out_dir, overrides=spec.overrides,
                               steps_stage1=spec.steps_stage1, steps_stage2=spec.steps_stage2,
                               fmu_dirs=spec.fmu_dirs)
    except Exception as exc:  # noqa: BLE001 -- reported in the tables, never swallowed
        summary = {"status": "failed", "message": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc()}
    return spec.method, summary, time.perf_counter() - t0


# ----------------------------------------------------------------------
# Reading a run folder

@dataclass(frozen=True)
class RunData:
    """A recorded run: its summary and its CSV columns.

    Attributes
    ----------
    method : str
    run_dir : Path
    summary : dict
        ``summary.json``.
    header : tuple of str
        CSV column names (``time [s]``, ``component.variable [unit]``).
    data : ndarray, shape (rows, columns)
        CSV values (strings as NaN).
    """

    method: str
    run_dir: Path
    summary: Mapping[str, Any]
    header: tuple[str, ...]
    data: np.ndarray

    def find(self, variable: str, component: Optional[str] = None) -> Optional[int]:
        """Index of column ``component.variable [unit]`` (any component if None), or None."""
        for i, name in enumerate(self.header):
            base = name.rsplit(" [", 1)[0]
            comp, _, var = base.rpartition(".")
            if var == variable and (component is None or comp == component) and comp:
                return i
        return None

    def unit(self, index: int) -> str:
        """Unit of column ``index`` (the text in brackets)."""
        name = self.header[index]
        return name.rsplit(" [", 1)[1].rstrip("]") if " [" in name else ""

    @property
    def time_s(self) -> np.ndarray:
        """Communication points, s from lift-off."""
        return self.data[:, self.header.index("time [s]")]

    def column(self, variable: str, component: Optional[str] = None) -> Optional[np.ndarray]:
        """Values of a column, or None if absent."""
        i = self.find(variable, component)
        return None if i is None else self.data[:, i]


def load_run(run_dir: Path, method: str = "") -> RunData:
    """Read ``run_dir/summary.json`` and the CSV it names (or ``trajectory.csv``).

    Raises
    ------
    FileNotFoundError
        If the summary is missing.
    """
    from orchestrator.recorder import read_csv

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    csv_path = run_dir / "trajectory.csv"
    if not csv_path.is_file() and summary.get("files", {}).get("csv"):
        csv_path = Path(summary["files"]["csv"])
    if csv_path.is_file():
        header, data = read_csv(csv_path)
    else:
        header, data = ["time [s]"], np.zeros((0, 1))
    return RunData(method, run_dir, summary, tuple(header), data)


def _num(x: Any) -> float:
    """float, or NaN for None / non-numbers (summary.json writes NaN as null)."""
    try:
        return math.nan if x is None else float(x)
    except (TypeError, ValueError):
        return math.nan


def controller_update_time_s(run: RunData, component: str = GUIDANCE) -> float:
    """Sum of the controller's ``update_time_s`` output over the run, s (NaN if not recorded).

    Row k+1 holds the value computed in the step from row k (the first row is
    the value after initialisation), so rows 1.. are summed.
    """
    col = run.column("update_time_s", component)
    if col is None or col.size < 2:
        return math.nan
    vals = col[1:]
    return float(np.nansum(vals)) if np.any(np.isfinite(vals)) else math.nan


def method_result(run: RunData, compute_time_s: Optional[float] = None) -> tb.MethodResult:
    """The Table 7.1/7.2 row of one run, from its summary.json.

    Parameters
    ----------
    run : RunData
    compute_time_s : float, optional
        The method's compute time; default: the guidance's summed
        ``update_time_s`` if recorded, else the controllers' doStep time
        (``guidance_time_s`` of the summary).
    """
    s = run.summary
    err = s.get("terminal_error") or {}
    steps = s.get("steps") or {}
    n = int(sum(int(steps.get(k, 0) or 0) for k in ("stage1", "stage2", "extra")))
    if compute_time_s is None:
        compute_time_s = controller_update_time_s(run)
        if not math.isfinite(compute_time_s):
            compute_time_s = _num(s.get("guidance_time_s"))
    status = s.get("status", "missing")
    if status != "ok":
        status = f"{status}: {s.get('message', '')}"
    return tb.MethodResult(
        method=run.method, t_f_s=_num(s.get("final_time_s")), weight_f_lb=_num(s.get("final_weight_lb")),
        gamma_err_deg=_num(err.get("gamma_deg")), h_err_ft=_num(err.get("h_ft")),
        V_err_ft_s=_num(err.get("V_ft_s")), compute_time_s=float(compute_time_s),
        n_updates=n if run.method != "shooting" else 0, wall_time_s=_num(s.get("wall_time_s")),
        status=status, run_dir=str(run.run_dir), controller_dostep_s=_num(s.get("guidance_time_s")))


def end_game(run: RunData, component: str = GUIDANCE) -> Optional[dict]:
    """The controller's last command: time it was computed at (s), its alpha (deg), the predicted time-to-go (s).

    None if the run has no such columns. Row k+1 holds the command computed at t_k.
    """
    a, tf = run.column("alpha_deg", component), run.column("t_f_pred_s", component)
    if a is None or tf is None or a.size < 2:
        return None
    t = run.time_s
    return {"t_s": float(t[-2]), "alpha_deg": float(a[-1]), "time_to_go_s": float(tf[-1] - t[-2]),
            "previous_alpha_deg": float(a[-2]) if a.size > 2 else math.nan}


def _held(run: RunData, variable: str, component: Optional[str]) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """A controller output against the time it was computed at (row k+1's value belongs to t_k)."""
    col = run.column(variable, component)
    if col is None or col.size < 2:
        return None
    return run.time_s[:-1], col[1:]


def run_traces(run: RunData) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Quantities of :data:`orchestrator.figures.QUANTITIES` recorded in a run, ``key -> (t_s, values)``.

    Plant outputs are plotted at their communication points; controller
    outputs (alpha, theta_p, multipliers) at the time they were computed for.
    theta_p of a controller that does not output it is gamma + alpha (the
    thrust direction above the local horizon).
    """
    t = run.time_s
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key in ("h_ft", "V_ft_s", "gamma_deg", "q_lbf_ft2"):
        col = run.column(key, PLANT)
        if col is not None:
            out[key] = (t, col)
    ctrl = None
    for comp in (GUIDANCE, OPENLOOP):
        if run.find("alpha_deg", comp) is not None:
            ctrl = comp
            break
    if ctrl is not None:
        out["alpha_deg"] = _held(run, "alpha_deg", ctrl)
        theta = _held(run, "theta_p_deg", ctrl)
        if theta is None and "gamma_deg" in out:
            ta, a = out["alpha_deg"]
            theta = (ta, out["gamma_deg"][1][:-1] + a)
        if theta is not None:
            out["theta_p_deg"] = theta
        for lam in ("lambda_V", "lambda_gamma"):
            tr = _held(run, lam, ctrl)
            if tr is not None:
                out[lam] = tr
    return {k: v for k, v in out.items() if v is not None}


# ----------------------------------------------------------------------
# Shooting solve (Table 7.2) and open-loop multipliers (Table 8.1)

def p_scale_slug_s(data=None) -> float:
    """sigma T_vac,2: the stage-2 mass flow, slug/s (ERRATA.md item 4: P_x = this x dt_f/dx)."""
    from fmus.vehicle.model import VehicleData

    return (data or VehicleData()).mass_flow_slug_s(2)


def solve_shooting_timed(problem) -> dict:
    """Solve the shooting problem cold (default start: the zeroth-order solution); return a record.

    Returns
    -------
    dict
        ``status``, ``message``, ``t_f_s``, ``weight_f_lb``, ``lam0``,
        ``iterations``, ``nfev``, ``residual_norm``, ``wall_time_s`` and
        ``result`` (the :class:`~fmus.openloop.shooting.ShootingResult`; not JSON).
    """
    from fmus.openloop import shooting

    res = shooting.solve_shooting(problem)
    return {"status": "ok" if res.success else "failed", "message": res.message, "t_f_s": res.t_f_s,
            "weight_f_lb": res.weight_f_lb, "lam0": [float(v) for v in res.lam0],
            "iterations": res.iterations, "nfev": res.nfev, "residual_norm": res.residual_norm,
            "residuals": res.residuals, "wall_time_s": res.wall_time_s, "result": res}


# ----------------------------------------------------------------------
# The comparison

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
        }


def _default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def prepare_scenarios(build_dir: Path, progress: Progress = print) -> tuple[dict[str, Path], list[str]]:
    """Build missing/stale FMUs into ``build_dir`` and pack every ``ssp/*.ssd`` there.

    Returns
    -------
    (dict scenario stem -> .ssp archive, list of skip messages)
    """
    from orchestrator import build, ssp

    t0 = time.perf_counter()
    for script in build.present_scripts():
        r = build.build_fmu_result(script, build_dir)
        progress(f"  {'built' if r.rebuilt else 'up to date':10s} {r.fmu.name} ({r.wall_time_s:.1f} s)")
    written, skipped = ssp.pack_all(Path(build_dir), Path(build_dir), CLOSED_LOOP_SSD.parent)
    archives = {p.stem: p for p in written}
    progress(f"  packed {', '.join(p.name for p in written) or 'nothing'} ({time.perf_counter() - t0:.1f} s)")
    for line in skipped:
        progress(f"  {line}")
    return archives, skipped


def guidance_orders() -> tuple[str, ...]:
    """The orders the guidance offers: the keys of :data:`fmus.guidance.law.ORDERS`.

    The Guidance FMU ships this same ``fmus`` package and builds its
    :class:`~fmus.guidance.law.GuidanceLaw` from its ``order`` parameter, so
    these are the orders its ``order`` parameter accepts.
    """
    from fmus.guidance import law

    return tuple(law.ORDERS)


def run_all(specs: Sequence[RunSpec], jobs: int, progress: Progress, t_start: float) -> tuple[dict, dict]:
    """Run the specs with ``jobs`` worker processes (in this process if ``jobs`` is 1).

    Returns
    -------
    (summaries by method, run wall times by method, s)
    """
    summaries: dict[str, dict] = {}
    walls: dict[str, float] = {}

    def done(method: str, summary: dict, wall: float) -> None:
        summaries[method] = summary
        walls[method] = wall
        if summary.get("status") == "ok":
            what = (f"t_f = {_num(summary.get('final_time_s')):.2f} s, "
                    f"weight_f = {_num(summary.get('final_weight_lb')):,.0f} lb")
        else:
            what = f"FAILED: {summary.get('message', '')}"
        progress(f"[{time.perf_counter() - t_start:6.1f} s] run {method:17s} {what} ({wall:.1f} s)")

    if jobs <= 1 or len(specs) <= 1:
        for spec in specs:
            done(*_run_spec(spec))
        return summaries, walls
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=ctx) as pool:
        futures = {pool.submit(_run_spec, s): s.method for s in specs}
        for fut in cf.as_completed(futures):
            try:
                done(*fut.result())
            except Exception as exc:  # noqa: BLE001 -- a dead worker is a failed run, not a crash
                done(futures[fut], {"status": "failed",
                                    "message": f"worker failed: {type(exc).__name__}: {exc}"}, math.nan)
    return summaries, walls


def compare(out_dir: Path, *, orders: Sequence[str] = ORDERS, include_shooting: bool = True,
            steps_stage1: Optional[int] = None, steps_stage2: Optional[int] = None,
            build_dir: Optional[Path] = None, jobs: Optional[int] = None, multipliers: bool = True,
            figures: bool = True, progress: Progress = print) -> CompareResult:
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
    slow_first = sorted(specs, key=lambda sp: sp.method not in CHAPTER_8_ORDERS)  # stable: order kept otherwise
    summaries, walls = run_all(slow_first, jobs, progress, t_start)
    cr.timings["runs_wall_s"] = dict(walls)
    for spec in specs:
        try:
            run = load_run(spec.out_dir, spec.method)
        except (FileNotFoundError, json.JSONDecodeError):
            s = summaries.get(spec.method, {"status": "failed", "message": "no summary.json"})
            run = RunData(spec.method, spec.out_dir, s, ("time [s]",), np.zeros((0, 1)))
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
    cr.status = "ok" if not failed else "failed: " + ", ".join(failed)
    _write_summary(cr)
    progress(f"[{cr.timings['total_s']:6.1f} s] compare: done, results in {out_dir}")
    return cr


def _write_summary(cr: CompareResult) -> Path:
    from orchestrator.recorder import write_summary

    return write_summary(cr.out_dir / "summary.json", cr.summary())


def build_tables(cr: CompareResult) -> dict[str, tb.Table]:
    """Tables 7.1, 7.2, 8.1, 8.2 from what the comparison holds."""
    methods = list(cr.methods.values())
    seven = [r for r in methods if r.method not in CHAPTER_8_ORDERS]
    out = {"table_7_1": tb.table_7_1(seven), "table_7_2": tb.table_7_2(seven)}
    out["table_8_1"] = tb.table_8_1(cr.multipliers)
    eight = [r for r in methods if r.method in ("first", "first_pulse", "shooting") + CHAPTER_8_ORDERS]
    out["table_8_2"] = tb.table_8_2(eight, cr.available_orders)
    return out


def write_outputs(cr: CompareResult, *, figures: bool = True, progress: Progress = print) -> None:
    """Tables (md + csv), figures (png) and report.md into ``cr.out_dir``; prints Table 7.1."""
    from orchestrator import figures as fg
    from orchestrator import report

    cr.tables = build_tables(cr)
    for t in cr.tables.values():
        tb.write_table(t, cr.out_dir)
    progress("")
    progress(cr.tables["table_7_1"].select(TERMINAL_7_1).to_text())
    progress(cr.tables["table_7_2"].select(TERMINAL_7_2).to_text())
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
        cr.timings["figures_s"] = time.perf_counter() - t0
        progress(f"  {len(cr.figures)} figures written ({cr.timings['figures_s']:.1f} s)")
    text = report.render_report(tables=cr.tables, figures=cr.figures, methods=cr.methods, notes=cr.notes,
                                shooting_solve={k: v for k, v in cr.shooting_solve.items() if k != "result"},
                                timings=cr.timings)
    report.write_report(cr.out_dir / "report.md", text)


# ----------------------------------------------------------------------
# Open-loop multipliers (Table 8.1, Figs. 8.2-8.3)

@dataclass(frozen=True)
class Case:
    """The default scenario's case, read from the SSP parameter files (what the FMUs are given).

    Attributes
    ----------
    t0_s, h0_ft, V0_ft_s, gamma0_rad, weight0_lb : float
        Initial state (``ssp/initial_state.ssv``).
    h_f_ft, V_f_ft_s, gamma_f_rad : float
        Terminal constraints (``ssp/targets.ssv``).
    data : VehicleData
        Model defaults with ``ssp/vehicle_data.ssv`` applied.
    """

    t0_s: float
    h0_ft: float
    V0_ft_s: float
    gamma0_rad: float
    weight0_lb: float
    h_f_ft: float
    V_f_ft_s: float
    gamma_f_rad: float
    data: Any

    @property
    def m0_slug(self) -> float:
        from fmus.vehicle import model

        return float(model.mass_from_weight_slug(self.weight0_lb, self.data))

    def shooting_problem(self):
        from fmus.openloop.shooting import ShootingProblem

        return ShootingProblem(t0_s=self.t0_s, h0_ft=self.h0_ft, V0_ft_s=self.V0_ft_s, gamma0_rad=self.gamma0_rad,
                               weight0_lb=self.weight0_lb, h_f_ft=self.h_f_ft, V_f_ft_s=self.V_f_ft_s,
                               gamma_f_rad=self.gamma_f_rad, data=self.data)

    def targets(self):
        from fmus.guidance.bvp import Targets

        return Targets(self.h_f_ft, self.V_f_ft_s, self.gamma_f_rad)


#: Case parameter -> (SSV file, unit expected there).
_CASE_PARAMETERS = MappingProxyType({
    "t0_s": ("initial_state.ssv", "s"), "h0_ft": ("initial_state.ssv", "ft"),
    "V0_ft_s": ("initial_state.ssv", "ft/s"), "gamma0_deg": ("initial_state.ssv", "deg"),
    "weight0_lb": ("initial_state.ssv", "lb"), "h_f_ft": ("targets.ssv", "ft"),
    "V_f_ft_s": ("targets.ssv", "ft/s"), "gamma_f_deg": ("targets.ssv", "deg"),
})


def scenario_case(ssp_dir: Path = CLOSED_LOOP_SSD.parent) -> Case:
    """The case of the scenario files (initial state, targets, vehicle data) as numbers.

    Raises
    ------
    ValueError
        If a parameter is missing or carries another unit than its name says.
    """
    from fmus.vehicle.model import VehicleData
    from orchestrator import ssp

    values: dict[str, Any] = {}
    for f in ("initial_state.ssv", "targets.ssv", "vehicle_data.ssv"):
        params, _ = ssp.read_ssv(Path(ssp_dir) / f)
        for pv in params:
            values[pv.name] = (pv.value, pv.unit, f)
    out = {}
    for name, (f, unit) in _CASE_PARAMETERS.items():
        if name not in values:
            raise ValueError(f"{f}: parameter {name} [{unit}] missing")
        v, u, _ = values[name]
        if u not in (None, unit):
            raise ValueError(f"{f}: parameter {name} has unit {u!r}, expected {unit!r}")
        out[name] = float(v)
    fields_ = {n for n, *_ in VehicleData.field_specs()}
    data = VehicleData(**{n: v for n, (v, _, _) in values.items() if n in fields_})
    return Case(out["t0_s"], out["h0_ft"], out["V0_ft_s"], math.radians(out["gamma0_deg"]), out["weight0_lb"],
                out["h_f_ft"], out["V_f_ft_s"], math.radians(out["gamma_f_deg"]), data)


def _trace_of(t: np.ndarray, P_V: np.ndarray, P_gamma: np.ndarray) -> dict:
    return {"P_V": (t, P_V), "P_gamma": (t, P_gamma)}


def open_loop_multipliers(case: Case, shooting_result=None, n_profile: int = 200
                          ) -> tuple[list[tb.MultiplierResult], dict, list[str]]:
    """Open-loop P_V, P_gamma at t0 (35 s) and at staging for every method of Table 8.1 (ERRATA 4 units).

    * HJB first / HJB pulse (chapters 5-6): one update of
      :class:`fmus.guidance.law.GuidanceLaw` (orders ``first``, ``first_pulse``)
      from the state: its corrected multipliers at that state;
    * new first / new pulse (chapter 8): :func:`fmus.guidance.chapter8.first_order_multipliers_ch8`
      on the same zeroth-order solution (and the same pulses) the law solved;
    * shooting: the optimum's costates at t0, and at staging those of a
      shooting solve from the optimum's staging state (warm-started from the
      optimum's costates there; by the principle of optimality the two agree,
      see the notes).

    The staging state is the shooting optimum's at ``t_stage_s`` with the mass
    just after the drop.

    Returns
    -------
    (list of MultiplierResult, {"8.2": {method: trace}, "8.3": {...}}, notes)
        The traces are open-loop profiles P_V(t), P_gamma(t): the shooting
        costates and the zeroth-order multipliers along the zeroth-order paths.
    """
    from fmus.guidance.chapter8 import ZerothConstants, first_order_multipliers_ch8
    from fmus.guidance.law import GuidanceLaw
    from fmus.openloop import shooting
    from fmus.vehicle import model

    data = case.data
    k = p_scale_slug_s(data)
    notes: list[str] = []
    results: list[tb.MultiplierResult] = []
    profiles: dict[str, dict] = {"8.2": {}, "8.3": {}}
    ts = data.t_stage_s
    points = [("8.3", case.t0_s, case.h0_ft, case.V0_ft_s, case.gamma0_rad, case.m0_slug)]
    shoot_ok = shooting_result is not None and shooting_result.success
    if shoot_ok:
        hs, Vs, gs = (float(x) for x in shooting_result.states_at(ts))
        ms = float(model.mass_slug(ts, case.t0_s, case.m0_slug, data))
        points.append(("8.2", ts, hs, Vs, gs, ms))
    else:
        notes.append("Table 8.1 at staging: not computed (no converged shooting solution for the staging state)")
    for fig, t0, h0, V0, g0, m0 in points:
        stage = 1 if t0 < ts else 2
        for order, hjb, ch8 in (("first", "hjb_first", "ch8_first"), ("first_pulse", "hjb_pulse", "ch8_pulse")):
            law = GuidanceLaw(order, targets=case.targets(), data=data)
            out = law.update(t0, h0, V0, g0, m0, stage=stage)
            ok = out.status_name == "converged"
            results.append(tb.MultiplierResult(hjb, t0, k * out.lambda_V, k * out.lambda_gamma,
                                               "ok" if ok else f"{out.status_name}: {out.message}"))
            if not ok:
                results.append(tb.MultiplierResult(ch8, t0, math.nan, math.nan, f"no zeroth-order solution: {out.message}"))
                continue
            sol = out.solution
            c = ZerothConstants(t0, h0, V0, g0, m0, sol.lambda_h, sol.c_u, sol.c_w, sol.t_f_s)
            tt = np.linspace(t0, sol.t_f_s, n_profile)
            r8 = first_order_multipliers_ch8(c, data, pulses=law.strategy.last_pulses,
                                             targets=(case.h_f_ft, case.V_f_ft_s, case.gamma_f_rad),
                                             profile_times_s=tt)
            results.append(tb.MultiplierResult(ch8, t0, k * r8.lambda_V, k * r8.lambda_gamma,
                                               "ok" if r8.status == "ok" else f"{r8.status}: {r8.message}"))
            if r8.status == "ok" and r8.profile is not None:  # the open-loop first-order solution (8.30)
                pr = r8.profile
                profiles[fig][ch8] = _trace_of(pr["t_s"], k * np.asarray(pr["lambda_V"]),
                                               k * np.asarray(pr["lambda_gamma"]))
            ps = sol.evaluate(tt)
            label = "zeroth_vacuum" if order == "first" else "zeroth_pulse"
            profiles[fig][label] = _trace_of(tt, k * ps.lambda_V, k * ps.lambda_gamma)
        if shoot_ok:
            if stage == 1:
                res = shooting_result
                lam = shooting_result.lam0
            else:
                prob = replace(shooting_result.problem, t0_s=ts, h0_ft=h0, V0_ft_s=V0, gamma0_rad=g0,
                               weight0_lb=float(model.weight_lb(m0, data)))
                guess = shooting.ShootingGuess(tuple(float(v) for v in shooting_result.costates_at(ts)),
                                               float(shooting_result.t_f_s), "optimum at staging")
                res = shooting.solve_shooting(prob, guess)
                lam = res.lam0
                along = k * np.asarray(shooting_result.costates_at(ts))[1:]
                if res.success:
                    notes.append(f"Shooting from the staging state: P_V {k * lam[1]:.5f}, P_gamma {k * lam[2]:.3f}; "
                                 f"the 35-s optimum's costates there: {along[0]:.5f}, {along[1]:.3f} "
                                 f"(principle of optimality); t_f {res.t_f_s:.4f} s vs {shooting_result.t_f_s:.4f} s")
            st = "ok" if res.success else f"failed: {res.message}"
            results.append(tb.MultiplierResult("shooting", t0, k * float(lam[1]), k * float(lam[2]), st))
            if res.success:
                tt = np.linspace(t0, res.t_f_s, n_profile)
                lamt = np.asarray(res.costates_at(tt))
                profiles[fig]["shooting"] = _trace_of(tt, k * lamt[:, 1], k * lamt[:, 2])
        else:
            results.append(tb.MultiplierResult("shooting", t0, math.nan, math.nan, "no converged shooting solution"))
    notes.append("Figs. 8.2-8.3: open-loop profiles: the shooting costates, the zeroth-order multipliers along "
                 "the vacuum and the pulse paths, and the chapter 8 first-order solution lambda_0 + lambda_1 "
                 "along them (Eq. 8.30, as the report's figures); the chapter 5 values exist at t0 only "
                 "(markers).")
    return results, profiles, notes


# ----------------------------------------------------------------------
# CLI

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m orchestrator compare``."""
    parser.add_argument("--out", type=Path, default=Path("results/compare"),
                        help="output folder (default: results/compare)")
    parser.add_argument("--orders", default=",".join(ORDERS),
                        help="guidance orders to run, comma-separated (default: all: %(default)s)")
    parser.add_argument("--no-shooting", action="store_true", help="skip the open loop and the shooting solve")
    parser.add_argument("--steps-per-stage", type=int, default=None,
                        help="communication steps per stage (default: the scenarios', 400)")
    parser.add_argument("--build-dir", type=Path, default=None, help="FMUs and .ssp archives (default: <repo>/build in a checkout, else ./build)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes for the runs (default: min(2, cores))")
    parser.add_argument("--no-multipliers", action="store_true", help="skip Table 8.1 and Figs. 8.2-8.3")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def main(args: argparse.Namespace) -> int:
    """Run the comparison; exit code 0 if every run completed, 1 otherwise, 2 on a usage error."""
    orders = [o.strip() for o in str(args.orders).split(",") if o.strip()]
    bad = [o for o in orders if o not in ORDERS]
    if bad:
        print(f"error: unknown order(s) {', '.join(bad)}; expected some of {', '.join(ORDERS)}", file=sys.stderr)
        return 2
    if args.steps_per_stage is not None and args.steps_per_stage < 1:
        print(f"error: --steps-per-stage = {args.steps_per_stage}: expected >= 1", file=sys.stderr)
        return 2
    try:
        cr = compare(args.out, orders=orders, include_shooting=not args.no_shooting,
                     steps_stage1=args.steps_per_stage, steps_stage2=args.steps_per_stage,
                     build_dir=args.build_dir, jobs=args.jobs, multipliers=not args.no_multipliers,
                     figures=not args.no_figures, progress=lambda line: print(line, flush=True))
    except Exception as exc:  # noqa: BLE001 -- one line, no traceback, like the other subcommands
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    if cr.status != "ok":
        print(f"error: {cr.status}", file=sys.stderr)
        return 1
    return 0
