"""The dynamic-pressure-limit comparison (CR-4568 Appendix C, issue 13): ``compare --q-max Q``.

Runs, through the FMUs and the SSP archives like every other row of the comparison:

* the closed loop of the orders :data:`QLIMIT_ORDERS` on ``closed_loop_qmax.ssp``
  with ``guidance.q_max_lbf_ft2 = vehicle.q_max_lbf_ft2 = Q``;
* the open loop ``open_loop_qmax.ssp`` with ``openloop.q_max_lbf_ft2 = Q``: the
  OpenLoop FMU solves the q-limited optimum at initialization
  (:func:`fmus.openloop.constrained.solve_q_limited`) and plays it back into the
  vehicle FMU, so the "constrained shooting" row is that optimum re-flown by the
  plant (RK4, alpha the step mean);

and the unconstrained shooting open loop of the main comparison. The table
(:func:`qlimit_table`, pure) reads every number from the runs' own
``summary.json`` (``max_q_lbf_ft2``, ``max_q_time_s``, ``q_limit_lbf_ft2``,
final time and weight, terminal errors); the gap is to the constrained
shooting row. :func:`q_figure` plots q(t) of every run against the limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from orchestrator.comparison import tables as tb
from orchestrator.comparison.runs import PLANT, RunSpec, _num

#: Guidance orders flown under the limit.
QLIMIT_ORDERS: tuple[str, ...] = ("zeroth", "first", "first_pulse")
#: Run key prefix of the q-limited runs (kept apart from the report's tables).
PREFIX = "qmax_"
#: Scenario stems (ssp/*.ssd) of the q-limited closed and open loops.
CLOSED_LOOP_QMAX = "closed_loop_qmax"
OPEN_LOOP_QMAX = "open_loop_qmax"
#: Row key of the constrained optimum played back, and of the unconstrained one (the main comparison's run).
CONSTRAINED = "constrained_shooting"
UNCONSTRAINED = "shooting"
LABELS: Mapping[str, str] = {"zeroth": "zeroth order", "first": "first order", "first_pulse": "first pulse",
                             CONSTRAINED: "constrained shooting", UNCONSTRAINED: "unconstrained shooting"}
#: Rows in table order.
ROWS: tuple[str, ...] = QLIMIT_ORDERS + (CONSTRAINED, UNCONSTRAINED)


def qlimit_specs(q_max_lbf_ft2: float, archives: Mapping[str, Path], runs_dir: Path,
                 steps_stage1: Optional[int] = None, steps_stage2: Optional[int] = None,
                 orders: Sequence[str] = QLIMIT_ORDERS) -> tuple[list[RunSpec], list[str]]:
    """The q-limited runs (method keys ``qmax_<order>``, ``qmax_constrained_shooting``) and skip notes.

    Parameters
    ----------
    q_max_lbf_ft2 : float
        The limit, lbf/ft^2 (> 0); set on the guidance or open-loop command and on the vehicle.
    archives : mapping scenario stem -> .ssp
        From :func:`orchestrator.comparison.runs.prepare_scenarios`.
    runs_dir : Path
        Runs go into ``runs_dir/qmax/<row key>/``.
    """
    q = float(q_max_lbf_ft2)
    if not (math.isfinite(q) and q > 0.0):
        raise ValueError(f"q_max_lbf_ft2 = {q_max_lbf_ft2!r}: expected a finite number > 0 (lbf/ft^2)")
    specs, notes = [], []
    closed, opened = archives.get(CLOSED_LOOP_QMAX), archives.get(OPEN_LOOP_QMAX)
    base = Path(runs_dir) / "qmax"
    for order in orders:
        if closed is None:
            notes.append(f"q-limited order {order!r} not run: no {CLOSED_LOOP_QMAX}.ssp")
            continue
        specs.append(RunSpec(PREFIX + order, closed, base / order,
                             {"guidance": {"order": order, "q_max_lbf_ft2": q}, PLANT: {"q_max_lbf_ft2": q}},
                             steps_stage1, steps_stage2))
    if opened is None:
        notes.append(f"constrained shooting not run: no {OPEN_LOOP_QMAX}.ssp")
    else:
        specs.append(RunSpec(PREFIX + CONSTRAINED, opened, base / CONSTRAINED,
                             {"openloop": {"q_max_lbf_ft2": q}, PLANT: {"q_max_lbf_ft2": q}},
                             steps_stage1, steps_stage2))
    return specs, notes


@dataclass(frozen=True)
class QLimitRow:
    """One row of the q-limit table, from a run's summary.json (units in the names)."""

    key: str
    t_f_s: float
    weight_f_lb: float
    max_q_lbf_ft2: float
    max_q_time_s: float
    q_limit_lbf_ft2: float
    h_err_ft: float
    V_err_ft_s: float
    gamma_err_deg: float
    status: str
    run_dir: str = ""


