"""The report's comparison tables 7.1, 7.2, 8.1 and 8.2, ours beside the report's.

Pure functions: results in (:class:`MethodResult`, :class:`MultiplierResult`),
:class:`Table` out; :meth:`Table.to_markdown` and :meth:`Table.to_csv` render
them. No I/O except :func:`write_table`.

The report's published values (NASA CR-4568, Tables 7.1, 7.2, 8.1, 8.2) are
held in immutable tuples below; they are references to compare with, never
expected outputs of our code.

Units: s, lb (weight), ft, deg at the table boundary. Table 8.1's multipliers
are those of the cost P = -m_f with mass in slugs (ERRATA.md item 4):
``P_x = sigma T_vac,2 * dt_f/dx``, i.e. the minimum-time costates (normalised
by H(t_f) = -1) times the stage-2 mass flow (125.79 slug/s); P_V in
slug/(ft/s) per (s/(ft/s)) = slug s/ft, P_gamma per radian.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping, Optional, Sequence

#: Method keys, in table order; report labels (None: no row in the report).
METHODS: tuple[str, ...] = ("zeroth", "first", "first_pulse", "first_pulse_body", "shooting")
LABELS: Mapping[str, str] = MappingProxyType({
    "zeroth": "zeroth order",
    "first": "first order",
    "first_pulse": "first pulse",
    "first_pulse_body": "first pulse (body axes)",
    "shooting": "shooting",
    "ch8_first": "new first (ch. 8)",
    "ch8_pulse": "new pulse (ch. 8)",
    "hjb_first": "HJB first (ch. 5)",
    "hjb_pulse": "HJB pulse (ch. 5-6)",
    "first_ch8": "first order, ch. 8 multipliers",
    "first_pulse_ch8": "first pulse, ch. 8 multipliers",
    "zeroth_vacuum": "zeroth order, vacuum path",
    "zeroth_pulse": "zeroth order, pulse path",
})


@dataclass(frozen=True)
class ReportClosedLoopRow:
    """One row of the report's Table 7.1 / 8.2 (final time s, weight lb, errors deg / ft)."""

    method: str
    t_f_s: float
    weight_f_lb: float
    gamma_err_deg: Optional[float]
    h_err_ft: Optional[float]


#: Table 7.1 of the report (ERRATA.md item 8: the table's 35 ft, not the text's 40 ft).
REPORT_TABLE_7_1: tuple[ReportClosedLoopRow, ...] = (
    ReportClosedLoopRow("zeroth", 371.50, 322861.0, -0.24, 35.0),
    ReportClosedLoopRow("first", 369.91, 329293.0, 0.03, -0.002),
    ReportClosedLoopRow("first_pulse", 369.59, 330576.0, 0.0001, 0.0007),
    ReportClosedLoopRow("shooting", 369.57, 330678.0, None, None),
)

#: Table 7.2 of the report: CPU time of the whole trajectory on an IBM 3090, s.
REPORT_TABLE_7_2_CPU_S: tuple[tuple[str, float], ...] = (
    ("zeroth", 49.0), ("first", 304.0), ("first_pulse", 344.0), ("shooting", 426.0),
)

#: Table 8.2 of the report (closed loop; ch. 8 "new" and ch. 5 "HJB" methods).
REPORT_TABLE_8_2: tuple[ReportClosedLoopRow, ...] = (
    ReportClosedLoopRow("ch8_first", 369.91, 329295.0, 0.0026, 0.219),
    ReportClosedLoopRow("ch8_pulse", 369.59, 330578.0, 0.0014, -0.144),
    ReportClosedLoopRow("hjb_first", 369.91, 329293.0, 0.03, -0.002),
    ReportClosedLoopRow("hjb_pulse", 369.59, 330576.0, 0.0001, 0.0007),
    ReportClosedLoopRow("shooting", 369.57, 330678.0, None, None),
)


@dataclass(frozen=True)
class ReportMultiplierRow:
    """One row of the report's Table 8.1: (P_V, P_gamma) at t0 = 35 s and at 153.54 s.

    P_V in slug s/ft, P_gamma in slug/rad (ERRATA.md item 4); None: not given.
    """

    method: str
    P_V_35: Optional[float]
    P_gamma_35: Optional[float]
    P_V_stage: Optional[float]
    P_gamma_stage: Optional[float]


#: Table 8.1 of the report (open loop).
REPORT_TABLE_8_1: tuple[ReportMultiplierRow, ...] = (
    ReportMultiplierRow("ch8_first", -2.2535, -843.12, -0.8547, -908.35),
    ReportMultiplierRow("ch8_pulse", -1.3925, -153.50, None, None),
    ReportMultiplierRow("hjb_first", -2.2535, -843.12, -0.8547, -908.36),
    ReportMultiplierRow("hjb_pulse", -1.3954, -153.82, None, None),
    ReportMultiplierRow("shooting", -1.2752, -139.48, -0.8151, -860.63),
)

