"""``report.md`` of the comparison: the tables, the figures, and what differs from the report and why.

:func:`deviation_notes` derives the numbers it quotes from the vehicle model
(:mod:`fmus.vehicle.model`, the single source of truth), not from copies;
:func:`observations` compares our ordering and gaps with the report's.
:func:`render_report` is pure (text out); :func:`write_report` writes it.
"""
from __future__ import annotations

import datetime as _dt
import math
import platform
from pathlib import Path
from typing import Any, Mapping, Sequence

from fmus.guidance.law import DEFAULT_FREEZE_TIME_TO_GO_S
from orchestrator.comparison import tables as tb


def staging_weights_lb(data=None, t0_s: float = 35.0, weight0_lb: float = 3021107.44) -> tuple[float, float]:
    """Weight just before and just after staging, lb, from the chapter 7 initial weight (model.mass_slug)."""
    from fmus.vehicle import model

    data = data or model.VehicleData()
    m0 = model.mass_from_weight_slug(weight0_lb, data)
    before = model.weight_lb(model.mass_slug(data.t_stage_s - 1e-9, t0_s, m0, data), data)
    after = model.weight_lb(model.mass_slug(data.t_stage_s, t0_s, m0, data), data)
    return float(before), float(after)


def deviation_notes(data=None) -> list[str]:
    """What our setup does differently from (or in addition to) the report, and why (ERRATA.md items)."""
    from fmus.vehicle import model

    data = data or model.VehicleData()
    before, after = staging_weights_lb(data)
    return [
        "**Initial state (ERRATA 1).** The report's text swaps h0 and V0; we start at h0 = 9,406 ft, "
        "V0 = 660 ft/s, gamma0 = 58 deg, weight 3,021,107.44 lb, t0 = 35 s.",
        f"**Weight after staging (ERRATA 2).** Our staging drop of {data.staging_drop_weight_lb:,.0f} lb "
        f"(Table 3.1) from {before:,.1f} lb (the chapter 7 weight at 35 s minus {data.t_stage_s - 35.0:.2f} s of "
        f"the 10-engine flow, {data.weight_flow_lb_s(1):,.2f} lb/s) gives {after:,.1f} lb after staging, against "
        "the report's 1,205,010 lb (section 3.4 rounds the weight before staging to 1,421,890 lb; its text's "
        "1,250,010 lb is a digit transposition).",
        f"**Reference area (ERRATA 3).** S is not given in the report; we assume S = {data.s_ref_ft2:g} ft^2 "
        "(two 30-ft bodies side by side). It moves the final time by ~0.3 s between plausible values "
        "(S = 1188 ft^2 gives 369.29 s), so the absolute times and weights are only as good as this guess; "
        "the gaps between methods are much less sensitive.",
        f"**Units of Table 8.1 (ERRATA 4).** Its multipliers are P_x = sigma T_vac,2 x dt_f/dx with "
        f"sigma T_vac,2 = {data.mass_flow_slug_s(2):.2f} slug/s; P_gamma per radian. Our guidance and "
        "shooting costates are minimum-time costates (H(t_f) = -1) and are scaled by that factor for Table 8.1 only.",
        "**Aerodynamics (ERRATA 5).** The stage-2 model (alpha in degrees) is used for the whole flight, as in "
        "the report's chapter 7 and section 8.7; the stage-1 tables are not in the report.",
        f"**Staging (ERRATA 7).** Fixed at t = {data.t_stage_s} s from lift-off; costates continuous there.",
        "**Zeroth-order altitude error (ERRATA 8).** The text says +40 ft, Table 7.1 says 35 ft; we compare with the table.",
        "**Engine cut-off** is on velocity, located inside the step (DESIGN.md): every row has V_f exactly, up to "
        "the root finder's tolerance; final time and weight are read at that instant.",
        "**Integration.** The plant is RK4 with alpha held over each communication step, 400 steps per stage as "
        "in the report (stage-2 steps re-sized from the guidance's predicted cut-off time). The shooting "
        "solution is integrated with DOP853 (the report: an 8th-order Runge-Kutta); its row in Table 7.1 is that "
        "optimum played back through the same RK4 plant (the step mean of the optimal alpha held per step), so "
        "its terminal errors show the playback's discretisation, not the optimum's.",
        "**Guidance near cut-off** (ERRATA.md, what the report leaves open). The guidance re-solves at every "
        "step of the 400-step schedule; only an update with less than "
        f"{DEFAULT_FREEZE_TIME_TO_GO_S:g} s predicted to go (an extra step when the plant has not yet reached "
        "V_f at the planned last step) holds the last solution, where the boundary-value problem is nearly "
        "singular (guidance parameter `freeze_time_to_go_s`).",
        "**Compute times (Table 7.2)** are measured on this machine in this run (wall time; two runs share the "
        "two cores when `--jobs 2`), against IBM 3090 CPU seconds in the report: compare the ratios, not the "
        "seconds.",
    ]


