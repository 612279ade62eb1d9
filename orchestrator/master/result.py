"""The outcome of a run (summary.json) and the pieces every master fills it with."""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional

from orchestrator.master import recorder as rec
from orchestrator.master.settings import MasterSettings
from orchestrator.ssp import SystemStructure
from orchestrator.master.verdict import default_tolerances, describe_missed, plane_tolerance_deg, verdict
from orchestrator.ssp.resolve import type_family
from orchestrator.ssp.units import variable_unit

if TYPE_CHECKING:
    from orchestrator.master.session import Session


@dataclass
class RunResult:
    """Outcome of one run (the content of summary.json, see :meth:`summary`).

    Attributes
    ----------
    status : str
        ``"running"`` (written at the start; a summary left so is a killed run),
        ``"ok"`` (cut-off within the tolerances), ``"missed_target"`` (cut-off,
        a terminal error outside its tolerance), ``"timeout"`` (a wall-clock
        limit; rows kept) or ``"failed"``.
    message : str
        What happened, one line.
    final_time_s, final_weight_lb : float
        At the cut-off (NaN if the run failed before it).
    terminal_error : dict
        ``{h_ft, V_ft_s, gamma_deg}``: plant value at the cut-off minus the
        controller's target (None where no target is known).
    terminal_state : dict
        The plant's h, V, gamma at the cut-off.
    terminal_state_source : str
        ``"plant cut-off-state outputs"`` or ``"end of the cut-off step ..."``.
    coast_after_cutoff_s : float
        End of the cut-off step minus the cut-off time, s.
    max_q_lbf_ft2, max_q_time_s : float or None
        Largest plant dynamic pressure over the communication points (role
        ``dynamic_pressure_output``, lbf/ft2) and its time, s; None if the plant has no such output.
    q_limit_lbf_ft2 : float or None
        The scenario's dynamic-pressure limit (role ``q_limit_parameter`` of the plant, else of the
        controller), lbf/ft2; None if absent or 0 (no limit).
    steps : dict
        ``stage1``, ``stage2``, ``extra`` communication steps done.
    rows : int
        CSV data rows (communication points, t_0 included).
    wall_time_s, guidance_time_s, plant_time_s : float
        Wall time of the run, in the controllers' doStep, in the plant's doStep, s.
    setup_time_s, loop_time_s : float
        Wall time to the first recorded point (reading hashes, unpacking,
        instantiation, initialization) and of the stepping loop, s.
    loop_cpu_time_s : float
        CPU time of this process in the stepping loop, s (the FMUs' code included: pythonfmu
        runs it in the master's thread); unlike the wall time, not lengthened by other
        processes on a shared machine.
    failure : dict or None
        ``component``, ``variable``, ``time_s``, ``kind``, ``message`` of a failure.
    verdict : dict or None
        Terminal errors against the tolerances (orchestrator/master/verdict.py); ``met`` None
        when the run ended before the cut-off.
    pid, started_at_unix_s : int, float
        The process that ran it and when it started (UNIX time, s).
    abandoned : bool
        A doStep was abandoned over a wall-clock limit (its thread may still run).
    """

    status: str = "failed"
    message: str = ""
    master: str = "gauss-seidel"
    final_time_s: float = math.nan
    final_weight_lb: float = math.nan
    terminal_error: dict = field(default_factory=dict)
    terminal_state: dict = field(default_factory=dict)
    terminal_state_source: str = ""
    targets: dict = field(default_factory=dict)
    steps: dict = field(default_factory=lambda: {"stage1": 0, "stage2": 0, "extra": 0})
    rows: int = 0
    wall_time_s: float = 0.0
    step_time_s: dict = field(default_factory=dict)
    guidance_time_s: float = 0.0
    plant_time_s: float = 0.0
    setup_time_s: float = math.nan
    loop_time_s: float = math.nan
    loop_cpu_time_s: float = math.nan
    staging_time_s: float = math.nan
    coast_after_cutoff_s: float = math.nan
    max_q_lbf_ft2: Optional[float] = None
    max_q_time_s: Optional[float] = None
    q_limit_lbf_ft2: Optional[float] = None
    controller_status_counts: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    failure: Optional[dict] = None
    verdict: Optional[dict] = None
    abandoned: bool = False
    pid: int = field(default_factory=os.getpid)
    started_at_unix_s: float = field(default_factory=time.time)
    scenario: dict = field(default_factory=dict)
    fmus: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The summary.json content."""
        return {
            "status": self.status, "message": self.message, "master": self.master,
            "final_time_s": self.final_time_s, "final_weight_lb": self.final_weight_lb,
            "terminal_error": self.terminal_error, "terminal_state": self.terminal_state,
            "terminal_state_source": self.terminal_state_source, "targets": self.targets,
            "steps": self.steps, "rows": self.rows, "wall_time_s": self.wall_time_s,
            "guidance_time_s": self.guidance_time_s, "plant_time_s": self.plant_time_s,
            "step_time_s": self.step_time_s,
            "setup_time_s": self.setup_time_s, "loop_time_s": self.loop_time_s,
            "loop_cpu_time_s": self.loop_cpu_time_s,
            "staging_time_s": self.staging_time_s, "coast_after_cutoff_s": self.coast_after_cutoff_s,
            "max_q_lbf_ft2": self.max_q_lbf_ft2, "max_q_time_s": self.max_q_time_s,
            "q_limit_lbf_ft2": self.q_limit_lbf_ft2,
            "controller_status_counts": self.controller_status_counts, "notes": self.notes,
            "failure": self.failure, "verdict": self.verdict, "pid": self.pid,
            "started_at_unix_s": self.started_at_unix_s, "scenario": self.scenario, "fmus": self.fmus,
            "versions": self.versions, "files": self.files,
        }


def provenance(structure: SystemStructure, settings: MasterSettings) -> tuple[dict, dict, dict]:
    """(scenario, fmus, versions) fields of the summary."""
    scenario = {
        "file": str(structure.archive or structure.file), "ssd": structure.display,
        "name": structure.name, "system": structure.system_name,
        "start_time_s": structure.start_time_s, "stop_time_s": structure.stop_time_s,
        "parameter_files": list(structure.parameter_files),
        "connections": [f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
                        + (f" (x {c.factor:.12g} + {c.offset:.12g})" if (c.factor, c.offset) != (1.0, 0.0) else "")
                        for c in structure.connections],
        "master_settings": {k: (list(map(list, v)) if isinstance(v, tuple) else v)
                            for k, v in vars(settings).items()},
    }
    from orchestrator.build import fmu_code_module

    # "code": the FMU's slave module, named by the content tag of the code it ships (orchestrator/build.py).
    fmus = {c.name: {"file": f"{structure.archive}!{c.source}" if structure.archive else str(c.fmu),
                     "source": c.source, "sha256": rec.sha256_file(c.fmu), "code": fmu_code_module(c.fmu)}
            for c in structure.components}
    return scenario, fmus, rec.environment_versions()


def finish_terminal(result: RunResult, session: Session, before: Mapping[str, Any], t_before: float,
                    t_after: float) -> None:
    """Fill the final time, weight, terminal state and errors from the plant at the cut-off."""
    s = session.settings
    plant = session.plant
    after = plant.values
    t_c = after.get(s.cutoff_time_output, math.nan)
    if not (isinstance(t_c, float) and t_before - 1e-9 <= t_c <= t_after + 1e-9):
        result.notes.append(f"plant output {s.cutoff_time_output!r} = {t_c!r} does not lie in the last step "
                            f"[{t_before!r}, {t_after!r}] s: final time taken as the end of the step")
        t_c = t_after
    result.final_time_s = float(t_c)
    cut = dict(s.cutoff_state_outputs)
    state, sources = {}, set()
    coast = t_after - float(t_c)
    for var in [v for v, _ in s.targets] + [s.weight_output]:
        if var not in after:
            continue
        cv = cut.get(var)
        if cv is not None and cv in after:
            state[var] = float(after[cv])
            sources.add("plant cut-off-state outputs")
        else:
            state[var] = float(after[var])
            sources.add(f"end of the cut-off step: includes {coast:.6g} s of coast after the cut-off "
                        "(the plant has no cut-off-state outputs)")
    result.coast_after_cutoff_s = coast
    weight = state.pop(s.weight_output, math.nan)
    result.final_weight_lb = _convert(session, plant, s.weight_output, weight, "lb")
    result.terminal_state_source = "; ".join(sorted(sources))
    targets = {}
    for var, param in s.targets:
        v = session.controller.variables.get(param)
        ok = v is not None and type_family(v.type) == "Real"
        targets[var] = session.controller.get(param) if ok else None
        if ok and var in state:  # the plant's value in the unit of the controller's target (m -> ft, rad -> deg)
            state[var] = _convert(session, plant, var, state[var], variable_unit(v))
    result.terminal_state = state
    result.targets = targets
    result.terminal_error = {var: (state[var] - targets[var]) if targets.get(var) is not None and var in state
                             else None for var, _ in s.targets}
    dynamic_pressure(result, session)


def dynamic_pressure(result: RunResult, session: Session) -> None:
    """Fill ``max_q_lbf_ft2``/``max_q_time_s`` (over the rows recorded so far) and ``q_limit_lbf_ft2``.

    Generic: the plant output named by the role ``dynamic_pressure_output`` and the parameter
    named by ``q_limit_parameter`` (plant first, then the controller), each only if the FMU has it.
    The maximum is the session's :attr:`~orchestrator.master.session.Session.peak_q`, followed row by
    row as the recorder took them (until 2026-12 the CSV was read back for it: 13 ms per run of 800
    rows, and a run whose CSV is not written has none).
    """
    s = session.settings
    for comp in (session.plant, session.controller):
        v = comp.variables.get(s.q_limit_parameter) if comp is not None else None
        if v is not None and v.type == "Real" and v.causality == "parameter":
            q_lim = float(comp.get(s.q_limit_parameter))
            result.q_limit_lbf_ft2 = q_lim if math.isfinite(q_lim) and q_lim > 0.0 else None
            break
    peak = session.peak_q
    if peak is None or not peak.found:  # no dynamic-pressure column, or no finite value in it
        return
    result.max_q_lbf_ft2, result.max_q_time_s = peak.value, peak.time_s


def judge(result: RunResult, session: "Session") -> None:
    """The verdict: terminal errors against the scenario's tolerances (or the order's defaults).

    A verdict that is not met makes the status ``missed_target``.
    """
    s = session.settings
    if s.tolerances:
        tol, source = dict(s.tolerances), "scenario (MasterSettings tolerances)"
    else:
        v = session.controller.variables.get("order")
        order = session.controller.get("order") if v is not None and v.type == "String" else None
        tol = default_tolerances(order)
        if "inclination_deg" in result.terminal_error:  # a 3-D run: the orbit plane too
            tol["inclination_deg"] = plane_tolerance_deg(order)
        source = (f"default for the guidance order {order!r}" if order is not None
                  else "default (first-order tolerances)")
    tol = {k: x for k, x in tol.items() if k in result.terminal_error}
    result.verdict = verdict(result.terminal_error, tol, source)
    if result.verdict["met"] is False:
        result.status = "missed_target"
        result.message = f"{result.message}; {describe_missed(result.verdict)}"


def _status_counts(session: Session, counts: dict) -> None:
    name = session.settings.status_output
    v = session.controller.values.get(name)
    if v is not None:
        counts[str(v)] = counts.get(str(v), 0) + 1


def plot_run(result: RunResult, session: Session, png: Path) -> Optional[Path]:
    """The PNG of alpha (controller), h, V, gamma (plant) against time, from the CSV."""
    header, data = rec.read_csv(Path(result.files["csv"]))
    if data.shape[0] < 2:
        return None
    t = data[:, 0]
    series = []
    units = {n: {v.name: v.unit for v in comp.outputs} for n, comp in session.components.items()}
    wanted = [(session.controller.name, "alpha_deg", True)] + [(session.plant.name, v, False)
                                                                for v in ("h_ft", "V_ft_s", "gamma_deg")]
    for comp, var, held in wanted:
        if var not in units.get(comp, {}):
            continue
        col = rec.column_name(comp, var, units[comp][var])
        series.append((col, data[:, header.index(col)], held))
    return rec.plot_trajectories(t, series, png, title=f"{session.structure.name}: {result.status}")


def plot_outputs(result: RunResult, session: "Session", png: Path, max_series: int = 8) -> Optional[Path]:
    """The PNG of the first ``max_series`` Real outputs against time, from the CSV (any system)."""
    header, data = rec.read_csv(Path(result.files["csv"]))
    if data.shape[0] < 2:
        return None
    series = []
    for n, comp in session.components.items():
        for v in comp.outputs:
            col = rec.column_name(n, v.name, variable_unit(v))
            if col in header and type_family(v.type) == "Real" and len(series) < max_series:
                series.append((col, data[:, header.index(col)], False))
    if not series:
        return None
    return rec.plot_trajectories(data[:, 0], series, png, title=f"{session.structure.name}: {result.status}")


#: Units the summary reports in when a plant declares others (name -> (SI exponents, factor)).
_SUMMARY_UNITS = {"lb": ((("kg", 1),), 0.45359237), "s": ((("s", 1),), 1.0), "ft": ((("m", 1),), 0.3048),
                  "ft/s": ((("m", 1), ("s", -1)), 0.3048), "deg": ((("rad", 1),), math.pi / 180.0)}


def _convert(session: "Session", comp: Any, var: str, value: float, to_unit: Optional[str]) -> float:
    """``comp.var``'s value in ``to_unit`` (the FMUs' UnitDefinitions; the same number if the units agree
    or one of them is not known)."""
    from orchestrator.ssp import Unit, fmu_units, unit_conversion

    v = comp.variables.get(var)
    unit = variable_unit(v) if v is not None else None
    if unit is None or to_unit is None or unit == to_unit or not isinstance(value, float) or math.isnan(value):
        return value
    tables = [fmu_units(c.md) for c in session.components.values()]
    tables.append({n: Unit(n, e, f) for n, (e, f) in _SUMMARY_UNITS.items()})
    a = next((t[unit] for t in tables if unit in t), None)
    b = next((t[to_unit] for t in tables if to_unit in t), None)
    if a is None or b is None:
        return value
    f, o = unit_conversion(a, b)
    return f * value + o