#: Closed-loop guidance orders -> Table 8.2 keys: chapter 5 HJB rows (orders ``first``, ``first_pulse``)
#: and chapter 8 "new" rows (orders ``first_ch8``, ``first_pulse_ch8``, fmus/guidance/chapter8_law.py).
ORDER_TO_TABLE_8_2: Mapping[str, str] = MappingProxyType({"first": "hjb_first", "first_pulse": "hjb_pulse",
                                                          "first_ch8": "ch8_first", "first_pulse_ch8": "ch8_pulse"})
#: Table 8.2 "new" rows -> the "HJB" row they must equal (section 8.7: "the results are the same").
TABLE_8_2_PAIRS: tuple[tuple[str, str], ...] = (("ch8_first", "hjb_first"), ("ch8_pulse", "hjb_pulse"))


# ----------------------------------------------------------------------
@dataclass(frozen=True)
class MethodResult:
    """One closed-loop (or open-loop playback) run, as the tables need it.

    Attributes
    ----------
    method : str
        Method key (:data:`METHODS`, or a Table 8.2 key).
    t_f_s : float
        Final time (engine cut-off) from lift-off, s.
    weight_f_lb : float
        Weight at cut-off, lb.
    gamma_err_deg, h_err_ft, V_err_ft_s : float
        Terminal errors (achieved minus target) of flight-path angle (deg),
        altitude (ft) and speed (ft/s).
    compute_time_s : float
        Compute time of the method in this run: the guidance's total update
        time over the run, or the shooting solve time, s (NaN if unknown).
    n_updates : int
        Guidance updates in the run (0 for the open loop).
    wall_time_s : float
        Wall time of the whole co-simulation, s.
    status : str
        "ok" or what went wrong.
    run_dir : str
        Folder of the run (CSV, summary.json).
    controller_dostep_s : float
        Time in the controller FMU's doStep over the run (FMI overhead
        included; the master's ``guidance_time_s``), s.
    """

    method: str
    t_f_s: float
    weight_f_lb: float
    gamma_err_deg: float
    h_err_ft: float
    V_err_ft_s: float
    compute_time_s: float = math.nan
    n_updates: int = 0
    wall_time_s: float = math.nan
    status: str = "ok"
    run_dir: str = ""
    controller_dostep_s: float = math.nan


@dataclass(frozen=True)
class MultiplierResult:
    """Open-loop first-order (or optimal) multipliers of one method at one initial time.

    P_V in slug s/ft and P_gamma in slug/rad (ERRATA.md item 4); NaN: not computed.
    """

    method: str
    t0_s: float
    P_V: float
    P_gamma: float
    status: str = "ok"