def observations(methods: Mapping[str, tb.MethodResult]) -> list[str]:
    """Automatic remarks: ordering of the final weights and gaps to shooting, ours against the report's."""
    out: list[str] = []
    rep = {r.method: r for r in tb.REPORT_TABLE_7_1}
    common = [m for m in ("zeroth", "first", "first_pulse", "shooting")
              if m in methods and math.isfinite(methods[m].weight_f_lb)]
    if len(common) >= 2:
        ours = sorted(common, key=lambda m: methods[m].weight_f_lb)
        theirs = sorted(common, key=lambda m: rep[m].weight_f_lb)
        same = ours == theirs
        out.append("Ordering by final weight (lightest first): ours " + " < ".join(tb.LABELS[m] for m in ours)
                   + ("; the same as the report's." if same else
                      "; the report's " + " < ".join(tb.LABELS[m] for m in theirs) + "."))
    shoot = methods.get("shooting")
    if shoot is not None and math.isfinite(shoot.weight_f_lb):
        for m in ("zeroth", "first", "first_pulse", "first_pulse_body"):
            r = methods.get(m)
            if r is None or not math.isfinite(r.weight_f_lb):
                continue
            gap, pct = tb.gap_to_reference(r.weight_f_lb, shoot.weight_f_lb)
            p = rep.get(m)
            txt = f"{tb.LABELS[m]}: {gap:+,.0f} lb ({pct:+.3f} %) from shooting"
            if p is not None:
                pg, pp = tb.gap_to_reference(p.weight_f_lb, rep["shooting"].weight_f_lb)
                txt += f"; report {pg:+,.0f} lb ({pp:+.3f} %)"
            out.append(txt + ".")
        pr = rep["shooting"]
        out.append(f"Shooting optimum: ours t_f = {shoot.t_f_s:.2f} s, {shoot.weight_f_lb:,.0f} lb; report "
                   f"{pr.t_f_s:.2f} s, {pr.weight_f_lb:,.0f} lb (difference {shoot.t_f_s - pr.t_f_s:+.2f} s, "
                   f"{shoot.weight_f_lb - pr.weight_f_lb:+,.0f} lb).")
    for m, r in methods.items():
        if r.status != "ok":
            out.append(f"Run {tb.LABELS.get(m, m)} did not complete: {r.status}")
    return out


def render_report(*, tables: Mapping[str, tb.Table], figures: Sequence[Any], methods: Mapping[str, tb.MethodResult],
                  notes: Sequence[str] = (), shooting_solve: Mapping[str, Any] | None = None,
                  command: str = "python -m orchestrator compare", timings: Mapping[str, Any] | None = None,
                  data=None) -> str:
    """The Markdown text of report.md.

    Parameters
    ----------
    tables : mapping name -> Table
        ``table_7_1``, ``table_7_2``, ``table_8_1``, ``table_8_2`` (any present).
    figures : sequence of FigureFile
        Embedded by file name (report.md sits next to them).
    methods : mapping method -> MethodResult
    notes : sequence of str
        Run notes (missing orders, failures).
    shooting_solve : mapping, optional
        The in-process shooting solve record (status, iterations, nfev, residual norm, wall time).
    """
    lines = ["# NASA CR-4568 comparison: approximate optimal guidance vs. shooting", "",
             f"Produced by `{command}` on {_dt.datetime.now().isoformat(timespec='seconds')} "
             f"({platform.platform()}, Python {platform.python_version()}). Every number below is read back from "
             "the runs' own `summary.json` files in `runs/` (closed loops through the Vehicle and Guidance FMUs, "
             "the open loop through the Vehicle and OpenLoop FMUs, all from the SSP archives) and from "
             "`summary.json` in this folder.", ""]
    if timings:
        tot = timings.get("total_s")
        if tot is not None:
            lines += [f"Total wall time of the comparison: {tot:.1f} s.", ""]
    lines += ["## Table 7.1", "", tables["table_7_1"].to_markdown() if "table_7_1" in tables else "(not produced)", ""]
    obs = observations(methods)
    if obs:
        lines += [f"- {o}" for o in obs] + [""]
    if "table_7_2" in tables:
        lines += ["## Table 7.2", "", tables["table_7_2"].to_markdown(), ""]
    if shooting_solve:
        lines += [f"Shooting solve (cold, in-process): status {shooting_solve.get('status')}, "
                  f"{shooting_solve.get('iterations')} Newton iterations, {shooting_solve.get('nfev')} right-hand-side "
                  f"evaluations, residual norm {_fmt(shooting_solve.get('residual_norm'), '.2e')}, "
                  f"{_fmt(shooting_solve.get('wall_time_s'), '.2f')} s; {shooting_solve.get('message', '')}", ""]
    for name, head in (("table_8_1", "Table 8.1"), ("table_8_2", "Table 8.2"),
                       ("table_qlimit", "Dynamic-pressure limit (Appendix C)")):
        if name in tables:
            lines += [f"## {head}", "", tables[name].to_markdown(), ""]
    if figures:
        lines += ["## Figures", ""]
        for f in figures:
            lines += [f"### Fig. {f.number}: {f.title}", "", f"![Fig. {f.number}]({Path(f.path).name})", "",
                      ("Curves: " + ", ".join(f.curves) + ".") if f.curves else "No data for this figure.", ""]
    lines += ["## What differs from the report, and why", ""]
    lines += [f"- {n}" for n in deviation_notes(data)] + [""]
    if notes:
        lines += ["## Notes of this run", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)


def _fmt(x: Any, spec: str) -> str:
    try:
        return format(float(x), spec)
    except (TypeError, ValueError):
        return "-"


def write_report(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` (folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path