def row_from_summary(key: str, summary: Mapping[str, Any], run_dir: str = "") -> QLimitRow:
    """The table row of one run (every number from its summary.json)."""
    err = summary.get("terminal_error") or {}
    st = summary.get("status", "missing")
    return QLimitRow(key, _num(summary.get("final_time_s")), _num(summary.get("final_weight_lb")),
                     _num(summary.get("max_q_lbf_ft2")), _num(summary.get("max_q_time_s")),
                     _num(summary.get("q_limit_lbf_ft2")), _num(err.get("h_ft")), _num(err.get("V_ft_s")),
                     _num(err.get("gamma_deg")), st if st == "ok" else f"{st}: {summary.get('message', '')}",
                     run_dir)


def qlimit_table(rows: Sequence[QLimitRow], q_max_lbf_ft2: float) -> tb.Table:
    """The q-limit table: t_f, final weight, gap to the constrained optimum, peak q and its time, errors.

    Rows in :data:`ROWS` order (those present); the gap needs the ``constrained_shooting`` row.
    """
    by = {r.key: r for r in rows}
    ref = by.get(CONSTRAINED)
    out = []
    for key in [k for k in ROWS if k in by] + [k for k in by if k not in ROWS]:
        r = by[key]
        gap = tb.gap_to_reference(r.weight_f_lb, ref.weight_f_lb) if ref is not None else (math.nan, math.nan)
        ratio = r.max_q_lbf_ft2 / q_max_lbf_ft2
        out.append((LABELS.get(key, key), r.t_f_s, r.weight_f_lb, gap[0], gap[1], r.max_q_lbf_ft2, ratio,
                    r.max_q_time_s, r.h_err_ft, r.V_err_ft_s, r.gamma_err_deg, r.status))
    headers = ("method", "t_f [s]", "weight_f [lb]", "gap to constrained optimum [lb]",
               "gap to constrained optimum [%]", "peak q [lbf/ft2]", "peak q / q_max", "t of peak q [s]",
               "h err [ft]", "V err [ft/s]", "gamma err [deg]", "status")
    formats = ("s", ".3f", ",.1f", "+,.1f", "+.3f", ".1f", ".4f", ".2f", ".3f", ".4f", ".5f", "s")
    notes = (f"q_max = {q_max_lbf_ft2:g} lbf/ft^2 (CR-4568 Appendix C). Every row is a co-simulation through the "
             "FMUs: the closed loops with the limit set on the guidance; the constrained shooting row is the "
             "q-limited optimum (interior-point shooting, fmus/openloop/constrained.py) played back open loop "
             "through the vehicle FMU; the unconstrained shooting row is the main comparison's open loop "
             "(it violates the limit).",
             "Peak q is the plant's q_lbf_ft2 over the communication points (summary.json max_q_lbf_ft2); "
             "errors are achieved minus target at engine cut-off (velocity errors are zero: cut-off on velocity).",)
    return tb.Table("table_qlimit", f"Dynamic-pressure limit q <= {q_max_lbf_ft2:g} lbf/ft^2 (Appendix C): "
                    "closed loops and optima", headers, tuple(out), formats, notes)


def q_traces(runs: Mapping[str, Any], t_max_s: float = 200.0) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(label, t_s, q_lbf_ft2) of every run (RunData by row key) up to ``t_max_s``."""
    curves = []
    for key in [k for k in ROWS if k in runs] + [k for k in runs if k not in ROWS]:
        run = runs[key]
        q = run.column("q_lbf_ft2", PLANT)
        if q is None or q.size == 0:
            continue
        t = run.time_s
        k = t <= t_max_s
        curves.append((LABELS.get(key, key), t[k], q[k]))
    return curves


def q_figure(runs: Mapping[str, Any], q_max_lbf_ft2: float, out_dir: Path, t_max_s: float = 200.0):
    """PNG ``fig_qlimit_q_vs_limit.png``: q(t) of every run against the limit; a FigureFile."""
    from orchestrator.comparison import figures as fg

    curves = q_traces(runs, t_max_s)
    if curves:
        t0 = min(float(c[1][0]) for c in curves)
        curves.append((f"limit {q_max_lbf_ft2:g} lbf/ft^2", np.array([t0, t_max_s]),
                       np.array([q_max_lbf_ft2, q_max_lbf_ft2])))
    title = f"Dynamic pressure against the limit q_max = {q_max_lbf_ft2:g} lbf/ft^2 (Appendix C)"
    path = fg.plot_panels(Path(out_dir) / "fig_qlimit_q_vs_limit.png", title,
                          [(fg.QUANTITIES["q_lbf_ft2"], curves)])
    return fg.FigureFile("q-limit", path, title, tuple(c[0] for c in curves))