@dataclass(frozen=True)
class Table:
    """A rendered-agnostic table: title, headers (with units), rows of values, notes."""

    name: str
    title: str
    headers: tuple[str, ...]
    rows: tuple[tuple, ...]
    formats: tuple[str, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    def select(self, headers: Sequence[str]) -> "Table":
        """The same table with only the columns ``headers`` (in that order)."""
        idx = [self.headers.index(h) for h in headers]
        return Table(self.name, self.title, tuple(headers), tuple(tuple(r[i] for i in idx) for r in self.rows),
                     tuple(self.formats[i] for i in idx), self.notes)

    def formatted_rows(self) -> list[list[str]]:
        """Rows as strings ('-' for None/NaN)."""
        out = []
        for row in self.rows:
            cells = []
            for v, fmt in zip(row, self.formats):
                if v is None or (isinstance(v, float) and math.isnan(v)):
                    cells.append("-")
                elif isinstance(v, str):
                    cells.append(v)
                else:
                    cells.append(format(v, fmt))
            out.append(cells)
        return out

    def to_markdown(self) -> str:
        """GitHub-flavoured Markdown: title, table, notes."""
        lines = [f"**{self.title}**", "", "| " + " | ".join(self.headers) + " |",
                 "|" + "|".join("---" if i == 0 else "---:" for i in range(len(self.headers))) + "|"]
        for cells in self.formatted_rows():
            lines.append("| " + " | ".join(cells) + " |")
        if self.notes:
            lines.append("")
            lines.extend(f"- {n}" for n in self.notes)
        return "\n".join(lines) + "\n"

    def to_text(self) -> str:
        """Fixed-width plain text (for the terminal)."""
        cells = [list(self.headers)] + self.formatted_rows()
        widths = [max(len(r[i]) for r in cells) for i in range(len(self.headers))]
        lines = [self.title]
        for k, r in enumerate(cells):
            lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        return "\n".join(lines) + "\n"

    def to_csv(self) -> str:
        """CSV with full-precision numbers (repr), empty cells for None/NaN."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.headers)
        for row in self.rows:
            w.writerow(["" if v is None or (isinstance(v, float) and math.isnan(v))
                        else (repr(float(v)) if isinstance(v, float) else v) for v in row])
        return buf.getvalue()

    def as_records(self) -> list[dict]:
        """Rows as dicts header -> value (None for NaN), for summary.json."""
        recs = []
        for row in self.rows:
            recs.append({h: (None if isinstance(v, float) and math.isnan(v) else v)
                         for h, v in zip(self.headers, row)})
        return recs


def write_table(table: Table, out_dir: Path) -> tuple[Path, Path]:
    """Write ``<name>.md`` and ``<name>.csv`` into ``out_dir``; return both paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md, cs = out_dir / f"{table.name}.md", out_dir / f"{table.name}.csv"
    md.write_text(table.to_markdown())
    cs.write_text(table.to_csv())
    return md, cs


# ----------------------------------------------------------------------
def _by_method(results: Sequence) -> dict:
    return {r.method: r for r in results}


def _nan(x: Optional[float]) -> float:
    return math.nan if x is None else float(x)


def gap_to_reference(weight_lb: float, reference_lb: float) -> tuple[float, float]:
    """Gap (weight - reference) in lb and in % of the reference weight."""
    gap = weight_lb - reference_lb
    return gap, 100.0 * gap / reference_lb


def table_7_1(results: Sequence[MethodResult]) -> Table:
    """Table 7.1: final time, final weight, terminal errors, gap to shooting; ours and the report's.

    Parameters
    ----------
    results : sequence of MethodResult
        One per method run (any subset of :data:`METHODS`; rows follow
        :data:`METHODS` order). The gap columns need a ``shooting`` result.

    Returns
    -------
    Table
    """
    ours = _by_method(results)
    rep = {r.method: r for r in REPORT_TABLE_7_1}
    shoot = ours.get("shooting")
    rep_shoot = rep["shooting"]
    rows = []
    for m in [m for m in METHODS if m in ours] + [m for m in ours if m not in METHODS]:
        r = ours[m]
        p = rep.get(m)
        gap = gap_to_reference(r.weight_f_lb, shoot.weight_f_lb) if shoot else (math.nan, math.nan)
        pgap = gap_to_reference(p.weight_f_lb, rep_shoot.weight_f_lb) if p else (math.nan, math.nan)
        rows.append((
            LABELS.get(m, m), r.t_f_s, _nan(p.t_f_s if p else None),
            r.weight_f_lb, _nan(p.weight_f_lb if p else None),
            r.gamma_err_deg, _nan(p.gamma_err_deg if p else None),
            r.h_err_ft, _nan(p.h_err_ft if p else None),
            r.V_err_ft_s, gap[0], gap[1], pgap[0], pgap[1], r.status,
        ))
    headers = ("method", "t_f [s]", "t_f report [s]", "weight_f [lb]", "weight_f report [lb]",
               "gamma err [deg]", "gamma err report [deg]", "h err [ft]", "h err report [ft]",
               "V err [ft/s]", "gap to shooting [lb]", "gap to shooting [%]",
               "report gap [lb]", "report gap [%]", "status")
    formats = ("s", ".2f", ".2f", ",.0f", ",.0f", ".4f", ".4g", ".3f", ".4g", ".3f",
               "+,.0f", "+.3f", "+,.0f", "+.3f", "s")
    notes = ("Errors are achieved minus target (h_f = 486,080 ft, V_f = 25,770 ft/s, gamma_f = 0 deg) "
             "at engine cut-off; the shooting row is the open-loop optimum played back through the "
             "vehicle FMU, so its errors measure the playback, not the optimum.",
             "Gaps: weight minus the shooting weight of the same table (ours vs ours, report vs report).")
    return Table("table_7_1", "Table 7.1: comparison of results (closed loop, t0 = 35 s)",
                 headers, tuple(rows), formats, notes)


def table_7_2(results: Sequence[MethodResult]) -> Table:
    """Table 7.2: compute time of each method in this run and its ratio to the shooting solve.

    ``compute_time_s`` of the guided runs is the guidance's update time summed
    over the run; of the shooting row, the shooting solve time. The report's
    CPU times (IBM 3090) and ratios are beside them.
    """
    ours = _by_method(results)
    rep = dict(REPORT_TABLE_7_2_CPU_S)
    shoot = ours.get("shooting")
    t_shoot = shoot.compute_time_s if shoot else math.nan
    rows = []
    for m in [m for m in METHODS if m in ours]:
        r = ours[m]
        p = rep.get(m)
        per_update = r.compute_time_s / r.n_updates if r.n_updates else math.nan
        rows.append((LABELS[m], r.compute_time_s, r.n_updates, 1e3 * per_update,
                     r.compute_time_s / t_shoot if t_shoot > 0 else math.nan,
                     r.controller_dostep_s, r.wall_time_s, _nan(p), (p / rep["shooting"]) if p else math.nan))
    headers = ("method", "compute time [s]", "updates", "per update [ms]", "ratio to shooting",
               "controller doStep [s]", "co-simulation wall time [s]", "report CPU [s]", "report ratio")
    formats = ("s", ".3f", "d", ".2f", ".3f", ".3f", ".2f", ".0f", ".3f")
    notes = ("Compute time: guided rows, the guidance's update_time_s summed over the run; shooting, "
             "the wall time of the shooting solve (cold start from the zeroth-order solution), in-process. "
             "Controller doStep: the time in the controller FMU's doStep over the run (FMI overhead included; "
             "for the open loop this is the playback only, its solve is at initialisation).",
             "Measured in this run on this machine; the report's times are IBM 3090 CPU seconds.")
    return Table("table_7_2", "Table 7.2: comparison of computation time", headers, tuple(rows),
                 formats, notes)


def table_8_1(results: Sequence[MultiplierResult], t_stage_s: float = 153.54) -> Table:
    """Table 8.1: open-loop multipliers P_V, P_gamma at t0 = 35 s and at staging, ours and the report's.

    Parameters
    ----------
    results : sequence of MultiplierResult
        Keys ``ch8_first``, ``ch8_pulse``, ``hjb_first``, ``hjb_pulse``,
        ``shooting`` (any subset), each at ``t0_s`` 35 s and/or ``t_stage_s``.
    t_stage_s : float
        Staging time, s (which results are the staging column).
    """
    by = {}
    for r in results:
        col = "stage" if abs(r.t0_s - t_stage_s) < 1e-6 else "35"
        by[(r.method, col)] = r
    rows = []
    for p in REPORT_TABLE_8_1:
        a, b = by.get((p.method, "35")), by.get((p.method, "stage"))
        rows.append((LABELS[p.method],
                     a.P_V if a else math.nan, _nan(p.P_V_35),
                     a.P_gamma if a else math.nan, _nan(p.P_gamma_35),
                     b.P_V if b else math.nan, _nan(p.P_V_stage),
                     b.P_gamma if b else math.nan, _nan(p.P_gamma_stage),
                     "; ".join(s for s in ((a.status if a else "not computed"),
                                           (b.status if b else "not computed")) if s != "ok") or "ok"))
    headers = ("method", "P_V 35 s [slug s/ft]", "P_V 35 s report", "P_gamma 35 s [slug/rad]", "P_gamma 35 s report",
               f"P_V {t_stage_s:g} s [slug s/ft]", f"P_V {t_stage_s:g} s report",
               f"P_gamma {t_stage_s:g} s [slug/rad]", f"P_gamma {t_stage_s:g} s report", "status")
    formats = ("s", ".4f", ".4f", ".2f", ".2f", ".4f", ".4f", ".2f", ".2f", "s")
    notes = ("Units (ERRATA.md item 4): P_x = 125.79 slug/s x the minimum-time costate dt_f/dx "
             "(normalised by H(t_f) = -1), i.e. the multipliers of P = -m_f with m in slug; "
             "P_V in slug s/ft, P_gamma in slug per radian.",)
    return Table("table_8_1", "Table 8.1: comparison of open-loop results (multipliers at t0)",
                 headers, tuple(rows), formats, notes)


def table_8_2(results: Sequence[MethodResult], available_orders: Sequence[str] = ()) -> Table:
    """Table 8.2: closed-loop rows of both first-order methods (chapter 8 "new" and chapter 5 "HJB").

    Parameters
    ----------
    results : sequence of MethodResult
        Keys as in :data:`REPORT_TABLE_8_2` (``hjb_first`` etc.); a result
        keyed by guidance order (``first``, ``first_pulse``, ``first_ch8``,
        ``first_pulse_ch8``) is mapped with :data:`ORDER_TO_TABLE_8_2`.
    available_orders : sequence of str
        The guidance FMU's orders, to say in a note why a row was not run.

    Returns
    -------
    Table
        Ours beside the report's (final time s, weight lb, gamma error deg, h error ft, gap to
        shooting lb), the guidance's compute time of the run (s, and ms per update; the report
        gives none, only that chapter 8 "took a longer amount of computation time"), and
        notes with the new-minus-HJB differences, ours and the report's.
    """
    ours = {}
    for r in results:
        ours[ORDER_TO_TABLE_8_2.get(r.method, r.method)] = r
    rep = {p.method: p for p in REPORT_TABLE_8_2}
    rep_shoot = rep["shooting"]
    shoot = ours.get("shooting")
    rows = []
    for p in REPORT_TABLE_8_2:
        r = ours.get(p.method)
        gap = gap_to_reference(r.weight_f_lb, shoot.weight_f_lb) if (r and shoot) else (math.nan, math.nan)
        guided = r is not None and p.method != "shooting"
        per_update = 1e3 * r.compute_time_s / r.n_updates if (guided and r.n_updates) else math.nan
        rows.append((LABELS[p.method],
                     r.t_f_s if r else math.nan, p.t_f_s,
                     r.weight_f_lb if r else math.nan, p.weight_f_lb,
                     r.gamma_err_deg if r else math.nan, _nan(p.gamma_err_deg),
                     r.h_err_ft if r else math.nan, _nan(p.h_err_ft),
                     gap[0], gap_to_reference(p.weight_f_lb, rep_shoot.weight_f_lb)[0],
                     r.compute_time_s if guided else math.nan, per_update,
                     r.status if r else "not run"))
    headers = ("method", "t_f [s]", "t_f report [s]", "weight_f [lb]", "weight_f report [lb]",
               "gamma err [deg]", "gamma err report [deg]", "h err [ft]", "h err report [ft]",
               "gap to shooting [lb]", "report gap [lb]", "compute time [s]", "per update [ms]", "status")
    formats = ("s", ".2f", ".2f", ",.0f", ",.0f", ".4f", ".4g", ".3f", ".4g", "+,.0f", "+,.0f", ".2f", ".2f", "s")
    notes = []
    for new, hjb in TABLE_8_2_PAIRS:
        a, b = ours.get(new), ours.get(hjb)
        pa, pb = rep[new], rep[hjb]
        txt = (f"{LABELS[new]} minus {LABELS[hjb]}: report {pa.t_f_s - pb.t_f_s:+.2f} s, "
               f"{pa.weight_f_lb - pb.weight_f_lb:+,.0f} lb")
        if a is not None and b is not None:
            txt = (f"{LABELS[new]} minus {LABELS[hjb]}: ours {a.t_f_s - b.t_f_s:+.3g} s, "
                   f"{a.weight_f_lb - b.weight_f_lb:+.3g} lb, gamma err {a.gamma_err_deg - b.gamma_err_deg:+.3g} deg, "
                   f"h err {a.h_err_ft - b.h_err_ft:+.3g} ft"
                   + (f", compute time x{a.compute_time_s / b.compute_time_s:.3g}"
                      if b.compute_time_s > 0 and math.isfinite(a.compute_time_s) else "")
                   + "; " + txt.split(": ", 1)[1])
        notes.append(txt + ".")
    notes.append("The new (chapter 8) rows fly the same closed loop as the HJB (chapter 5) rows, with the first-order "
                 "multipliers from the expanded Euler-Lagrange equations and a numerically integrated "
                 "state-transition matrix (Eqs. 8.19-8.30) instead of the quadratures (2.39, 5.2-5.38, 6.13).")
    order_of = {v: k for k, v in ORDER_TO_TABLE_8_2.items()}
    missing = [p.method for p in REPORT_TABLE_8_2 if p.method not in ours and p.method in order_of]
    offered = [m for m in missing if order_of[m] in available_orders]
    not_offered = [m for m in missing if m not in offered]
    if offered:
        notes.append("Not run in this comparison: " + ", ".join(f"{LABELS[m]} (order {order_of[m]!r})" for m in offered)
                     + "; offered by the guidance FMU (compare --orders), so these rows show the report's values "
                       "only.")
    if not_offered:
        notes.append("Not run: " + ", ".join(f"{LABELS[m]} (order {order_of[m]!r})" for m in not_offered)
                     + ". The guidance FMU offers the orders "
                     + (", ".join(repr(o) for o in available_orders) if available_orders else "(unknown)")
                     + "; these are not among them, so their rows show the report's values only.")
    if "shooting" not in ours:
        notes.append("Not run: shooting (the open loop); its row shows the report's values only.")
    return Table("table_8_2", "Table 8.2: comparison of closed-loop results", headers, tuple(rows),
                 formats, tuple(notes))
